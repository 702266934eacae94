"""The VFE (Titsias) bound (4.26-4.27) and its gradient in closed form, one output at a time, in numpy.

Symbols (one output): N samples, M inducing inputs, D input dimensions; K = K_uu + jitter sf2 I (M, M) = L L^T,
L^-1 =: Li; K_uf (M, N); A = Li K_uf; C = A A^T; b = A y; B = I + C / s2 = L_B L_B^T; c = L_B^-1 b / s2;
v = B^-1 b / s2 (M,).

    F = -1/2 (y^T y / s2 - c^T c) - 1/2 (N log s2 + log|B|) - N/2 log 2 pi - (N sf2 - tr C) / (2 s2)   (4.26-4.27)

F depends on K and K_uf only through Q_ff = K_fu K^-1 K_uf, which gives the gradient in closed form:

    dF/dC = (I - B^-1 - v v^T) / (2 s2),  dF/db = v / s2
    dF/dK_uf = H K_uf + h y^T,  H = Li^T (I - B^-1 - v v^T) Li / s2,  h = Li^T v / s2
    dF/dK    = -1/2 Li^T (B + B^-1 - 2 I + v v^T) Li
    dF/ds2   = y^T y / (2 s2^2) - c^T c / s2 + v^T C v / (2 s2^2) - N / (2 s2) + tr(B^-1 C) / (2 s2^2)
               + (N sf2 - tr C) / (2 s2^2)

and, through the SE-ARD kernel (4.16) with E = dF/dK_uf * K_uf (elementwise), e = E 1, f = E^T 1,
E' = dF/dK * K_uu (without the jitter), e' = E' 1:

    dF/dz_md = ((E X)_md - z_md e_m) / l_d^2 + 2 ((E' Z)_md - z_md e'_m) / l_d^2
    dF/dl_d  = (sum_m (e_m + 2 e'_m) z_md^2 - 2 sum_m z_md ((E X)_md + (E' Z)_md) + sum_n f_n x_nd^2) / l_d^3
    dF/dsf2  = (sum E + sum E') / sf2 + jitter tr(dF/dK) - N / (2 s2)

Escalated jitter (:func:`gpmpc.gp.linalg.robust_cholesky`) is a constant, as under autograd.

Why numpy, one output per call (measured on the 2-core machine, AMD EPYC without AVX-512, the UR10e bench shape
N 2700, D 18, M 20): one value and gradient took 1.3 ms here against 2.2 ms for the same formulas batched in torch
(whose MKL GEMMs run at ~20 GFLOP/s on this CPU, OpenBLAS' at ~30), and the result of an output does not depend on
which other outputs are evaluated beside it (batched GEMMs round differently with the batch size), so the outputs
can be trained in parallel threads with results that do not depend on the thread count
(:mod:`gpmpc.gp.vfe_train`). The exp of K_uf runs in torch (its vectorised exp took 120 us for the 54 000 entries,
numpy's 300 us on this CPU). The forward pass forms A = (L^-1) K_uf explicitly and C = A A^T from it -- not
C = L^-1 K_uf K_fu L^-T, whose rounding (entries ~N sf2^2) is amplified by 1/lambda_min(K_uu): with the long
lengthscales and large signal variances of the UR10e residuals that bound was noisy by ~0.2 nat and stalled the
L-BFGS line search (tests/gp/test_collapsed.py::test_vfe_bound_smooth_when_kuu_ill_conditioned).

:class:`VFEBound` is the torch view of the same computation (autograd.Function, looping over the outputs) for the
callers that work in torch: the model's ``objective()``, Adam and the summed L-BFGS. tests/gp/test_vfe_bound.py
checks both against autograd through the dense N x N formulas and against finite differences.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from scipy.linalg.lapack import dpotrf, dtrtri

from gpmpc.errors import NumericalError
from gpmpc.gp.linalg import robust_cholesky
from gpmpc.gp.svgp_objective import KUU_NAME

B_NAME = "I + A Lambda^-1 A^T of output {index}"
LOG_2PI = math.log(2.0 * math.pi)


@dataclass(frozen=True)
class TrainingInputs:
    """The training inputs in the layouts the bound uses: x (N, D), x_sq = x * x (N, D)."""

    x: np.ndarray
    x_sq: np.ndarray

    @classmethod
    def of(cls, x: np.ndarray) -> TrainingInputs:
        x = np.ascontiguousarray(x, dtype=np.float64)
        return cls(x, x * x)


@dataclass(frozen=True)
class VFEValue:
    """F and dF/d(z (M, D), ls (D,), sf2, s2) of one output; ``mean_weights`` (M,) w with the predictive mean at the
    training inputs w^T K_uf (4.29): :meth:`mean`."""

    F: float
    dz: np.ndarray
    dls: np.ndarray
    dsf2: float
    ds2: float
    mean_weights: np.ndarray
    kuf: np.ndarray

    def mean(self) -> np.ndarray:
        """Predictive mean at the training inputs (N,), standardised units."""
        return self.mean_weights @ self.kuf


def _factor(a: np.ndarray, what: str) -> tuple[np.ndarray, np.ndarray]:
    """Lower Cholesky factor L of a and L^-1; where LAPACK fails, robust_cholesky's deterministic jitter escalation
    (the one rule). ``what``: the matrix, for errors."""
    L, info = dpotrf(a, lower=1, clean=1) if np.isfinite(a).all() else (a, -1)
    if info != 0:
        L = robust_cholesky(torch.from_numpy(a)[None], what).numpy()[0]
    Li, info = dtrtri(L, lower=1)
    if info != 0:
        raise NumericalError(what, f"triangular inverse failed (LAPACK info {info})", "raise gp.jitter")
    return L, Li


def vfe_value_and_grad(
    xs: TrainingInputs,
    y: np.ndarray,
    z: np.ndarray,
    ls: np.ndarray,
    sf2: float,
    s2: float,
    jitter: float,
    index: int = 0,
) -> VFEValue:
    """The bound (4.26-4.27) of one output and its gradient (module docstring). y (N,) standardised targets; z (M, D)
    inducing inputs; ls (D,) lengthscales, sf2 signal and s2 noise variance (standardised units); jitter relative to
    sf2; ``index``: the output, for error messages."""
    x, N, M = xs.x, xs.x.shape[0], z.shape[0]
    eye = np.eye(M)
    w = ls**-2
    zw = z * w
    zs = z / ls  # K_uu as se_ard forms it (4.16)
    zz_s = (zs * zs).sum(-1)
    kuu = sf2 * np.exp(-0.5 * np.maximum(zz_s[:, None] + zz_s[None, :] - 2.0 * zs @ zs.T, 0.0))
    L, Li = _factor(kuu + jitter * sf2 * eye, KUU_NAME.format(index=index))
    kuf_y = np.empty((M + 1, N))  # [K_uf; y^T]: dF/dK_uf = [H, h] [K_uf; y^T] in one GEMM
    kuf, kuf_y[M] = kuf_y[:M], y
    np.matmul(zw, x.T, out=kuf)
    kuf += (math.log(sf2) - 0.5 * (z * zw).sum(-1))[:, None]
    kuf += -0.5 * (xs.x_sq @ w)
    torch.from_numpy(kuf).exp_()  # K_uf (4.16), in place
    A = Li @ kuf
    C = A @ A.T
    b = A @ y
    B = eye + C / s2
    LB, LBi = _factor(B, B_NAME.format(index=index))
    c = LBi @ b / s2
    yy, cc, trC = float(y @ y), float(c @ c), float(np.trace(C))
    quad = yy / s2 - cc  # y^T (Q_ff + s2 I)^-1 y (Woodbury)
    logdet = N * math.log(s2) + 2.0 * float(np.log(np.diagonal(LB)).sum())
    F = -0.5 * quad - 0.5 * logdet - 0.5 * N * LOG_2PI - 0.5 * (N * sf2 - trC) / s2  # (4.26-4.27)
    Binv = LBi.T @ LBi
    v = LBi.T @ c  # B^-1 b / s2
    vv = np.outer(v, v)
    H = Li.T @ (eye - Binv - vv) @ Li / s2  # dF/dK_uf = H K_uf + h y^T
    H = 0.5 * (H + H.T)
    h = Li.T @ v / s2
    E = np.hstack([H, h[:, None]]) @ kuf_y
    E *= kuf  # dF/dK_uf * K_uf
    dK = Li.T @ (B + Binv - 2.0 * eye + vv) @ Li
    dK = -0.25 * (dK + dK.T)  # dF/dK
    Ep = dK * kuu  # jitter excluded: it is sf2-proportional, in dsf2
    e, f, ep = E.sum(-1), E.sum(0), Ep.sum(-1)
    EX, EpZ = E @ x, Ep @ z
    dz = (EX - z * e[:, None] + 2.0 * (EpZ - z * ep[:, None])) * w
    dls = (((e + 2.0 * ep)[:, None] * z * z).sum(0) - 2.0 * (z * (EX + EpZ)).sum(0) + f @ xs.x_sq) / ls**3
    dsf2 = (float(e.sum()) + float(ep.sum())) / sf2 + jitter * float(np.trace(dK)) - 0.5 * N / s2
    vCv, trBC = float(v @ C @ v), float((Binv * C).sum())
    ds2 = (0.5 * yy - cc * s2 + 0.5 * vCv - 0.5 * N * s2 + 0.5 * trBC + 0.5 * (N * sf2 - trC)) / s2**2
    return VFEValue(F, dz, dls, dsf2, ds2, Li.T @ v, kuf)


class VFEBound(torch.autograd.Function):
    """F (P,) of (zu (P, M, D), ls (P, D), sf2 (P,), nv (P,)) for fixed xs (N, D), yt (P, N) and relative jitter:
    :func:`vfe_value_and_grad` per output (on the CPU; tensors elsewhere are copied there and back)."""

    @staticmethod
    def forward(ctx, zu, ls, sf2, nv, xs, yt, jitter: float, out: dict):  # noqa: D102 (see the class)
        cpu = lambda t: t.detach().cpu().numpy()  # noqa: E731
        inputs, y = TrainingInputs.of(cpu(xs)), cpu(yt)
        z, l, s, n = cpu(zu), cpu(ls), cpu(sf2), cpu(nv)
        vals = [vfe_value_and_grad(inputs, y[p], z[p], l[p], s[p], n[p], jitter, p) for p in range(z.shape[0])]
        like = lambda a: torch.as_tensor(np.asarray(a), dtype=zu.dtype, device=zu.device)  # noqa: E731
        out["mean"] = lambda: like([v.mean() for v in vals])
        ctx.grads = [like([getattr(v, k) for v in vals]) for k in ("dz", "dls", "dsf2", "ds2")]
        return like([v.F for v in vals])

    @staticmethod
    def backward(ctx, g: torch.Tensor):  # noqa: D102 (see the module docstring)
        dz, dls, dsf2, ds2 = ctx.grads
        return dz * g[:, None, None], dls * g[:, None], dsf2 * g, ds2 * g, None, None, None, None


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
    mean at xs (P, N), detached. xs (N, D), ys (N, P) standardised; zu (P, M, D); ls (P, D); sf2, nv (P,)."""
    out: dict = {}
    obj = VFEBound.apply(zu, ls, sf2, nv, xs, ys.T.contiguous(), float(jitter), out)
    return obj, out["mean"]
