"""Seeded synthetic GP data sets of a given shape (benchmark stand-ins until real logs exist)."""

from __future__ import annotations

import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.gp.dataset import GPDataset


def synthetic_arm_dataset(
    n: int = 2700,
    nq: int = 6,
    scales: tuple[float, float, float] = (1.0, 2.0, 5.0),
    components: int = 4,
    noise_std: float = 0.05,
    seed: int = 0,
) -> GPDataset:
    """Stand-in for a robot-arm residual data set: Z = [q, qd, u] (n, 3 nq), Y (n, nq).

    q, qd, u ~ N(0, scales[k]^2) per group (rad, rad/s, rad/s^2); each target is a smooth random function
    y_j = sum_c a_jc sin(w_jc^T (z / s) + b_jc) + noise_std * N(0, 1) with w_jc ~ N(0, I / (3 nq)), a_jc ~ N(0, 1),
    b_jc ~ U(0, 2 pi) (s = per-input scale), all from ``seed``.
    Defaults: the UR10e shape (N 2700, 18 inputs, 6 outputs).
    """
    if n < 2 or nq < 1 or components < 1 or noise_std < 0 or len(scales) != 3 or min(scales) <= 0:
        raise ConfigError(
            "bench.synthetic",
            f"invalid shape/settings n={n}, nq={nq}, scales={scales}, components={components}, noise_std={noise_std}",
            "use positive sizes and scales",
        )
    rng = np.random.default_rng(seed)
    s = np.repeat(np.asarray(scales, dtype=np.float64), nq)
    Z = rng.normal(size=(n, 3 * nq)) * s
    W = rng.normal(size=(nq, components, 3 * nq)) / np.sqrt(3 * nq)
    a = rng.normal(size=(nq, components))
    b = rng.uniform(0.0, 2 * np.pi, size=(nq, components))
    Y = np.einsum("jc,njc->nj", a, np.sin(np.einsum("jcd,nd->njc", W, Z / s) + b))
    Y = Y + noise_std * rng.normal(size=Y.shape)
    names = [f"q{i + 1}" for i in range(nq)] + [f"qd{i + 1}" for i in range(nq)] + [f"u{i + 1}" for i in range(nq)]
    return GPDataset(Z, Y, names, [f"d{i + 1}" for i in range(nq)])
