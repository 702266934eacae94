"""Objectives of the collapsed sparse GPs (FITC 4.23, VFE 4.26-4.27) in O(N M^2), batched over the P outputs.

See :mod:`gpmpc.gp.collapsed` for the formulas. Both use the whitened A = L^{-1} K_uf (VFE only needs A A^T and
A y, FITC also the per-sample diag(Q_ff)). Both build K_uf with
the fused :func:`gpmpc.gp.kernels.se_ard_cross`. VFE is :mod:`gpmpc.gp.vfe_bound` (hand-written gradient); FITC is
differentiated by autograd. The predictive mean at the training inputs is only computed when
asked for (training logs it every ``log_every`` iterations).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from gpmpc.errors import ConfigError
from gpmpc.gp.kernels import se_ard, se_ard_cross
from gpmpc.gp.linalg import robust_cholesky
from gpmpc.gp.svgp_objective import KUU_NAME
from gpmpc.gp.vfe_bound import B_NAME, vfe_bound

COLLAPSED_METHODS = ("fitc", "vfe")


def _check_method(method: str) -> None:
    if method not in COLLAPSED_METHODS:
        raise ConfigError("gp.method", f"unknown collapsed sparse method {method!r}", f"use one of {COLLAPSED_METHODS}")


def _kuu_chol(zu: torch.Tensor, ls: torch.Tensor, sf2: torch.Tensor, jitter: float) -> torch.Tensor:
    """L = chol(K_uu + jitter sf2 I), (P, M, M)."""
    M = zu.shape[1]
    eye = torch.eye(M, dtype=zu.dtype, device=zu.device)
    return robust_cholesky(se_ard(zu, zu, ls, sf2) + (jitter * sf2)[:, None, None] * eye, KUU_NAME)


def _woodbury_parts(
    method: str,
    xs: torch.Tensor,
    zu: torch.Tensor,
    ls: torch.Tensor,
    sf2: torch.Tensor,
    nv: torch.Tensor,
    jitter: float,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """L (P, M, M), A = L^{-1} K_uf (P, M, N), Lambda diagonal (P, N), L_B = chol(B) (P, M, M).

    Used for the posterior (prediction terms, q(v)); the training objective uses :func:`_objective`."""
    L = _kuu_chol(zu, ls, sf2, jitter)
    kuf = se_ard(zu, xs, ls, sf2)
    A = torch.linalg.solve_triangular(L, kuf, upper=False)
    if method == "fitc":
        lam = (sf2[:, None] - (A * A).sum(1)).clamp_min(0.0) + nv[:, None]  # diag(K_ff - Q_ff) + s2  (4.23)
    else:
        lam = nv[:, None].expand(A.shape[0], A.shape[2])
    Ai = A / lam[:, None, :]
    eye = torch.eye(zu.shape[1], dtype=zu.dtype, device=zu.device)
    LB = robust_cholesky(eye + Ai @ A.transpose(-1, -2), B_NAME)
    return L, A, lam, LB


MeanFn = Callable[[], torch.Tensor]


def _fitc(xs, ys, zu, ls, sf2, nv, jitter) -> tuple[torch.Tensor, MeanFn]:
    """FITC log marginal likelihood (4.23) by Woodbury with Lambda = diag(K_ff - Q_ff) + s2 I."""
    N, M = xs.shape[0], zu.shape[1]
    L = _kuu_chol(zu, ls, sf2, jitter)
    A = torch.linalg.solve_triangular(L, se_ard_cross(zu, xs, ls, sf2), upper=False)
    lam = (sf2[:, None] - (A * A).sum(1)).clamp_min(0.0) + nv[:, None]  # (P, N)
    Ai = A / lam[:, None, :]
    eye = torch.eye(M, dtype=xs.dtype, device=xs.device)
    LB = robust_cholesky(eye + Ai @ A.transpose(-1, -2), B_NAME)
    yt = ys.T
    c = torch.linalg.solve_triangular(LB, Ai @ yt[:, :, None], upper=False)  # L_B^{-1} A Lambda^{-1} y
    quad = (yt * yt / lam).sum(-1) - (c * c).sum((-1, -2))
    logdet = torch.log(lam).sum(-1) + 2.0 * torch.log(torch.diagonal(LB, dim1=-2, dim2=-1)).sum(-1)
    obj = -0.5 * quad - 0.5 * logdet - 0.5 * N * math.log(2.0 * math.pi)

    def mean() -> torch.Tensor:  # A^T B^{-1} A Lambda^{-1} y (4.24)
        with torch.no_grad():
            v = torch.linalg.solve_triangular(LB.detach().transpose(-1, -2), c.detach(), upper=True)
            return (v.transpose(-1, -2) @ A.detach())[:, 0, :]

    return obj, mean


def collapsed_objective(
    method: str,
    xs: torch.Tensor,
    ys: torch.Tensor,
    zu: torch.Tensor,
    ls: torch.Tensor,
    sf2: torch.Tensor,
    nv: torch.Tensor,
    jitter: float,
) -> tuple[torch.Tensor, MeanFn]:
    """Objective (P,) (differentiable, standardised units) and a callable giving the predictive mean at xs
    (P, N) on demand (detached; training only computes it at logged iterations). Arguments as
    :func:`collapsed_objective_std`."""
    _check_method(method)
    return (_fitc if method == "fitc" else vfe_bound)(xs, ys, zu, ls, sf2, nv, jitter)


def collapsed_objective_std(
    method: str,
    xs: torch.Tensor,
    ys: torch.Tensor,
    zu: torch.Tensor,
    ls: torch.Tensor,
    sf2: torch.Tensor,
    nv: torch.Tensor,
    jitter: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """FITC log marginal likelihood or VFE bound per output, standardised units (see module docstring).

    method "fitc" | "vfe"; xs (N, D), ys (N, P) standardised; zu (P, M, D); ls (P, D), sf2 (P,), nv (P,).
    Returns objective (P,) (differentiable) and the predictive mean at xs (P, N) (detached).
    """
    obj, mean = collapsed_objective(method, xs, ys, zu, ls, sf2, nv, jitter)
    return obj, mean()
