"""Shared helpers of the controller tests."""

from __future__ import annotations

import casadi as ca
import numpy as np

from gpmpc.robots.limits import JointLimits


def toy_gp(
    nq: int = 2,
    n_inducing: int = 20,
    seed: int = 0,
    mean_scale: float = 1.0,
    lengthscale: float = 0.8,
    sf2: float = 0.5,
    jitter: float = 1e-2,
) -> ca.Function:
    """SE-kernel sparse-GP-like SX function z (3nq, 1) -> (mean (nq,1), var (nq,1)).

    mean_j = k_j(z, Zu) alpha_j, var_j = sf2 + k_j^T W_j k_j with W_j = -(Kuu + jitter I)^-1 (so var
    > 0).
    """
    rng = np.random.default_rng(seed)
    D = 3 * nq
    z = ca.SX.sym("z", D)
    means, variances = [], []
    for j in range(nq):
        Zu = rng.uniform(-1.5, 1.5, size=(n_inducing, D))
        ell = lengthscale * (1.0 + 0.2 * j)
        alpha = mean_scale * rng.normal(size=n_inducing)
        d2 = ((Zu[:, None, :] - Zu[None, :, :]) ** 2).sum(-1)
        Kuu = sf2 * np.exp(-0.5 * d2 / ell**2)
        W = -np.linalg.inv(Kuu + jitter * np.eye(n_inducing))
        diff = ca.repmat(z.T, n_inducing, 1) - ca.DM(Zu)
        k = sf2 * ca.exp(-0.5 * ca.sum2(diff**2) / ell**2)  # (M, 1)
        means.append(ca.mtimes(k.T, ca.DM(alpha)))
        variances.append(sf2 + ca.mtimes([k.T, ca.DM(W), k]))
    return ca.Function("toy_gp", [z], [ca.vertcat(*means), ca.vertcat(*variances)], ["z"], ["mean", "var"])


def linear_gp(G: np.ndarray, var: np.ndarray) -> ca.Function:
    """GP with linear mean G z (nq, D) and constant latent variance var (nq,)."""
    z = ca.SX.sym("z", G.shape[1])
    return ca.Function("linear_gp", [z], [ca.mtimes(ca.DM(G), z), ca.DM(var) + 0 * z[0]])


def planar_limits(q_max: float = np.pi, qd_max: float = 1.0, qdd_max: float = 8.0, nq: int = 2) -> JointLimits:
    return JointLimits.symmetric([q_max] * nq, [qd_max] * nq, [qdd_max] * nq)


WEIGHTS = {"q_weight": [100.0, 100.0], "qd_weight": [10.0, 10.0], "r_weight": [1.0, 1.0]}


def sinusoid_reference(k: int, N: int, ts: float, amp: float = 0.5, omega: float = 1.0) -> np.ndarray:
    """(N+1, 4) reference [q, qd] from step k: q = (a sin(w t), -a sin(0.7 w t)), qd = dq/dt."""
    t = (k + np.arange(N + 1)) * ts
    q = np.stack([amp * np.sin(omega * t), -amp * np.sin(0.7 * omega * t)], axis=1)
    qd = np.stack([amp * omega * np.cos(omega * t), -0.7 * amp * omega * np.cos(0.7 * omega * t)], axis=1)
    return np.hstack([q, qd])
