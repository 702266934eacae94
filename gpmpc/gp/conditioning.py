"""How well conditioned a sparse GP's inducing set is, and how much jitter its K_uu needed.

Symbols: P outputs, M inducing inputs Z_u (P, M, D) in standardised units, K_uu (P, M, M) the SE-ARD kernel
matrix of Z_u, sf2 (P,) the signal variances. All quantities are per output.

- jitter used: the relative jitter (multiple of sf2) on K_uu's diagonal with which its Cholesky factor was
  formed: the configured ``gp.jitter`` plus whatever :func:`gpmpc.gp.linalg.robust_cholesky` had to add. The
  same deterministic escalation runs in training, in ``predict()`` and hence in the CasADi export (built from
  ``predict()``'s factor), so the three use the same matrix.
- effective rank: the number of greedy (pivoted Cholesky) pivots of K_uu / sf2 whose conditional variance given
  the earlier pivots exceeds ``tol``: inducing inputs beyond it are, to that tolerance, linear combinations of the
  others in the kernel's feature space (e.g. two inducing inputs collapsed onto each other).
- smallest eigenvalue of K_uu / sf2 and the closest pair of inducing inputs in lengthscale units.
"""

from __future__ import annotations

import numpy as np
import torch

from gpmpc.gp.kernels import se_ard
from gpmpc.gp.linalg import robust_cholesky
from gpmpc.gp.svgp_objective import KUU_NAME

#: conditional variance (relative to sf2) below which a pivot no longer counts towards the effective rank
RANK_TOLERANCE = 1e-6


def kernel_of_inducing(zu: np.ndarray, ls: np.ndarray) -> np.ndarray:
    """K_uu / sf2 (P, M, M) of inducing inputs zu (P, M, D) with lengthscales ls (P, D) (standardised units)."""
    z, l_ = torch.as_tensor(zu), torch.as_tensor(ls)
    return se_ard(z, z, l_, torch.ones(zu.shape[0], dtype=z.dtype)).numpy()


def jitter_used(zu: np.ndarray, ls: np.ndarray, sf2: np.ndarray, jitter: float) -> np.ndarray:
    """(P,) relative jitter with which K_uu + jitter sf2 I factorises (the configured value plus the escalation
    of :func:`gpmpc.gp.linalg.robust_cholesky`, exactly as the objectives and predictions form it)."""
    sf2_t = torch.as_tensor(sf2)
    kuu = se_ard(torch.as_tensor(zu), torch.as_tensor(zu), torch.as_tensor(ls), sf2_t)
    eye = torch.eye(zu.shape[1], dtype=kuu.dtype)
    _, extra = robust_cholesky(kuu + (jitter * sf2_t)[:, None, None] * eye, KUU_NAME, return_jitter=True)
    return jitter + (extra / sf2_t).numpy()


def pivoted_cholesky(k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Greedy pivoted Cholesky of a PSD matrix k (M, M): (the conditional variance of each pivot given the earlier
    ones, in pivot order (non-increasing; the tail is 0 or rounding once k is exhausted), the pivots' indices)."""
    M = k.shape[0]
    d = np.diag(k).astype(np.float64).copy()
    cols = np.zeros((M, M))
    out = np.zeros(M)
    order = np.arange(M)
    free = np.ones(M, dtype=bool)
    for i in range(M):
        j = int(np.argmax(np.where(free, d, -np.inf)))
        out[i] = d[j]
        order[i] = j
        free[j] = False
        if d[j] <= 0.0:
            order[i + 1 :] = np.flatnonzero(free)
            break
        cols[:, i] = (k[:, j] - cols[:, :i] @ cols[j, :i]) / np.sqrt(d[j])
        d = d - cols[:, i] ** 2
    return out, order


def pivoted_conditional_variances(k: np.ndarray) -> np.ndarray:
    """The conditional variances of :func:`pivoted_cholesky`, in pivot order."""
    return pivoted_cholesky(k)[0]


def redundant_inducing(zu: np.ndarray, ls: np.ndarray, tol: float = RANK_TOLERANCE) -> list[np.ndarray]:
    """Per output, the indices of the inducing inputs beyond the effective rank: those whose conditional variance
    given the greedily chosen others is <= ``tol`` sf2 (what :func:`effective_rank` does not count)."""
    out = []
    for kp in kernel_of_inducing(zu, ls):
        var, order = pivoted_cholesky(kp)
        out.append(np.sort(order[var <= tol]))
    return out


def effective_rank(zu: np.ndarray, ls: np.ndarray, tol: float = RANK_TOLERANCE) -> list[int]:
    """Per output, the number of inducing inputs whose conditional variance given the others (greedy order)
    exceeds ``tol`` sf2."""
    return _ranks(kernel_of_inducing(zu, ls), tol)


def _ranks(kuu: np.ndarray, tol: float) -> list[int]:
    """Effective rank of each K_uu / sf2 (P, M, M) at ``tol``."""
    return [int((pivoted_conditional_variances(kp) > tol).sum()) for kp in kuu]


def closest_pair(zu: np.ndarray, ls: np.ndarray) -> list[float]:
    """Per output, the smallest distance between two inducing inputs in lengthscale units (inf for M = 1)."""
    out = []
    for z, l_ in zip(zu, ls, strict=True):
        a = z / l_
        d2 = ((a[:, None, :] - a[None, :, :]) ** 2).sum(-1)
        d2[np.diag_indices_from(d2)] = np.inf
        out.append(float(np.sqrt(d2.min())))
    return out


def conditioning_report(zu: np.ndarray, ls: np.ndarray, sf2: np.ndarray, jitter: float) -> dict:
    """JSON-friendly per-output summary: jitter_used, effective_rank (of M), kuu_min_eigenvalue (relative to sf2)
    and closest_inducing_pair (lengthscale units)."""
    kuu = kernel_of_inducing(zu, ls)
    return {
        "jitter_used": jitter_used(zu, ls, sf2, jitter).tolist(),
        "effective_rank": _ranks(kuu, RANK_TOLERANCE),  # the kernel matrix computed once for all three
        "effective_rank_tolerance": RANK_TOLERANCE,
        "kuu_min_eigenvalue": [float(np.linalg.eigvalsh(kp)[0]) for kp in kuu],
        "closest_inducing_pair": closest_pair(zu, ls),
    }
