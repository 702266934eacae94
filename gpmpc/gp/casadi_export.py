"""CasADi SX export of the inducing-point prediction form shared by all GP methods (4.35, 4.52), with the
mean's Jacobian in closed form.

All P outputs are stacked into one vectorised expression with the trained constants baked in
(zs standardised input, a_p = zs / l_p, C_p (M, D) centres / l_p, all per output p):

    d2_pm   = |a_p|^2 - 2 C_p a_p + |C_p|_row^2               squared scaled distance (as in predict)
    k_pm    = exp(log sf2_p - 0.5 max(d2_pm, 0))            SE-ARD (4.16)
    m_p     = alpha_p^T k_p                                  mean (4.35)/(4.52), standardised
    dm_p/dzs = -(a_p m_p - C_p^T (alpha_p * k_p)) / l_p      its gradient: sum_m alpha_pm dk_pm/dzs
    var_p   = sf2_p - k_p^T B_p k_p,  B_p = L^-T (I - R^T R) L^-1   latent variance (R = 0: exact GP)
            = sf2_p - |U_p k_p[piv]|^2                        B_p = P U^T U P^T (pivoted Cholesky) when B_p >= 0

The Jacobian reuses k and m (about half the instructions of automatic differentiation of the mean), and the
single triangular factor of B_p halves the variance's cost against the two triangular products
|L^-1 k|^2 - |R L^-1 k|^2, which remain for an indefinite B_p (e.g. an SVGP whose q(u) is wider than the prior).
Constant matrices are stored sparse (triangular, block-diagonal), so the expression has O(P M (M + D)) nodes.
"""

from __future__ import annotations

import logging

import casadi as ca
import numpy as np
from scipy.linalg import lapack, solve_triangular

from gpmpc.gp.dataset import Standardisation

log = logging.getLogger(__name__)

#: warn when the triangular constant matrices exceed this many entries (an exact GP on N points
#: gives ~P N^2 / 2 SX nodes: use a sparse GP for MPC with large data sets)
LARGE_EXPRESSION_ENTRIES = 1_000_000
#: relative reconstruction error up to which the pivoted Cholesky factor of B_p replaces the two-factor form
FACTOR_RTOL = 1e-12


def _sparse_dm(a: np.ndarray) -> ca.DM:
    """DM with structural zeros where ``a`` is exactly zero (so mtimes skips them)."""
    return ca.sparsify(ca.DM(np.ascontiguousarray(a, dtype=np.float64)))


def variance_factor(linv: np.ndarray, r: np.ndarray | None) -> tuple[np.ndarray, np.ndarray] | None:
    """(U (rank, M) upper trapezoidal, piv (M,)) with k^T B k = |U k[piv]|^2 for B = L^-T (I - R^T R) L^-1,
    or None when B is not positive semidefinite to :data:`FACTOR_RTOL` (then the two-factor form is exact)."""
    M = linv.shape[0]
    inner = np.eye(M) if r is None else np.eye(M) - r.T @ r
    B = linv.T @ inner @ linv
    B = 0.5 * (B + B.T)
    scale = float(np.abs(B).max())
    if scale == 0.0:
        return np.zeros((0, M)), np.arange(M)
    u, piv, rank, info = lapack.dpstrf(B, lower=0, tol=-1.0)
    if info < 0:  # pragma: no cover - invalid argument
        return None
    piv = piv - 1
    U = np.triu(u)[:rank]
    Bp = B[np.ix_(piv, piv)]
    if np.abs(U.T @ U - Bp).max() > FACTOR_RTOL * scale * M:
        return None
    return U, piv


def inducing_form_function(terms, std: Standardisation, name: str = "gp") -> ca.Function:
    """Build ``name(z (D,1)) -> (mean (P,1), var (P,1), dmean (P,D))`` (original units; dmean = d mean / d z)
    from PredictiveTerms."""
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
    a = ca.vec(ca.repmat(zs, 1, P) * ca.DM(inv_ls.T))  # (P*D,): a_p stacked
    c_scaled = terms.centres * inv_ls[:, None, :]  # (P, M, D)
    summer_d = np.kron(np.eye(P), np.ones((1, D)))  # (P, P*D) block sums
    aa = ca.mtimes(_sparse_dm(summer_d), a * a)  # (P,)
    cross = ca.mtimes(_sparse_dm(_blkdiag(list(c_scaled))), a)  # (P*M,)
    cc = (c_scaled**2).sum(-1).reshape(P * M)
    expand = np.kron(np.eye(P), np.ones((M, 1)))  # (P*M, P) repeat per centre
    d2 = ca.mtimes(_sparse_dm(expand), aa) - 2.0 * cross + ca.DM(cc)
    log_sf2 = np.repeat(np.log(terms.signal_var), M)
    k = ca.exp(ca.DM(log_sf2) - 0.5 * ca.fmax(d2, 0.0))  # (P*M,) SE-ARD (4.16)
    summer = np.kron(np.eye(P), np.ones((1, M)))  # (P, P*M) block sums
    mean_s = ca.mtimes(_sparse_dm(summer * terms.alpha.reshape(1, P * M)), k)  # (P,)
    # gradient of the standardised mean in zs: -(a_p m_p - C_p^T (alpha_p * k_p)) / l_p
    c_alpha_t = _blkdiag([(c_scaled[p] * terms.alpha[p][:, None]).T for p in range(P)])  # (P*D, P*M)
    wc = ca.mtimes(_sparse_dm(c_alpha_t), k)  # (P*D,)
    m_rep = ca.mtimes(_sparse_dm(summer_d.T), mean_s)  # (P*D,) m_p repeated
    grad_s = -(a * m_rep - wc) * ca.DM(inv_ls.reshape(P * D))  # (P*D,) d m_p / d zs
    dmean = ca.reshape(grad_s, D, P).T * ca.DM(np.outer(std.y_std, 1.0 / std.z_std))  # (P, D) original units
    var_s = ca.DM(terms.signal_var) - _quadratic_forms(terms, k, P, M)
    mean = ca.DM(std.y_mean) + ca.DM(std.y_std) * mean_s
    var = ca.DM(std.y_std**2) * ca.fmax(var_s, 0.0)
    return ca.Function(name, [z], [mean, var, dmean], ["z"], ["mean", "var", "dmean"])


def _quadratic_forms(terms, k, P: int, M: int):
    """(P,) SX k_p^T B_p k_p: |U_p k_p[piv_p]|^2 where B_p >= 0, else |L^-1 k_p|^2 - |R L^-1 k_p|^2."""
    out = []
    for p in range(P):
        kp = k[p * M : (p + 1) * M]
        linv = solve_triangular(terms.chol[p], np.eye(M), lower=True)
        rp = None if terms.r is None else terms.r[p]
        fac = None if rp is None else variance_factor(linv, rp)  # without R, L^-1 is the single factor
        if fac is not None:
            U, piv = fac
            uk = ca.mtimes(_sparse_dm(U), kp[[int(i) for i in piv]]) if U.shape[0] else ca.SX(0, 1)
            out.append(ca.sumsqr(uk))
            continue
        ap = ca.mtimes(_sparse_dm(linv), kp)
        q = ca.sumsqr(ap)
        if rp is not None:
            q = q - ca.sumsqr(ca.mtimes(_sparse_dm(rp), ap))
        out.append(q)
    return ca.vertcat(*out)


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
