"""Exact GP regression (thesis eqs. 4.19-4.21, 4.35) with type-II maximum likelihood.

The log marginal likelihood (4.20) is evaluated by a custom autograd function whose backward uses the
closed-form gradient dLML/dK = 0.5 (alpha alpha^T - K^{-1}); this is several times faster than
differentiating through torch's Cholesky. Hyperparameters are optimised with L-BFGS (strong Wolfe)
or Adam.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable

import numpy as np
import torch

from gpmpc.errors import ConfigError
from gpmpc.gp.base import GPModel, PredictiveTerms, raw_from_original, register_method
from gpmpc.gp.dataset import GPDataset, Standardisation
from gpmpc.gp.kernels import DTYPE, constrained_hyperparameters, inv_positive_np, se_ard, with_torch_threads
from gpmpc.gp.linalg import robust_cholesky
from gpmpc.gp.optimise import maximise_full_batch

log = logging.getLogger(__name__)

KXX_NAME = "K_zz + sigma_n^2 I of output {index}"

# on_log(iteration, objective_per_output (P,), rmse (P,), lengthscales (P, D), signal_var (P,),
#        noise_var (P,)) -- all numpy, original units
LogFn = Callable[[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


class _GaussianLogLik(torch.autograd.Function):
    """log N(y | 0, K) per batch element (4.20); K (P, N, N), y (P, N) -> (lml (P,), alpha (P, N))."""

    @staticmethod
    def forward(ctx, K: torch.Tensor, y: torch.Tensor, what: str):  # type: ignore[override]
        L = robust_cholesky(K, what)
        alpha = torch.cholesky_solve(y[..., None], L)[..., 0]
        n = K.shape[-1]
        lml = (
            -0.5 * (y * alpha).sum(-1)
            - torch.log(torch.diagonal(L, dim1=-2, dim2=-1)).sum(-1)
            - 0.5 * n * math.log(2.0 * math.pi)
        )
        ctx.save_for_backward(L, alpha)
        ctx.mark_non_differentiable(alpha)
        return lml, alpha

    @staticmethod
    def backward(ctx, g: torch.Tensor, _g_alpha: torch.Tensor):  # type: ignore[override]
        L, alpha = ctx.saved_tensors
        kinv = torch.cholesky_inverse(L)
        dK = 0.5 * g[:, None, None] * (alpha[:, :, None] * alpha[:, None, :] - kinv)
        dy = -g[:, None] * alpha
        return dK, dy, None


def exact_lml_std(
    xs: torch.Tensor, ys: torch.Tensor, ls: torch.Tensor, sf2: torch.Tensor, noise_var: torch.Tensor
) -> tuple[torch.Tensor, torch.Tensor]:
    """Standardised-space LML (4.20) per output and the posterior mean at the training inputs.

    xs (N, D), ys (N, P) standardised; ls (P, D), sf2 (P,), noise_var (P,). Returns lml (P,) and
    mean_s (P, N) (standardised units, detached).
    """
    kf = se_ard(xs, xs, ls, sf2)
    eye = torch.eye(xs.shape[0], dtype=xs.dtype, device=xs.device)
    K = kf + noise_var[:, None, None] * eye
    lml, alpha = _GaussianLogLik.apply(K, ys.T.contiguous(), KXX_NAME)
    mean_s = (kf.detach() @ alpha[:, :, None])[..., 0]
    return lml, mean_s


@register_method
class ExactGP(GPModel):
    """Exact GPR: stores the training data (original units); prediction by Cholesky solves (4.35)."""

    method = "exact"

    def __init__(self, train_Z: np.ndarray, train_Y: np.ndarray, **common) -> None:
        super().__init__(**common)
        self.train_Z = np.asarray(train_Z, dtype=np.float64)
        self.train_Y = np.asarray(train_Y, dtype=np.float64)
        if self.train_Z.shape[1:] != (self.input_dim,) or self.train_Y.shape != (
            self.train_Z.shape[0],
            self.output_dim,
        ):
            raise ConfigError(
                "gp.exact.train_data",
                f"train_Z {self.train_Z.shape} / train_Y "
                f"{self.train_Y.shape} do not match D={self.input_dim}, P={self.output_dim}",
                "pass (N, D) inputs and (N, P) targets",
            )

    # ---- construction -----------------------------------------------------------------------------
    @classmethod
    def from_hyperparameters(
        cls,
        dataset: GPDataset,
        lengthscales,
        signal_var,
        noise_var,
        *,
        noise_std_floor: float = 1e-4,
        normalise: bool = True,
        std_floor: float = 1e-8,
        metadata: dict | None = None,
    ) -> ExactGP:
        """Exact GP with GIVEN hyperparameters in ORIGINAL units (lengthscales (P, D)/(D,)/scalar,
        signal_var (P,)/scalar, noise_var (P,)/scalar). With normalise=True the prior mean is the
        training-target mean; with normalise=False it is zero (textbook GPR)."""
        std = Standardisation.of_dataset(dataset, normalise, std_floor)
        raw_ls, raw_sf2, raw_nz = raw_from_original(std, lengthscales, signal_var, noise_var, noise_std_floor)
        return cls(
            dataset.Z,
            dataset.Y,
            standardisation=std,
            raw_lengthscale=raw_ls,
            raw_signal_var=raw_sf2,
            raw_noise_std=raw_nz,
            noise_std_floor=noise_std_floor,
            input_names=dataset.input_names,
            output_names=dataset.output_names,
            metadata=metadata,
        )

    @classmethod
    def initial(
        cls,
        dataset: GPDataset,
        *,
        init_lengthscale: float = 3.0,
        init_signal_var: float = 1.0,
        init_noise_var: float = 0.01,
        noise_std_floor: float = 1e-4,
        normalise: bool = True,
        std_floor: float = 1e-8,
    ) -> ExactGP:
        """Untrained model; init values are in STANDARDISED units (fractions of the data scale)."""
        std = Standardisation.of_dataset(dataset, normalise, std_floor)
        P, D = dataset.output_dim, dataset.input_dim
        noise_std = np.maximum(np.sqrt(init_noise_var) * std.y_std, 2.0 * noise_std_floor)
        return cls(
            dataset.Z,
            dataset.Y,
            standardisation=std,
            raw_lengthscale=np.full((P, D), inv_positive_np(init_lengthscale)),
            raw_signal_var=np.full(P, inv_positive_np(init_signal_var)),
            raw_noise_std=inv_positive_np(noise_std - noise_std_floor),
            noise_std_floor=noise_std_floor,
            input_names=dataset.input_names,
            output_names=dataset.output_names,
        )

    def with_raw(
        self,
        raw_lengthscale: np.ndarray,
        raw_signal_var: np.ndarray,
        raw_noise_std: np.ndarray,
        metadata: dict | None = None,
    ) -> ExactGP:
        """Copy with new raw hyperparameters."""
        return ExactGP(
            self.train_Z,
            self.train_Y,
            standardisation=self.standardisation,
            raw_lengthscale=raw_lengthscale,
            raw_signal_var=raw_signal_var,
            raw_noise_std=raw_noise_std,
            noise_std_floor=self.noise_std_floor,
            input_names=self.input_names,
            output_names=self.output_names,
            metadata=self.metadata if metadata is None else metadata,
        )

    # ---- inference ----------------------------------------------------------------------------------
    def _standardised_data(self, device: str | torch.device = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
        s = self.standardisation
        xs = torch.as_tensor((self.train_Z - s.z_mean) / s.z_std, dtype=DTYPE, device=device)
        ys = torch.as_tensor((self.train_Y - s.y_mean) / s.y_std, dtype=DTYPE, device=device)
        return xs, ys

    def log_marginal_likelihood(self) -> np.ndarray:
        """(P,) log p(Y_j | Z) (4.20) in ORIGINAL units, prior mean y_mean (zero if not normalised)."""
        xs, ys = self._standardised_data()
        ls, sf2, nv = self.torch_hyperparameters()
        with torch.no_grad():
            lml, _ = exact_lml_std(xs, ys, ls, sf2, nv)
        return lml.numpy() - xs.shape[0] * np.log(self.standardisation.y_std)

    def _compute_predictive_terms(self) -> PredictiveTerms:
        xs, ys = self._standardised_data()
        ls, sf2, nv = self.torch_hyperparameters()
        K = se_ard(xs, xs, ls, sf2) + nv[:, None, None] * torch.eye(xs.shape[0], dtype=DTYPE)
        L = robust_cholesky(K, KXX_NAME)
        alpha = torch.cholesky_solve(ys.T[..., None], L)[..., 0]  # (K + sigma^2 I)^{-1} y  (4.35)
        P = self.output_dim
        return PredictiveTerms(
            centres=np.broadcast_to(xs.numpy(), (P, *xs.shape)).copy(),
            lengthscale=ls.numpy(),
            signal_var=sf2.numpy(),
            alpha=alpha.numpy(),
            chol=L.numpy(),
            r=None,
        )

    # ---- persistence --------------------------------------------------------------------------------
    def method_arrays(self) -> dict[str, np.ndarray]:
        return {"train_Z": self.train_Z, "train_Y": self.train_Y}

    def method_settings(self) -> dict:
        return {"N": int(self.train_Z.shape[0])}

    @classmethod
    def method_array_shapes(cls, D: int, P: int, settings: dict) -> dict[str, tuple[int, ...]]:
        N = int(settings["N"])
        return {"train_Z": (N, D), "train_Y": (N, P)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], settings: dict, common: dict) -> ExactGP:
        return cls(arrays["train_Z"], arrays["train_Y"], **common)


@with_torch_threads
def train_exact(
    model: ExactGP,
    *,
    iterations: int = 200,
    optimizer: str = "lbfgs",
    learning_rate: float = 1.0,
    tolerance: float = 1e-9,
    grad_tolerance: float = 0.0,
    tolerance_window: int = 1,
    history_size: int = 20,
    max_line_search: int = 25,
    cache_size: int = 8,
    log_every: int = 1,
    device: str | torch.device = "cpu",
    num_threads: int | None = None,
    on_log: LogFn | None = None,
) -> ExactGP:
    """Type-II ML (4.21): maximise the summed LML over all hyperparameters.

    optimizer "lbfgs" (torch.optim.LBFGS, strong-Wolfe line search, ``learning_rate`` = initial step)
    or "adam". Stops after ``iterations`` optimiser iterations or when the relative objective change
    per iteration over the last ``tolerance_window`` iterations is below ``tolerance``
    (|f_k - f_{k-w}| <= w tolerance max(1, |f_k|)) or the largest gradient entry
    of the per-sample loss is <= ``grad_tolerance`` (0: off). ``on_log`` is called at
    iteration 0, every ``log_every`` iterations and at the last iteration. ``num_threads``: torch
    intra-op threads while training (restored afterwards; None = leave). Returns the trained model.
    """
    if optimizer not in ("lbfgs", "adam"):
        raise ConfigError("gp.optimizer", f"unknown optimizer {optimizer!r} for exact GP", "use 'lbfgs' or 'adam'")
    xs, ys = model._standardised_data(device)
    N = xs.shape[0]
    s = model.standardisation
    y_std = torch.as_tensor(s.y_std, dtype=DTYPE, device=device)
    log_y_std = np.log(s.y_std)
    params = [
        torch.tensor(a, dtype=DTYPE, device=device, requires_grad=True)
        for a in (model.raw_lengthscale, model.raw_signal_var, model.raw_noise_std)
    ]

    def evaluate(grad: bool) -> tuple[torch.Tensor, Callable[[], torch.Tensor]]:
        with torch.set_grad_enabled(grad):
            ls, sf2, nv = constrained_hyperparameters(*params, model.noise_std_floor, y_std)
            lml, mean_s = exact_lml_std(xs, ys, ls, sf2, nv)
            return lml, lambda: mean_s

    def emit(it: int, lml_s: torch.Tensor, mean_fn: Callable[[], torch.Tensor]) -> float:
        obj = lml_s.detach().cpu().numpy() - N * log_y_std
        if on_log is not None:
            err = (mean_fn() - ys.T).cpu().numpy() * s.y_std[:, None]
            cur = model.with_raw(*(p.detach().cpu().numpy() for p in params))
            on_log(it, obj, np.sqrt(np.mean(err**2, axis=1)), cur.lengthscales, cur.signal_variance, cur.noise_variance)
        return float(obj.sum())

    it, f, reason = maximise_full_batch(
        params,
        evaluate,
        emit,
        n_samples=N,
        log_y_std=log_y_std,
        optimizer=optimizer,
        learning_rate=learning_rate,
        iterations=iterations,
        tolerance=tolerance,
        log_every=log_every,
        history_size=history_size,
        max_line_search=max_line_search,
        cache_size=cache_size,
        what="exact GP",
        grad_tolerance=grad_tolerance,
        tolerance_window=tolerance_window,
    )
    log.info("exact GP %s stopped after %d iterations (%s; objective %.6g)", optimizer, it, reason, f)
    raws = [p.detach().cpu().numpy() for p in params]
    return model.with_raw(*raws, metadata={**model.metadata, "stop_reason": reason})
