"""CasADi SX export of the inducing-point prediction form shared by all GP methods (4.35, 4.52), with the
mean's Jacobian in closed form.

All P outputs are stacked into one vectorised expression with the trained constants baked in
(zs standardised input, a_p = zs / l_p, C_p (M, D) centres / l_p, all per output p):

    d2_pm   = |a_p|^2 - 2 C_p a_p + |C_p|_row^2               squared scaled distance (as in predict)
    k_pm    = exp(log sf2_p - 0.5 max(d2_pm, 0))            SE-ARD (4.16)
    m_p     = alpha_p^T k_p                                  mean (4.35)/(4.52), standardised
    dm_p/dzs = -(a_p m_p - C_p^T (alpha_p * k_p)) / l_p      its gradient: sum_m alpha_pm dk_pm/dzs
    var_p   = sf2_p - k_p^T B_p k_p,  B_p = L^-T (I - R^T R) L^-1        latent variance (R = 0: exact GP)
            = sf2_p - |Lt_p^-1 k_p|^2,  Lt Lt^T = L (I - R^T R)^-1 L^T   (forward substitution with Lt)

The Jacobian reuses k and m (about half the instructions of automatic differentiation of the mean). The
variance is one forward substitution with the lower-triangular Lt_p = L_p V_p^-T, where I - R^T R = V V^T with
V upper triangular (so V^T L^-1 = Lt^-1 is lower triangular): M^2/2 multiply-adds, as many as one triangular
matrix product, but backward stable. Near the data var_p / sf2_p is ~1e-5 and sf2_p - k^T B k cancels; an
explicit B (entries ~ sf2 / lambda_min(K_uu)) or an explicit L^-1 amplifies the rounding of k by cond(K_uu),
the substitution does not (it matches ``predict()``, which substitutes with L and adds |R L^-1 k|^2). Where
I - R^T R is not positive definite (e.g. an SVGP whose q(u) is wider than the prior) the variance is
sf2 - |a|^2 + |R a|^2 with a = L^-1 k by substitution, as in ``predict()`` (twice the multiply-adds).
Constant matrices are stored sparse (triangular, block-diagonal), so the expression has O(P M (M + D)) nodes.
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


def variance_cholesky(chol: np.ndarray, r: np.ndarray | None) -> np.ndarray | None:
    """Lower-triangular Lt with k^T L^-T (I - R^T R) L^-1 k = |Lt^-1 k|^2 (Lt Lt^T = L (I - R^T R)^-1 L^T);
    Lt = L without R. None when I - R^T R is not positive definite in float64 (then the two-term form is used)."""
    if r is None:
        return chol
    M = chol.shape[0]
    inner = np.eye(M) - r.T @ r
    flip = np.eye(M)[::-1]
    try:  # I - R^T R = V V^T with V upper triangular: V = J chol(J (I - R^T R) J) J
        v = flip @ np.linalg.cholesky(flip @ (0.5 * (inner + inner.T)) @ flip) @ flip
    except np.linalg.LinAlgError:
        return None
    lt = np.tril(solve_triangular(v, chol.T, lower=False).T)  # L V^-T (lower triangular)
    if not np.all(np.isfinite(lt)) or np.any(np.diagonal(lt) <= 0.0):
        return None
    return lt


def forward_substitution(lower: np.ndarray, b) -> list:
    """SX entries of x = lower^-1 b (one multiply-add per structural nonzero, one multiply per row by the
    precomputed reciprocal of the diagonal)."""
    x: list = []
    for i in range(lower.shape[0]):
        acc = b[i]
        for j in np.flatnonzero(lower[i, :i]):
            acc = acc - float(lower[i, j]) * x[j]
        x.append(acc * (1.0 / float(lower[i, i])))
    return x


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
    """(P,) SX k_p^T B_p k_p: |Lt_p^-1 k_p|^2 (:func:`variance_cholesky`), else |a|^2 - |R a|^2, a = L^-1 k_p."""
    out = []
    for p in range(P):
        kp = k[p * M : (p + 1) * M]
        rp = None if terms.r is None else terms.r[p]
        lt = variance_cholesky(terms.chol[p], rp)
        if lt is not None:
            out.append(ca.sumsqr(ca.vertcat(*forward_substitution(lt, kp))))
            continue
        ap = ca.vertcat(*forward_substitution(terms.chol[p], kp))
        out.append(ca.sumsqr(ap) - ca.sumsqr(ca.mtimes(_sparse_dm(rp), ap)))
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
