"""CasADi SX export of the inducing-point prediction form shared by all GP methods (4.35, 4.52).

All P outputs are stacked into one vectorised expression with the trained constants baked in:

    zs      = (z - z_mean) / z_std                           (D,)
    k       = sf2 * exp(-0.5 * rowsum(((1 zs^T - C) / Lambda)^2))   (P*M,)  SE-ARD (4.16)
    mean    = y_mean + y_std * (Alpha k)                       Alpha block-diagonal (P, P*M)
    a       = Linv k                                           Linv = blkdiag(L_p^{-1}) (lower)
    var     = y_std^2 * max(0, sf2 - Sum (a*a) + Sum ((R a)*(R a)))

L_p^{-1} and R_p are precomputed in float64 and stored sparse (triangular), so the expression has
O(P M (M + D)) nodes; for M=20, D=6, P=2 a few thousand, cheap to evaluate and differentiate.
"""

from __future__ import annotations

import logging

import casadi as ca
import numpy as np
from scipy.linalg import solve_triangular

from gpmpc.gp.dataset import Standardisation

log = logging.getLogger(__name__)

#: warn when the triangular constant matrices exceed this many entries (an exact GP on N points
#: gives ~P N^2 / 2 SX nodes: use a sparse GP for MPC with large data sets)
LARGE_EXPRESSION_ENTRIES = 1_000_000


def _sparse_dm(a: np.ndarray) -> ca.DM:
    """DM with structural zeros where ``a`` is exactly zero (so mtimes skips them)."""
    return ca.sparsify(ca.DM(np.ascontiguousarray(a, dtype=np.float64)))


def inducing_form_function(terms, std: Standardisation, name: str = "gp") -> ca.Function:
    """Build ``name(z (D,1)) -> (mean (P,1), var (P,1))`` (original units) from PredictiveTerms."""
    P, M, D = terms.centres.shape
    if P * M * M > LARGE_EXPRESSION_ENTRIES:
        log.warning(
            "GP CasADi export with %d centres per output builds ~%d SX nodes; this is slow to build, "
            "evaluate and differentiate -- use a sparse GP (e.g. svgp, M ~ 20) inside the MPC",
            M,
            P * M * M,
        )
    z = ca.SX.sym("z", D, 1)
    zs = (z - ca.DM(std.z_mean)) / ca.DM(std.z_std)
    inv_ls = 1.0 / terms.lengthscale  # (P, D)
    scale = np.repeat(inv_ls, M, axis=0)  # (P*M, D)
    c_scaled = (terms.centres * inv_ls[:, None, :]).reshape(P * M, D)
    diff = ca.repmat(zs.T, P * M, 1) * ca.DM(scale) - ca.DM(c_scaled)  # (P*M, D)
    sf2_rep = np.repeat(terms.signal_var, M)
    k = ca.DM(sf2_rep) * ca.exp(-0.5 * ca.sum2(diff * diff))  # (P*M, 1)
    summer = np.kron(np.eye(P), np.ones((1, M)))  # (P, P*M) block sums
    alpha = _sparse_dm(summer * terms.alpha.reshape(1, P * M))
    mean_s = ca.mtimes(alpha, k)
    linv = [solve_triangular(terms.chol[p], np.eye(M), lower=True) for p in range(P)]
    a = ca.mtimes(_sparse_dm(_blkdiag(linv)), k)
    S = _sparse_dm(summer)
    var_s = ca.DM(terms.signal_var) - ca.mtimes(S, a * a)
    if terms.r is not None:
        ra = ca.mtimes(_sparse_dm(_blkdiag(list(terms.r))), a)
        var_s = var_s + ca.mtimes(S, ra * ra)
    mean = ca.DM(std.y_mean) + ca.DM(std.y_std) * mean_s
    var = ca.DM(std.y_std**2) * ca.fmax(var_s, 0.0)
    return ca.Function(name, [z], [mean, var], ["z"], ["mean", "var"])


def _blkdiag(blocks: list[np.ndarray]) -> np.ndarray:
    n = sum(b.shape[0] for b in blocks)
    m = sum(b.shape[1] for b in blocks)
    out = np.zeros((n, m))
    i = j = 0
    for b in blocks:
        out[i : i + b.shape[0], j : j + b.shape[1]] = b
        i += b.shape[0]
        j += b.shape[1]
    return out
