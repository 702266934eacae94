"""Squared-exponential ARD kernel (thesis eq. 4.16), batched over the P outputs, and positivity transforms.

All kernel computations here run in torch float64 on *standardised* inputs (see
:class:`gpmpc.gp.dataset.Standardisation`). One independent GP per output dimension: the leading
batch dimension of every hyperparameter tensor is the output index ``p in 0..P-1``.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

DTYPE = torch.float64


def softplus_np(x: np.ndarray) -> np.ndarray:
    """Numerically stable ``log(1 + exp(x))`` (numpy, elementwise)."""
    x = np.asarray(x, dtype=np.float64)
    return np.logaddexp(0.0, x)


def inv_softplus_np(y: np.ndarray) -> np.ndarray:
    """Inverse of :func:`softplus_np` for ``y > 0``: ``log(expm1(y))``, stable for small and large y."""
    y = np.asarray(y, dtype=np.float64)
    return np.where(y > 20.0, y + np.log(-np.expm1(-np.minimum(y, 700.0))), np.log(np.expm1(np.minimum(y, 20.0))))


def softplus(x: torch.Tensor) -> torch.Tensor:
    """Torch softplus used for every positive hyperparameter (same function as :func:`softplus_np`)."""
    return F.softplus(x)


def se_ard(x1: torch.Tensor, x2: torch.Tensor, lengthscale: torch.Tensor,
           signal_var: torch.Tensor) -> torch.Tensor:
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


def constrained_hyperparameters(raw_lengthscale: torch.Tensor, raw_signal_var: torch.Tensor,
                                raw_noise_std: torch.Tensor, noise_std_floor: float,
                                y_std: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Map raw (unconstrained) parameters to standardised-space hyperparameters.

    lengthscale_s = softplus(raw_lengthscale)          (P, D), standardised input units
    signal_var_s  = softplus(raw_signal_var)           (P,),   standardised output units^2
    noise_std     = floor + softplus(raw_noise_std)    (P,),   ORIGINAL output units (floor there)
    noise_var_s   = (noise_std / y_std)^2              (P,),   standardised output units^2
    """
    ls = softplus(raw_lengthscale)
    sf2 = softplus(raw_signal_var)
    noise_std = noise_std_floor + softplus(raw_noise_std)
    return ls, sf2, (noise_std / y_std) ** 2
