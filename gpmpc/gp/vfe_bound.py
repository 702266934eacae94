"""The VFE (Titsias) bound (4.26-4.27) with a hand-written gradient, batched over the P outputs.

Symbols (per output; batch dimension P in front of every array): N samples, M inducing inputs, D input
dimensions; K = K_uu + jitter I (M, M) = L L^T, L^-1 =: Li; K_uf (M, N); A = Li K_uf; C = A A^T; b = A y;
B = I + C / s2 = L_B L_B^T; c = L_B^-1 b / s2; v = B^-1 b / s2 (M,).

    F = -1/2 (y^T y / s2 - c^T c) - 1/2 (N log s2 + log|B|) - N/2 log 2 pi - (N sf2 - tr C) / (2 s2)   (4.26-4.27)

F depends on K and K_uf only through Q_ff = K_fu K^-1 K_uf, which gives the gradient in closed form:

    dF/dC = (I - B^-1 - v v^T) / (2 s2),  dF/db = v / s2
    dF/dK_uf = H K_uf + h y^T,  H = Li^T (I - B^-1 - v v^T) Li / s2,  h = Li^T v / s2
    dF/dK    = -1/2 Li^T (B + B^-1 - 2 I + v v^T) Li
    dF/ds2   = y^T y / (2 s2^2) - c^T c / s2 + v^T C v / (2 s2^2) - N / (2 s2) + tr(B^-1 C) / (2 s2^2)
               + (N sf2 - tr C) / (2 s2^2)

and, through the SE-ARD kernel (4.16) with E = dF/dK_uf * K_uf (elementwise), e = E 1, f = E^T 1,
E' = dF/dK * K_uu (without the jitter):

    dF/dz_md = ((E X)_md - z_md e_m) / l_d^2 + 2 ((E' Z)_md - z_md e'_m) / l_d^2
    dF/dl_d  = (sum_m e_m z_md^2 - 2 sum_m z_md (E X)_md + sum_n f_n x_nd^2) / l_d^3
               + sum_mm' E'_mm' (z_md - z_m'd)^2 / l_d^3
    dF/dsf2  = (sum E + sum E') / sf2 + jitter_rel tr(dF/dK) - N / (2 s2)

The backward pass is three GEMMs over N (H K_uf, its rank-one update, E X) where autograd's took about twice the
time on the UR10e bench data. The forward pass forms A = (L^-1) K_uf explicitly, one batched GEMM instead of a
triangular solve over N columns, and C = A A^T from it -- not C = L^-1 K_uf K_fu L^-T, which is cheaper but whose
rounding (entries ~N sf2^2) is amplified by 1/lambda_min(K_uu): with the long lengthscales and large signal
variances of the UR10e residuals that bound was noisy by ~0.2 nat and stalled the L-BFGS line search
(tests/gp/test_collapsed.py::test_vfe_bound_smooth_when_kuu_ill_conditioned). tests/gp/test_vfe_bound.py checks
the gradient against autograd through the dense N x N formulas and against finite differences.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from gpmpc.gp.kernels import se_ard, se_ard_cross
from gpmpc.gp.linalg import robust_cholesky
from gpmpc.gp.svgp_objective import KUU_NAME

B_NAME = "I + A Lambda^-1 A^T of output {index}"


def _sym(a: torch.Tensor) -> torch.Tensor:
    return 0.5 * (a + a.transpose(-1, -2))


class VFEBound(torch.autograd.Function):
    """F (P,) of (zu (P, M, D), ls (P, D), sf2 (P,), nv (P,)) for fixed xs (N, D), yt (P, N) and relative jitter;
    ``ctx.mean()`` is not available: use :func:`vfe_bound`, which also returns the predictive mean at xs."""

    @staticmethod
    def forward(ctx, zu, ls, sf2, nv, xs, yt, jitter: float, out: dict):  # noqa: D102 (see the class)
        N, M = xs.shape[0], zu.shape[1]
        eye = torch.eye(M, dtype=xs.dtype, device=xs.device)
        kuu = se_ard(zu, zu, ls, sf2)
        L = robust_cholesky(kuu + (jitter * sf2)[:, None, None] * eye, KUU_NAME)
        Li = torch.linalg.solve_triangular(L, eye, upper=False)
        kuf = se_ard_cross(zu, xs, ls, sf2)
        A = Li @ kuf  # one batched GEMM instead of a triangular solve over N columns
        C = A @ A.transpose(-1, -2)
        b = (yt[:, None, :] @ A.transpose(-1, -2)).transpose(-1, -2)  # A y; as y^T A^T: 5x faster batched here
        B = eye + C / nv[:, None, None]
        LB = robust_cholesky(B, B_NAME)
        c = torch.linalg.solve_triangular(LB, b, upper=False) / nv[:, None, None]  # L_B^-1 b / s2
        yy = (yt * yt).sum(-1)
        cc = (c * c).sum((-1, -2))
        quad = yy / nv - cc  # y^T (Q_ff + s2 I)^-1 y (Woodbury)
        logdet = N * torch.log(nv) + 2.0 * torch.log(torch.diagonal(LB, dim1=-2, dim2=-1)).sum(-1)
        trC = torch.diagonal(C, dim1=-2, dim2=-1).sum(-1)
        trace = N * sf2 - trC  # tr(K_ff - Q_ff)
        obj = -0.5 * quad - 0.5 * logdet - 0.5 * N * math.log(2.0 * math.pi) - 0.5 * trace / nv  # (4.26-4.27)
        v = torch.linalg.solve_triangular(LB.transpose(-1, -2), c, upper=True)  # B^-1 b / s2 (P, M, 1)
        w = Li.transpose(-1, -2) @ v  # K^-1 K_uf y-weights: the mean at xs is s2 h^T K_uf = w^T K_uf (4.29)
        out["mean"] = lambda: (w.transpose(-1, -2) @ kuf)[:, 0, :]
        ctx.jitter = jitter
        ctx.save_for_backward(zu, ls, sf2, nv, xs, yt, kuu, Li, kuf, C, B, LB, v, yy, cc, trC)
        return obj

    @staticmethod
    def backward(ctx, g: torch.Tensor):  # noqa: D102 (see the module docstring)
        zu, ls, sf2, nv, xs, yt, kuu, Li, kuf, C, B, LB, v, yy, cc, trC = ctx.saved_tensors
        N, M = xs.shape[0], zu.shape[1]
        eye = torch.eye(M, dtype=xs.dtype, device=xs.device)
        s2 = nv[:, None, None]
        Binv = torch.cholesky_inverse(LB)
        vvT = v @ v.transpose(-1, -2)
        LiT = Li.transpose(-1, -2)
        H = _sym(LiT @ (eye - Binv - vvT) @ Li) / s2  # dF/dK_uf = H K_uf + h y^T
        h = (LiT @ v) / s2
        E = torch.bmm(H, kuf).baddbmm_(h, yt[:, None, :]).mul_(kuf)  # dF/dK_uf * K_uf
        dK = -0.5 * _sym(LiT @ (B + Binv - 2.0 * eye + vvT) @ Li)  # dF/dK
        Ep = dK * kuu  # dF/dK * K_uu (jitter excluded: it is sf2-proportional, below)
        e, f, ep = E.sum(-1), E.sum(-2), Ep.sum(-1)  # (P, M), (P, N), (P, M)
        EX = E @ xs.T.contiguous().T  # (P, M, D); X in column-major layout: ~25 % faster GEMM here
        w2 = ls.pow(-2)[:, None, :]
        dzu = (EX - zu * e[..., None]) * w2 + 2.0 * (Ep @ zu - zu * ep[..., None]) * w2
        diff = zu[:, :, None, :] - zu[:, None, :, :]  # (P, M, M, D)
        dls = (
            (e[..., None] * zu * zu).sum(1)
            - 2.0 * (zu * EX).sum(1)
            + f @ (xs * xs)
            + (Ep[..., None] * diff * diff).sum((1, 2))
        ) / ls.pow(3)
        trdK = torch.diagonal(dK, dim1=-2, dim2=-1).sum(-1)
        dsf2 = (E.sum((-1, -2)) + Ep.sum((-1, -2))) / sf2 + ctx.jitter * trdK - 0.5 * N / nv
        vCv = (v.transpose(-1, -2) @ C @ v)[:, 0, 0]
        trBC = (Binv * C).sum((-1, -2))
        dnv = (0.5 * yy - cc * nv + 0.5 * vCv - 0.5 * N * nv + 0.5 * trBC + 0.5 * (N * sf2 - trC)) / nv**2
        gz, gr = g[:, None, None], g[:, None]
        return dzu * gz, dls * gr, dsf2 * g, dnv * g, None, None, None, None


def vfe_bound(
    xs: torch.Tensor,
    ys: torch.Tensor,
    zu: torch.Tensor,
    ls: torch.Tensor,
    sf2: torch.Tensor,
    nv: torch.Tensor,
    jitter: float,
) -> tuple[torch.Tensor, Callable[[], torch.Tensor]]:
    """VFE bound (P,) (differentiable in zu, ls, sf2, nv by :class:`VFEBound`) and a callable giving the predictive
    mean at xs (P, N), detached (formed inside the forward pass, outside the graph). xs (N, D), ys (N, P)
    standardised; zu (P, M, D); ls (P, D); sf2, nv (P,)."""
    out: dict = {}
    obj = VFEBound.apply(zu, ls, sf2, nv, xs, ys.T.contiguous(), float(jitter), out)
    return obj, out["mean"]
