"""Accuracy/speed smoke test on a synthetic residual problem shaped like the 2-DOF arm data.

Data: states along a periodic joint-space reference (q ~ 1 rad, qd ~ 0.5 rad/s) with small
measurement noise, inputs u = reference acceleration + N(0, 3^2) exploration (rad/s^2). Residual
(rad/s^2): gravity-like mismatch (sin terms), viscous friction (-F_v qd) and a constant
inertia-mismatch matrix times u; targets have noise std 0.03. N = 1000 training samples, 1000
held out (random split of 2000 samples).
Not a timed assertion: the wall time of the default SVGP fit is printed (run with -s).
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from gpmpc.gp import GPDataset, fit_gp

NOISE_STD = 0.03


def residual(Z: np.ndarray) -> np.ndarray:
    q1, q2, qd1, qd2, u1, u2 = Z.T
    y1 = 2.5 * np.sin(q1) + 0.8 * np.sin(q1 + q2) - 0.8 * qd1 + 0.15 * u1 - 0.05 * u2
    y2 = 1.2 * np.sin(q1 + q2) - 0.6 * qd2 + 0.25 * u2 - 0.05 * u1
    return np.stack([y1, y2], axis=1)


def synthetic_problem(seed: int = 0, n: int = 2000, dt: float = 0.05):
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    q = np.stack([1.2 * np.sin(0.5 * t), 1.0 * np.sin(0.5 * t + 1.0) + 0.5 * np.sin(t)], axis=1)
    qd = np.stack([0.6 * np.cos(0.5 * t), 0.5 * np.cos(0.5 * t + 1.0) + 0.5 * np.cos(t)], axis=1)
    qdd = np.stack([-0.3 * np.sin(0.5 * t), -0.25 * np.sin(0.5 * t + 1.0) - 0.5 * np.sin(t)], axis=1)
    Z = np.concatenate(
        [
            q + 0.02 * rng.normal(size=q.shape),
            qd + 0.02 * rng.normal(size=q.shape),
            qdd + 3.0 * rng.normal(size=q.shape),
        ],
        axis=1,
    )
    F = residual(Z)
    Y = F + NOISE_STD * rng.normal(size=F.shape)
    idx = rng.permutation(n)
    tr, te = idx[: n // 2], idx[n // 2 :]
    names = ["q1", "q2", "qd1", "qd2", "u1", "u2"]
    return GPDataset(Z[tr], Y[tr], names, ["d1", "d2"]), Z[te], Y[te], F[te]


@pytest.fixture(scope="module")
def problem():
    return synthetic_problem()


def test_svgp_default_budget_matches_exact_gp(problem):
    ds, Zt, Yt, Ft = problem
    t0 = time.perf_counter()
    svgp, hist = fit_gp(ds, "svgp")  # DEFAULT budget, M = 20
    t_svgp = time.perf_counter() - t0
    t0 = time.perf_counter()
    exact, _ = fit_gp(ds, "exact", iterations=20)
    t_exact = time.perf_counter() - t0
    rmse = {}
    for name, model in (("svgp", svgp), ("exact", exact)):
        mu, var = model.predict(Zt)
        rmse[name] = np.sqrt(np.mean((mu - Yt) ** 2, axis=0))
        rmse[name + "_f"] = np.sqrt(np.mean((mu - Ft) ** 2, axis=0))
        assert np.all(var > 0)
    print(
        f"\nSVGP M=20 default ({hist.iteration[-1]} it): {t_svgp:.1f} s, held-out RMSE {rmse['svgp']}, "
        f"vs f {rmse['svgp_f']}\nexact (20 L-BFGS it): {t_exact:.1f} s, held-out RMSE {rmse['exact']}, "
        f"vs f {rmse['exact_f']}"
    )
    # the exact reference is at the noise level, so it is a meaningful target
    assert np.all(rmse["exact"] < 1.1 * NOISE_STD)
    # SVGP within 15 % of the exact GP on held-out data and its mean error below the noise level
    assert np.all(rmse["svgp"] <= 1.15 * rmse["exact"])
    assert np.all(rmse["svgp_f"] < NOISE_STD)
    # learnt noise close to the truth
    assert np.all(np.abs(np.sqrt(svgp.noise_variance) - NOISE_STD) < 0.3 * NOISE_STD)
