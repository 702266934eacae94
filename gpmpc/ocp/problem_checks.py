"""Shape, symmetry and definiteness checks of the weights and bound vectors of an :class:`~gpmpc.ocp.problem.OCP`."""

from __future__ import annotations

import numpy as np

from gpmpc.errors import ConfigError


def _weight(W, n: int, fld: str, definite: bool) -> np.ndarray:
    W = np.asarray(W, dtype=float)
    if W.ndim == 1:
        W = np.diag(W)
    if W.shape != (n, n):
        raise ConfigError(fld, f"shape {W.shape}, expected ({n}, {n})", "give a square weight matrix or its diagonal")
    if not np.all(np.isfinite(W)):
        raise ConfigError(fld, "contains non-finite values", "use finite weights")
    if not np.allclose(W, W.T, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(W).max())):
        raise ConfigError(fld, "is not symmetric", "use a symmetric weight matrix")
    W = 0.5 * (W + W.T)
    eig_min = float(np.linalg.eigvalsh(W).min())
    scale = max(1.0, float(np.abs(W).max()))
    if (definite and eig_min <= 0.0) or eig_min < -1e-12 * scale:
        kind = "positive definite" if definite else "positive semidefinite"
        raise ConfigError(
            fld,
            f"must be {kind} (smallest eigenvalue {eig_min:g})",
            "use non-negative (input weights: positive) weights",
        )
    return W


def _bounds(lo, hi, n: int, flo: str, fhi: str) -> tuple[np.ndarray, np.ndarray]:
    lo = np.asarray(lo, dtype=float).reshape(-1)
    hi = np.asarray(hi, dtype=float).reshape(-1)
    for a, f in ((lo, flo), (hi, fhi)):
        if a.shape != (n,):
            raise ConfigError(f, f"has {a.shape[0]} entries, expected {n}", "give one bound per variable")
        if np.any(np.isnan(a)):
            raise ConfigError(f, "contains NaN", "use +-inf for an absent bound")
    if np.any(lo > hi):
        raise ConfigError(
            flo,
            f"lower bound exceeds upper bound at indices {np.flatnonzero(lo > hi).tolist()}",
            "make sure min <= max",
        )
    return lo, hi
