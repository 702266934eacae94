"""Cholesky factorisation with escalating jitter; never returns NaN, raises NumericalError instead."""

from __future__ import annotations

import logging

import numpy as np
import torch

from gpmpc.errors import NumericalError

log = logging.getLogger(__name__)

CHOLESKY_FIX = (
    "raise the noise floor (gp.noise_std_floor), remove duplicate or near-duplicate inputs, "
    "use fewer inducing points, or allow more jitter (max_jitter)"
)


def _name(what: str, index: tuple[int, ...]) -> str:
    """Format ``what`` (may contain ``{index}``) for batch element ``index``."""
    if "{index}" not in what:
        return what if not index else f"{what} (batch element {index if len(index) > 1 else index[0]})"
    return what.format(index=index if len(index) != 1 else index[0])


def condition_estimate(a: np.ndarray) -> tuple[float, float, float]:
    """(condition number estimate, smallest eigenvalue, largest eigenvalue) of the symmetric part of ``a``."""
    sym = 0.5 * (a + a.T)
    if not np.all(np.isfinite(sym)):
        return float("inf"), float("nan"), float("nan")
    ev = np.linalg.eigvalsh(sym)
    lo, hi = float(ev[0]), float(ev[-1])
    cond = abs(hi) / lo if lo > 0 else float("inf")
    return cond, lo, hi


def robust_cholesky(
    a: torch.Tensor,
    what: str = "kernel matrix",
    *,
    initial_jitter: float = 1e-10,
    max_jitter: float = 1e-4,
    factor: float = 10.0,
    return_jitter: bool = False,
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """Lower Cholesky factor of a (batch of) symmetric positive-definite matrices.

    a: (..., n, n). First tries plain Cholesky; for each batch element that fails, adds
    ``jitter * mean(diag)`` to its diagonal with jitter = initial_jitter, initial_jitter*factor, ...
    up to max_jitter (relative). Differentiable (torch autograd flows through the jittered matrix).

    what: name of the matrix for error messages, may contain ``{index}`` (batch index, e.g.
    ``"K_uu of output {index}"``).
    Returns L (..., n, n) [and the absolute jitter added per batch element, shape (...,)].
    Raises NumericalError for non-finite input or if even max_jitter fails (with a condition estimate).
    """
    if a.shape[-1] != a.shape[-2] or a.ndim < 2:
        raise NumericalError(
            what, f"expected a square matrix, got shape {tuple(a.shape)}", "this is a programming error in the caller"
        )
    batch_shape = a.shape[:-2]
    n = a.shape[-1]
    L, info = torch.linalg.cholesky_ex(a)
    if bool(((info == 0).all() & torch.isfinite(L.detach()).all()).item()):  # fast path, one sync
        if return_jitter:
            return L, torch.zeros(batch_shape, dtype=a.dtype, device=a.device)
        return L
    finite = torch.isfinite(a.detach()).reshape(*batch_shape, -1).all(-1)
    if not bool(finite.all()):
        idx = tuple(int(i) for i in torch.nonzero(~finite)[0]) if batch_shape else ()
        raise NumericalError(
            _name(what, idx),
            "matrix contains non-finite entries (NaN or inf)",
            "check the training data and hyperparameters for NaN/inf (e.g. lower the learning rate)",
        )
    eye = torch.eye(n, dtype=a.dtype, device=a.device)
    a_d = a.detach()
    jitter = torch.zeros(batch_shape, dtype=a.dtype, device=a.device)
    bad = (info != 0) | ~torch.isfinite(L.detach()).reshape(*batch_shape, -1).all(-1)
    scale = torch.diagonal(a_d, dim1=-2, dim2=-1).abs().mean(-1).clamp_min(torch.finfo(a.dtype).tiny)
    rel = initial_jitter
    # find the smallest sufficient jitter per batch element on the detached matrix ...
    while bool(bad.any()):
        if rel > max_jitter * (1.0 + 1e-12):
            idx = tuple(int(i) for i in torch.nonzero(bad)[0]) if batch_shape else ()
            mat = a_d[idx].cpu().numpy() if idx else a_d.cpu().numpy()
            cond, lo, hi = condition_estimate(mat)
            raise NumericalError(
                _name(what, idx),
                f"Cholesky failed even with relative jitter {max_jitter:.1e}; condition number estimate "
                f"{cond:.3e} (eigenvalues in [{lo:.3e}, {hi:.3e}])",
                CHOLESKY_FIX,
            )
        jitter = torch.where(bad, rel * scale, jitter)
        L_try, info = torch.linalg.cholesky_ex(a_d + jitter[..., None, None] * eye)
        ok_now = (info == 0) & torch.isfinite(L_try).reshape(*batch_shape, -1).all(-1)
        bad = bad & ~ok_now
        rel *= factor
    log.debug("%s: Cholesky needed relative jitter up to %.1e", what, rel / factor)
    # ... then factorise once more on the graph (the failed first attempt must not take part in autograd)
    L = torch.linalg.cholesky(a + jitter[..., None, None] * eye)
    return (L, jitter) if return_jitter else L


def cholesky_np(a: np.ndarray, what: str = "kernel matrix", **kwargs) -> np.ndarray:
    """numpy wrapper of :func:`robust_cholesky` (float64); same keyword arguments."""
    L = robust_cholesky(torch.as_tensor(np.asarray(a, dtype=np.float64)), what, **kwargs)
    return L.numpy()
