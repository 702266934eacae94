"""Log-normal hyperprior on the SE-ARD lengthscales: type-II MAP instead of type-II ML for FITC and VFE.

    log l_pd ~ N(log median, log_std^2)   independently for every output p and input d,

l_pd in STANDARDISED input units (inputs scaled to unit std, :class:`gpmpc.gp.dataset.Standardisation`), so one
median suits every input. Training maximises objective_p + log p(log l_p) (the bound 4.26 or the FITC likelihood
4.23 plus the log density below); the model's ``objective()`` stays the bound / likelihood alone.

Why: with the maximum-likelihood objective an input that helps a little can be switched off early in an L-BFGS
run (its lengthscale driven to ~1e2..1e5 while the inducing inputs are still poorly placed); there the gradient
with respect to log l vanishes, so the input never comes back. A weak prior keeps such a lengthscale finite
(a lengthscale of 100 standardised units costs (log(100/3)/2)^2/2 = 1.5 nat with the defaults of
conf/gp/vfe.yaml), and inputs that are truly irrelevant still end far above the data's spread.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from gpmpc.errors import ConfigError


@dataclass(frozen=True)
class LengthscalePrior:
    """median (standardised input units, > 0) and log_std (std of log l, > 0) of the log-normal prior."""

    median: float
    log_std: float

    def __post_init__(self) -> None:
        checks = (
            ("gp.lengthscale_prior_median", self.median, "use e.g. 3.0 (the initial lengthscale)"),
            ("gp.lengthscale_prior_std", self.log_std, "use e.g. 2.0, or null for no prior"),
        )
        for field, value, fix in checks:
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise ConfigError(field, f"must be a finite number > 0, got {value!r}", fix)

    def log_density(self, raw_lengthscale: torch.Tensor | np.ndarray) -> torch.Tensor | np.ndarray:
        """sum_d log N(log l_pd; log median, log_std^2) per output, (P,), of raw (= log) lengthscales (P, D) (torch or
        numpy; a (D,) vector gives a scalar)."""
        z = (raw_lengthscale - math.log(self.median)) / self.log_std
        const = math.log(self.log_std) + 0.5 * math.log(2.0 * math.pi)
        return -0.5 * (z * z).sum(-1) - raw_lengthscale.shape[-1] * const

    def log_density_grad(self, raw_lengthscale: np.ndarray) -> np.ndarray:
        """d log_density / d raw_lengthscale, same shape (numpy)."""
        return -(raw_lengthscale - math.log(self.median)) / self.log_std**2

    def settings(self) -> dict[str, float]:
        """The prior as training-metadata entries."""
        return {"lengthscale_prior_median": float(self.median), "lengthscale_prior_std": float(self.log_std)}


def lengthscale_prior(median: float, log_std: float | None) -> LengthscalePrior | None:
    """The prior of the gp config keys lengthscale_prior_median / lengthscale_prior_std (None: no prior, ML-II)."""
    return None if log_std is None else LengthscalePrior(float(median), float(log_std))
