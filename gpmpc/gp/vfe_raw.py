"""The VFE training loss of one output at its raw (unconstrained) parameters, with its gradient, in numpy.

Raw vector of output p (n = D + 2 [+ M D]): log lengthscales (D), log signal variance, log(noise std - floor)
[, inducing inputs (M, D) row by row], as :func:`gpmpc.gp.kernels.constrained_hyperparameters` maps them:
l = exp(r_l), sf2 = exp(r_sf2), s2 = ((floor + exp(r_n)) / y_std)^2 (each exp of r clipped to +-RAW_LOG_BOUND,
with zero gradient beyond). The loss is -(F + log prior) / N with F the bound (:mod:`gpmpc.gp.vfe_bound`) and the
optional lengthscale prior (:mod:`gpmpc.gp.hyperprior`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from gpmpc.gp.hyperprior import LengthscalePrior
from gpmpc.gp.kernels import RAW_LOG_BOUND
from gpmpc.gp.vfe_bound import TrainingInputs, vfe_value_and_grad


def _exp_and_slope(r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """exp(clip(r)) and its derivative in r (0 beyond the clip, as torch.clamp's gradient)."""
    e = np.exp(np.minimum(np.maximum(r, -RAW_LOG_BOUND), RAW_LOG_BOUND))
    return e, np.where(np.abs(r) <= RAW_LOG_BOUND, e, 0.0)


def _exp_and_slope_scalar(r: float) -> tuple[float, float]:
    """:func:`_exp_and_slope` of one number (numpy's calls cost more than the arithmetic there)."""
    e = math.exp(min(max(r, -RAW_LOG_BOUND), RAW_LOG_BOUND))
    return e, (e if abs(r) <= RAW_LOG_BOUND else 0.0)


@dataclass(frozen=True)
class VFETrainingLoss:
    """loss(p, x) -> (loss (1,), d loss / d x (1, n), predictive mean at the training inputs (1, N)) of output p.

    inputs: standardised training inputs; yt (P, N) standardised targets, one C-contiguous row per output (a
    strided column would round differently in the BLAS than the same output trained alone); y_std (P,) their scales;
    fixed_inducing (P, M, D) when the inducing inputs are not trained (else None: they are the tail of x); prior:
    None or the lengthscale prior."""

    inputs: TrainingInputs
    yt: np.ndarray
    y_std: np.ndarray
    num_inducing: int
    noise_std_floor: float
    jitter: float
    prior: LengthscalePrior | None = None
    fixed_inducing: np.ndarray | None = None

    def __call__(self, p: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        N, D = self.inputs.x.shape
        r = x[0]
        ls, dls_dr = _exp_and_slope(r[:D])
        sf2, dsf2_dr = _exp_and_slope_scalar(float(r[D]))
        en, den_dr = _exp_and_slope_scalar(float(r[D + 1]))
        noise_std = self.noise_std_floor + en
        s2 = (noise_std / self.y_std[p]) ** 2
        trained = self.fixed_inducing is None
        z = r[D + 2 :].reshape(self.num_inducing, D) if trained else self.fixed_inducing[p]
        val = vfe_value_and_grad(self.inputs, self.yt[p], z, ls, sf2, s2, self.jitter, p)
        objective, d_rl = val.F, val.dls * dls_dr
        if self.prior is not None:
            objective += float(self.prior.log_density(r[:D]))
            d_rl = d_rl + self.prior.log_density_grad(r[:D])
        ds2_dr = 2.0 * noise_std / self.y_std[p] ** 2 * den_dr
        parts = [d_rl, [val.dsf2 * dsf2_dr, val.ds2 * ds2_dr]] + ([val.dz.ravel()] if trained else [])
        grad = np.concatenate(parts)
        return np.array([-objective / N]), -grad[None, :] / N, val.mean()[None, :]
