"""SVGP objective and q(v) updates (whitened; see :mod:`gpmpc.gp.svgp`): the minibatch ELBO (4.30), the
collapsed (Titsias) optimum of q(v) and one natural-gradient step of q(v)."""

from __future__ import annotations

import math

import torch

from gpmpc.gp.kernels import se_ard
from gpmpc.gp.linalg import robust_cholesky

KUU_NAME = "K_uu of output {index}"


# ---- ELBO (4.30) and collapsed q ------------------------------------------------------------------
def _whitened_projection(
    zu: torch.Tensor, x: torch.Tensor, ls: torch.Tensor, sf2: torch.Tensor, jitter: float
) -> torch.Tensor:
    """A = L^{-1} K_uf (P, M, n) with L = chol(K_uu + jitter sf2 I)."""
    M = zu.shape[1]
    # one kernel evaluation for [K_uu, K_ux] (fewer small torch ops per minibatch step)
    both = torch.cat([zu, x.expand(zu.shape[0], *x.shape)], dim=1)
    k = se_ard(zu, both, ls, sf2)
    eye = torch.eye(M, dtype=zu.dtype, device=zu.device)
    L = robust_cholesky(k[:, :, :M] + (jitter * sf2)[:, None, None] * eye, KUU_NAME)
    return torch.linalg.solve_triangular(L, k[:, :, M:], upper=False)


def svgp_elbo_std(
    x: torch.Tensor,
    y: torch.Tensor,
    num_data: int,
    zu: torch.Tensor,
    q_mu: torch.Tensor,
    q_sqrt: torch.Tensor,
    ls: torch.Tensor,
    sf2: torch.Tensor,
    noise_var: torch.Tensor,
    jitter: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Minibatch estimate of the ELBO (4.30) per output, standardised units.

    x (B, D), y (B, P) standardised batch; num_data N scales the data term by N/B. zu (P, M, D),
    q_mu (P, M), q_sqrt (P, M, M) (lower triangle used). Returns elbo (P,) and the predictive mean
    at x (P, B).
    """
    A = _whitened_projection(zu, x, ls, sf2, jitter)
    Ls = torch.tril(q_sqrt)
    mean = (A * q_mu[:, :, None]).sum(1)  # (P, B)   (4.28) mean, whitened
    sa = Ls.transpose(-1, -2) @ A
    var = sf2[:, None] - (A * A).sum(1) + (sa * sa).sum(1)  # (4.28) variance
    yt = y.T
    ell = -0.5 * torch.log(2.0 * math.pi * noise_var)[:, None] - 0.5 * ((yt - mean) ** 2 + var) / noise_var[:, None]
    M = q_mu.shape[1]
    diag = torch.diagonal(Ls, dim1=-2, dim2=-1)
    kl = 0.5 * (
        (Ls * Ls).sum((-1, -2)) + (q_mu * q_mu).sum(-1) - M - torch.log(diag * diag).sum(-1)
    )  # KL(q(v) || N(0, I))
    return ell.sum(1) * (num_data / x.shape[0]) - kl, mean, A


def collapsed_q(
    xs: torch.Tensor,
    ys: torch.Tensor,
    zu: torch.Tensor,
    ls: torch.Tensor,
    sf2: torch.Tensor,
    noise_var: torch.Tensor,
    jitter: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Optimal whitened q(v) for fixed hyperparameters (Titsias 2009): S = (I + A A^T/s2)^{-1},
    m = S A y / s2, A = L^{-1} K_uf. Returns q_mu (P, M), q_sqrt = chol(S) (P, M, M)."""
    A = _whitened_projection(zu, xs, ls, sf2, jitter)
    M = zu.shape[1]
    B = torch.eye(M, dtype=xs.dtype, device=xs.device) + (A @ A.transpose(-1, -2)) / noise_var[:, None, None]
    LB = robust_cholesky(B, "I + A A^T / sigma_n^2 of output {index}")
    rhs = (A @ ys.T[:, :, None]) / noise_var[:, None, None]
    q_mu = torch.cholesky_solve(rhs, LB)[..., 0]
    S = torch.cholesky_inverse(LB)
    return q_mu, robust_cholesky(0.5 * (S + S.transpose(-1, -2)), "S of output {index}")


def natgrad_q(
    q_mu: torch.Tensor,
    q_sqrt: torch.Tensor,
    A: torch.Tensor,
    y: torch.Tensor,
    noise_var: torch.Tensor,
    scale: float,
    step: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """One natural-gradient step of the whitened q(v) on a minibatch (Hensman et al. 2013).

    For a Gaussian likelihood the natural gradient step of size ``step`` (gamma) mixes the natural
    parameters: Lambda' = (1-gamma) S^{-1} + gamma (I + scale A A^T / s2),
    eta' = (1-gamma) S^{-1} m + gamma scale A y / s2, with A = L^{-1} K_ub (P, M, B), y (P, B),
    scale = N / B. gamma = 1 on the full batch gives :func:`collapsed_q`. Returns (q_mu, q_sqrt).
    """
    M = q_mu.shape[1]
    eye = torch.eye(M, dtype=q_mu.dtype, device=q_mu.device)
    prec = torch.cholesky_inverse(torch.tril(q_sqrt))
    eta = (prec @ q_mu[:, :, None])[..., 0]
    w = scale / noise_var[:, None, None]
    prec_hat = eye + w * (A @ A.transpose(-1, -2))
    eta_hat = (w * (A @ y[:, :, None]))[..., 0]
    prec_new = (1.0 - step) * prec + step * prec_hat
    eta_new = (1.0 - step) * eta + step * eta_hat
    Lp = robust_cholesky(0.5 * (prec_new + prec_new.transpose(-1, -2)), "q(v) precision of output {index}")
    S = torch.cholesky_inverse(Lp)
    q_mu_new = torch.cholesky_solve(eta_new[:, :, None], Lp)[..., 0]
    return q_mu_new, robust_cholesky(0.5 * (S + S.transpose(-1, -2)), "S of output {index}")
