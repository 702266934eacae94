"""Squared-exponential ARD kernel (thesis eq. 4.16), batched over the P outputs, and positivity transforms.

All kernel computations here run in torch float64 on *standardised* inputs (see
:class:`gpmpc.gp.dataset.Standardisation`). One independent GP per output dimension: the leading
batch dimension of every hyperparameter tensor is the output index ``p in 0..P-1``.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import os
from collections.abc import Iterator

import numpy as np
import torch

DTYPE = torch.float64


def available_cores() -> int:
    """CPU cores this process may run on (sched affinity where the OS has it, else os.cpu_count())."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - macOS / Windows
        return max(1, os.cpu_count() or 1)


def resolve_threads(num_threads: int | None) -> int:
    """Thread count for ``num_threads``: None or 0 -> all available cores, else the value itself."""
    return available_cores() if not num_threads else int(num_threads)


@contextlib.contextmanager
def torch_threads(num_threads: int | None) -> Iterator[None]:
    """Temporarily set torch's intra-op thread count (None or 0: all available cores); restored on exit."""
    old = torch.get_num_threads()
    torch.set_num_threads(resolve_threads(num_threads))
    try:
        yield
    finally:
        torch.set_num_threads(old)


def with_torch_threads(fn):
    """Decorator: run ``fn`` under :func:`torch_threads` with the value of its ``num_threads`` argument."""
    sig = inspect.signature(fn)
    default = sig.parameters["num_threads"].default

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with torch_threads(sig.bind(*args, **kwargs).arguments.get("num_threads", default)):
            return fn(*args, **kwargs)

    return wrapper


#: |raw| beyond which a raw (log-space) hyperparameter saturates: exp(+-50) = 5e21 / 2e-22 keeps every kernel matrix
#: finite. Fitted values stay inside (|raw| <= 30 in the fits measured); only a line-search trial step of
#: L-BFGS ever goes beyond, and there it must see a finite (bad) objective to backtrack from, not inf/NaN.
RAW_LOG_BOUND = 50.0


def positive_np(x: np.ndarray) -> np.ndarray:
    """Positivity transform used for every hyperparameter: ``exp(x)``, x clipped to +-RAW_LOG_BOUND (numpy).

    exp (log-space parameters) rather than softplus: lengthscales and variances are scale
    parameters that may need to move by orders of magnitude, which Adam's bounded step sizes only
    achieve quickly in log space.
    """
    return np.exp(np.clip(np.asarray(x, dtype=np.float64), -RAW_LOG_BOUND, RAW_LOG_BOUND))


def inv_positive_np(y: np.ndarray) -> np.ndarray:
    """Inverse of :func:`positive_np` for ``y > 0``."""
    return np.log(np.asarray(y, dtype=np.float64))


def positive(x: torch.Tensor) -> torch.Tensor:
    """Torch version of :func:`positive_np` (zero gradient beyond the bound)."""
    return torch.exp(torch.clamp(x, -RAW_LOG_BOUND, RAW_LOG_BOUND))


def se_ard(x1: torch.Tensor, x2: torch.Tensor, lengthscale: torch.Tensor, signal_var: torch.Tensor) -> torch.Tensor:
    """SE-ARD covariance ``sf2_p * exp(-0.5 * sum_d (x1_d - x2_d)^2 / l_pd^2)`` (eq. 4.16).

    x1: (n, D) or (P, n, D); x2: (m, D) or (P, m, D); lengthscale: (P, D); signal_var: (P,).
    Returns (P, n, m). Squared distances are formed from scaled inputs and clamped at 0.
    """
    ls = lengthscale[:, None, :]
    a = x1 / ls  # (P, n, D)
    b = x2 / ls  # (P, m, D)
    aa = (a * a).sum(-1)[:, :, None]
    bb = (b * b).sum(-1)[:, None, :]
    sq = (aa + bb - 2.0 * a @ b.transpose(-1, -2)).clamp_min(0.0)
    return signal_var[:, None, None] * torch.exp(-0.5 * sq)


def se_ard_cross(z: torch.Tensor, x: torch.Tensor, lengthscale: torch.Tensor, signal_var: torch.Tensor) -> torch.Tensor:
    """Cross-covariance K_zx (P, M, N) of SE-ARD (eq. 4.16) for the large training-time matrices, fused.

    z: (P, M, D) (e.g. inducing inputs), x: (N, D) shared by all outputs; lengthscale (P, D), signal_var (P,).
    Evaluated as exp(log sf2 - |z|_W^2 / 2 - |x|_W^2 / 2 + z^T W x) with W = diag(l^-2): one GEMM and two
    in-place adds before the exp, i.e. few passes over the (P, M, N) array (memory-bound on CPUs). No clamp of
    the squared distance: a rounding-level negative distance gives at most sf2 (1 + 1e-15) off the diagonal.
    """
    w = lengthscale.pow(-2)  # (P, D)
    zw = z * w[:, None, :]
    rows = (torch.log(signal_var)[:, None] - 0.5 * (z * zw).sum(-1))[:, :, None]  # (P, M, 1)
    cols = (-0.5 * ((x * x) @ w.T)).T[:, None, :]  # (P, 1, N)
    return torch.exp(torch.matmul(zw, x.T).add_(rows).add_(cols))


def constrained_hyperparameters(
    raw_lengthscale: torch.Tensor,
    raw_signal_var: torch.Tensor,
    raw_noise_std: torch.Tensor,
    noise_std_floor: float,
    y_std: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Map raw (unconstrained) parameters to standardised-space hyperparameters.

    lengthscale_s = exp(raw_lengthscale)          (P, D), standardised input units
    signal_var_s  = exp(raw_signal_var)           (P,),   standardised output units^2
    noise_std     = floor + exp(raw_noise_std)    (P,),   ORIGINAL output units (floor there)
    noise_var_s   = (noise_std / y_std)^2              (P,),   standardised output units^2
    """
    ls = positive(raw_lengthscale)
    sf2 = positive(raw_signal_var)
    noise_std = noise_std_floor + positive(raw_noise_std)
    return ls, sf2, (noise_std / y_std) ** 2
