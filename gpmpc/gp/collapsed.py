"""Collapsed sparse GPs: FITC (Snelson & Ghahramani 2005; eqs. 4.23-4.24) and VFE (Titsias 2009; 4.26-4.29).

Both approximate the N x N kernel matrix through M inducing inputs Z_u per output p. With
L = chol(K_uu + jitter sf2 I) and the whitened projection A = L^{-1} K_uf (M, N), Q_ff = A^T A and the
objectives are, per output (standardised units),

    FITC: log N(y | 0, Q_ff + Lambda),  Lambda = diag(K_ff - Q_ff) + sigma_n^2 I        (4.23)
    VFE:  log N(y | 0, Q_ff + sigma_n^2 I) - tr(K_ff - Q_ff) / (2 sigma_n^2)            (Titsias bound, 4.26-4.27)

evaluated in O(N M^2) by Woodbury with B = I + A Lambda^{-1} A^T (VFE: Lambda = sigma_n^2 I). The
posterior of the whitened inducing values v = L^{-1} u is q(v) = N(B^{-1} A Lambda^{-1} y, B^{-1}), which
gives the prediction (4.24) / (4.28-4.29) in the shared inducing-point form of :mod:`gpmpc.gp.base`:
alpha = L^{-T} B^{-1} A Lambda^{-1} y, R = L_B^{-1} (so ||R a||^2 = a^T B^{-1} a = k^T Gamma^{-1} k).

Hyperparameters AND inducing inputs are trained jointly (all P outputs in one batched torch objective) by
L-BFGS, one per output (:mod:`gpmpc.gp.lbfgs_batched`) or one on the summed objective (strong-Wolfe line search,
:mod:`gpmpc.gp.optimise`), with a relative-change stopping rule, or by Adam.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import ClassVar

import numpy as np
import torch

from gpmpc.errors import ConfigError, NumericalError
from gpmpc.gp.base import InducingPointGP, PredictiveTerms, checked_jitter, raw_from_original, register_method
from gpmpc.gp.collapsed_objective import (  # noqa: F401  (re-exported)
    B_NAME,
    COLLAPSED_METHODS,
    MeanFn,
    _check_method,
    _Gram,
    _woodbury_parts,
    collapsed_objective,
    collapsed_objective_std,
)
from gpmpc.gp.dataset import GPDataset, Standardisation
from gpmpc.gp.hyperprior import LengthscalePrior
from gpmpc.gp.kernels import DTYPE, constrained_hyperparameters, inv_positive_np, with_torch_threads
from gpmpc.gp.lbfgs_batched import minimise_batched
from gpmpc.gp.linalg import robust_cholesky
from gpmpc.gp.optimise import maximise_full_batch
from gpmpc.gp.svgp import initial_inducing_inputs

log = logging.getLogger(__name__)

LBFGS_OUTPUTS = ("summed", "separate")
LogFn = Callable[[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


class CollapsedSparseGP(InducingPointGP):
    """Base of FITC and VFE. Arrays: inducing (P, M, D) standardised units, train_Z (N, D), train_Y (N, P)
    original units (kept so that the objective and the posterior can be recomputed after loading)."""

    method: ClassVar[str] = ""

    def __init__(
        self, inducing: np.ndarray, train_Z: np.ndarray, train_Y: np.ndarray, jitter: float = 1e-6, **common
    ) -> None:
        super().__init__(**common)
        P, D = self.output_dim, self.input_dim
        self.inducing = np.asarray(inducing, dtype=np.float64)
        self.train_Z = np.asarray(train_Z, dtype=np.float64)
        self.train_Y = np.asarray(train_Y, dtype=np.float64)
        M = self.inducing.shape[1] if self.inducing.ndim == 3 else -1
        N = self.train_Z.shape[0] if self.train_Z.ndim == 2 else -1
        if self.inducing.shape != (P, M, D) or self.train_Z.shape != (N, D) or self.train_Y.shape != (N, P):
            raise ConfigError(
                f"gp.{self.method}",
                f"inconsistent shapes inducing {self.inducing.shape}, train_Z {self.train_Z.shape}, "
                f"train_Y {self.train_Y.shape} for P={P}, D={D}",
                "pass (P, M, D) standardised inducing inputs, (N, D) inputs and (N, P) targets",
            )
        self.jitter = checked_jitter(jitter)

    def replace(self, **kw) -> CollapsedSparseGP:
        """Copy with some constructor arguments replaced (e.g. raw_lengthscale=..., inducing=...)."""
        args = dict(
            inducing=self.inducing,
            train_Z=self.train_Z,
            train_Y=self.train_Y,
            jitter=self.jitter,
            standardisation=self.standardisation,
            raw_lengthscale=self.raw_lengthscale,
            raw_signal_var=self.raw_signal_var,
            raw_noise_std=self.raw_noise_std,
            noise_std_floor=self.noise_std_floor,
            input_names=self.input_names,
            output_names=self.output_names,
            metadata=self.metadata,
        )
        args.update(kw)
        return type(self)(**args)

    # ---- construction -------------------------------------------------------------------------------
    @classmethod
    def from_hyperparameters(
        cls,
        dataset: GPDataset,
        inducing_inputs: np.ndarray,
        lengthscales,
        signal_var,
        noise_var,
        *,
        jitter: float = 1e-6,
        noise_std_floor: float = 1e-4,
        normalise: bool = True,
        std_floor: float = 1e-8,
    ) -> CollapsedSparseGP:
        """Model with GIVEN hyperparameters (original units) and inducing inputs (M, D) / (P, M, D) in
        original units."""
        std = Standardisation.of_dataset(dataset, normalise, std_floor)
        xs = (dataset.Z - std.z_mean) / std.z_std
        zu = initial_inducing_inputs(xs, 0, inducing_inputs, dataset.output_dim, 0, std)
        raws = raw_from_original(std, lengthscales, signal_var, noise_var, noise_std_floor)
        return cls(
            zu,
            dataset.Z,
            dataset.Y,
            jitter,
            standardisation=std,
            raw_lengthscale=raws[0],
            raw_signal_var=raws[1],
            raw_noise_std=raws[2],
            noise_std_floor=noise_std_floor,
            input_names=dataset.input_names,
            output_names=dataset.output_names,
        )

    @classmethod
    def initial(
        cls,
        dataset: GPDataset,
        num_inducing: int = 20,
        *,
        init_inducing: str | np.ndarray = "kmeans",
        seed: int = 0,
        kmeans_iterations: int = 25,
        init_lengthscale: float = 3.0,
        init_signal_var: float = 1.0,
        init_noise_var: float = 0.01,
        jitter: float = 1e-6,
        noise_std_floor: float = 1e-4,
        normalise: bool = True,
        std_floor: float = 1e-8,
    ) -> CollapsedSparseGP:
        """Untrained model; init_lengthscale/init_signal_var/init_noise_var in STANDARDISED units;
        inducing inputs by seeded k-means, a seeded random subset or a given array (original units)."""
        std = Standardisation.of_dataset(dataset, normalise, std_floor)
        xs = (dataset.Z - std.z_mean) / std.z_std
        P, D = dataset.output_dim, dataset.input_dim
        zu = initial_inducing_inputs(xs, num_inducing, init_inducing, P, seed, std, kmeans_iterations)
        noise_std = np.maximum(np.sqrt(init_noise_var) * std.y_std, 2.0 * noise_std_floor)
        return cls(
            zu,
            dataset.Z,
            dataset.Y,
            jitter,
            standardisation=std,
            raw_lengthscale=np.full((P, D), inv_positive_np(init_lengthscale)),
            raw_signal_var=np.full(P, inv_positive_np(init_signal_var)),
            raw_noise_std=inv_positive_np(noise_std - noise_std_floor),
            noise_std_floor=noise_std_floor,
            input_names=dataset.input_names,
            output_names=dataset.output_names,
        )

    # ---- inference ----------------------------------------------------------------------------------
    def standardised_data(self, device: str | torch.device = "cpu") -> tuple[torch.Tensor, torch.Tensor]:
        """Training inputs (N, D) and targets (N, P) in standardised units (float64 tensors)."""
        s = self.standardisation
        return (
            torch.as_tensor((self.train_Z - s.z_mean) / s.z_std, dtype=DTYPE, device=device),
            torch.as_tensor((self.train_Y - s.y_mean) / s.y_std, dtype=DTYPE, device=device),
        )

    def objective(self) -> np.ndarray:
        """(P,) FITC log marginal likelihood / VFE bound in ORIGINAL units (standardised value - N log y_std)."""
        xs, ys = self.standardised_data()
        ls, sf2, nv = self.torch_hyperparameters()
        with torch.no_grad():
            obj, _ = collapsed_objective_std(
                self.method, xs, ys, torch.as_tensor(self.inducing), ls, sf2, nv, self.jitter
            )
        return obj.numpy() - xs.shape[0] * np.log(self.standardisation.y_std)

    def posterior_q(self) -> tuple[np.ndarray, np.ndarray]:
        """Whitened posterior q(v) = N(m, S) of v = L^{-1} u: m (P, M), chol(S) (P, M, M) (standardised)."""
        xs, ys = self.standardised_data()
        ls, sf2, nv = self.torch_hyperparameters()
        with torch.no_grad():
            _, A, lam, LB = _woodbury_parts(self.method, xs, torch.as_tensor(self.inducing), ls, sf2, nv, self.jitter)
            m = torch.cholesky_solve(A @ (ys.T / lam)[:, :, None], LB)[..., 0]
            S = torch.cholesky_inverse(LB)
            Ls = robust_cholesky(0.5 * (S + S.transpose(-1, -2)), "S of output {index}")
        return m.numpy(), Ls.numpy()

    def _compute_predictive_terms(self) -> PredictiveTerms:
        xs, ys = self.standardised_data()
        ls, sf2, nv = self.torch_hyperparameters()
        zu = torch.as_tensor(self.inducing)
        with torch.no_grad():
            L, A, lam, LB = _woodbury_parts(self.method, xs, zu, ls, sf2, nv, self.jitter)
            w = torch.cholesky_solve(A @ (ys.T / lam)[:, :, None], LB)  # B^{-1} A Lambda^{-1} y
            alpha = torch.linalg.solve_triangular(L.transpose(-1, -2), w, upper=True)[..., 0]  # (4.24)/(4.29)
            eye = torch.eye(self.num_inducing, dtype=DTYPE).expand_as(LB)
            r = torch.linalg.solve_triangular(LB, eye, upper=False)  # L_B^{-1}: a^T B^{-1} a = ||R a||^2
        return PredictiveTerms(
            centres=self.inducing.copy(),
            lengthscale=ls.numpy(),
            signal_var=sf2.numpy(),
            alpha=alpha.numpy(),
            chol=L.numpy(),
            r=r.numpy(),
        )

    # ---- persistence --------------------------------------------------------------------------------
    def method_arrays(self) -> dict[str, np.ndarray]:
        return {"inducing": self.inducing, "train_Z": self.train_Z, "train_Y": self.train_Y}

    def method_settings(self) -> dict:
        return {
            "num_inducing": self.num_inducing,
            "N": int(self.train_Z.shape[0]),
            "jitter": self.jitter,
            "inducing_units": "standardised",
        }

    @classmethod
    def method_array_shapes(cls, D: int, P: int, settings: dict) -> dict[str, tuple[int, ...]]:
        M, N = int(settings["num_inducing"]), int(settings["N"])
        return {"inducing": (P, M, D), "train_Z": (N, D), "train_Y": (N, P)}

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], settings: dict, common: dict) -> CollapsedSparseGP:
        return cls(arrays["inducing"], arrays["train_Z"], arrays["train_Y"], float(settings["jitter"]), **common)


@register_method
class FITC(CollapsedSparseGP):
    """Fully independent training conditional (Snelson & Ghahramani 2005; eqs. 4.23-4.24)."""

    method = "fitc"


@register_method
class VFE(CollapsedSparseGP):
    """Variational free energy, Titsias' collapsed bound (eqs. 4.26-4.29)."""

    method = "vfe"


# ---- training -------------------------------------------------------------------------------------
@with_torch_threads
def train_collapsed(
    model: CollapsedSparseGP,
    *,
    iterations: int = 1000,
    optimizer: str = "lbfgs",
    learning_rate: float = 1.0,
    tolerance: float = 1e-9,
    grad_tolerance: float = 0.0,
    tolerance_window: int = 1,
    train_inducing: bool = True,
    history_size: int = 20,
    max_line_search: int = 25,
    cache_size: int = 8,
    log_every: int = 1,
    device: str | torch.device = "cpu",
    num_threads: int | None = None,
    on_log: LogFn | None = None,
    warm_start_steps: int = 0,
    warm_start_learning_rate: float = 0.05,
    lbfgs_outputs: str = "separate",
    lengthscale_prior: LengthscalePrior | None = None,
) -> CollapsedSparseGP:
    """Maximise the summed FITC log marginal likelihood / VFE bound over hyperparameters (and inducing
    inputs if ``train_inducing``).

    With optimizer "lbfgs" and ``warm_start_steps`` > 0, that many full-batch Adam steps of size
    ``warm_start_learning_rate`` run first and L-BFGS continues from where they end (iterations are counted on
    across both; ``iterations`` caps the L-BFGS part).

    optimizer "lbfgs" (``learning_rate`` = initial step; stops when the relative
    change of the objective per iteration over the last ``tolerance_window`` iterations is <= ``tolerance``,
    when the largest gradient entry of the
    per-sample loss is <= ``grad_tolerance`` (0: off), or at the ``iterations`` cap; see
    :mod:`gpmpc.gp.optimise`) or "adam" (exactly ``iterations`` steps of size ``learning_rate``).
    ``lbfgs_outputs``: "summed" (one L-BFGS on the sum of the P objectives, torch's strong-Wolfe line search) or
    "separate" (one L-BFGS per output, each with its own memory, line search and stopping rule, all evaluated in
    one batched call: :mod:`gpmpc.gp.lbfgs_batched`; its relative tolerance is per output, on the per-sample
    objective). ``lengthscale_prior`` (:mod:`gpmpc.gp.hyperprior`; None: maximum likelihood): maximise
    objective + log prior instead (the logged objective is that sum; ``objective()`` of the result is not).
    ``on_log(it, objective (P,), rmse (P,), lengthscales, signal_var, noise_var)`` (original units) at
    iteration 0, every ``log_every``, at the stop and at the end. ``num_threads``: torch intra-op threads
    while training (None: all available cores; restored afterwards).
    """
    if optimizer not in ("lbfgs", "adam"):
        raise ConfigError(
            "gp.optimizer", f"unknown optimizer {optimizer!r} for {model.method}", "use 'lbfgs' or 'adam'"
        )
    if lbfgs_outputs not in LBFGS_OUTPUTS:
        raise ConfigError("gp.lbfgs_outputs", f"unknown choice {lbfgs_outputs!r}", f"use one of {LBFGS_OUTPUTS}")
    xs, ys = model.standardised_data(device)
    N = xs.shape[0]
    s = model.standardisation
    y_std = torch.as_tensor(s.y_std, dtype=DTYPE, device=device)
    log_y_std = np.log(s.y_std)
    hyp = [
        torch.tensor(a, dtype=DTYPE, device=device, requires_grad=True)
        for a in (model.raw_lengthscale, model.raw_signal_var, model.raw_noise_std)
    ]
    zu = torch.tensor(model.inducing, dtype=DTYPE, device=device, requires_grad=train_inducing)
    params = [*hyp, zu] if train_inducing else hyp

    def current() -> CollapsedSparseGP:
        raws = [p.detach().cpu().numpy() for p in hyp]
        return model.replace(
            raw_lengthscale=raws[0],
            raw_signal_var=raws[1],
            raw_noise_std=raws[2],
            inducing=zu.detach().cpu().numpy().copy(),
        )

    def evaluate(grad: bool) -> tuple[torch.Tensor, Callable[[], torch.Tensor]]:
        with torch.set_grad_enabled(grad):
            return _objective_of_raw(model, xs, ys, y_std, *hyp, zu, lengthscale_prior)

    def emit(it: int, obj_s: torch.Tensor, mean_fn: Callable[[], torch.Tensor]) -> float:
        obj = obj_s.detach().cpu().numpy() - N * log_y_std
        if on_log is not None:
            err = (mean_fn() - ys.T).cpu().numpy() * s.y_std[:, None]
            cur = current()
            on_log(it, obj, np.sqrt(np.mean(err**2, axis=1)), cur.lengthscales, cur.signal_variance, cur.noise_variance)
        return float(obj.sum())

    shared = dict(
        n_samples=N,
        log_y_std=log_y_std,
        log_every=log_every,
        history_size=history_size,
        max_line_search=max_line_search,
        what=model.method,
        grad_tolerance=grad_tolerance,
        tolerance_window=tolerance_window,
        tolerance=tolerance,
    )
    offset = 0
    if optimizer == "lbfgs" and warm_start_steps > 0:
        offset, _, _ = maximise_full_batch(
            params,
            evaluate,
            emit,
            optimizer="adam",
            learning_rate=warm_start_learning_rate,
            iterations=warm_start_steps,
            cache_size=cache_size,
            **shared,
        )

    def emit_after(it: int, obj_s: torch.Tensor, mean_fn: Callable[[], torch.Tensor]) -> float:
        if offset and it == 0:  # the point the Adam steps ended at: already recorded as their last step
            return float("nan")
        return emit(it + offset, obj_s, mean_fn)

    extra: dict = {}
    if optimizer == "lbfgs" and lbfgs_outputs == "separate":
        it, f, reason, per_output = _separate_lbfgs(
            model,
            params,
            xs,
            ys,
            y_std,
            emit_after,
            learning_rate=learning_rate,
            iterations=iterations,
            prior=lengthscale_prior,
            **shared,
        )
        extra["iterations_per_output"] = [i + offset for i in per_output]
    else:
        it, f, reason = maximise_full_batch(
            params,
            evaluate,
            emit_after,
            optimizer=optimizer,
            learning_rate=learning_rate,
            iterations=iterations,
            cache_size=cache_size,
            **shared,
        )
    it += offset
    log.info("%s %s stopped after %d iterations (%s; objective %.6g)", model.method, optimizer, it, reason, f)
    out = current()
    out.metadata = {**out.metadata, "stop_reason": reason, **extra}
    return out


def _objective_of_raw(
    model, xs, ys, y_std, raw_ls, raw_sf2, raw_noise, zu, prior: LengthscalePrior | None
) -> tuple[torch.Tensor, MeanFn]:
    """collapsed_objective of ``model``'s method at raw (unconstrained) hyperparameters, plus the log prior density
    of the lengthscales when ``prior`` is set; ys / y_std may be a subset of the outputs (columns / entries matching
    the leading dimension of the raw parameters and zu)."""
    ls, sf2, nv = constrained_hyperparameters(raw_ls, raw_sf2, raw_noise, model.noise_std_floor, y_std)
    obj, mean = collapsed_objective(model.method, xs, ys, zu, ls, sf2, nv, model.jitter)
    return (obj if prior is None else obj + prior.log_density(raw_ls)), mean


def _separate_lbfgs(
    model,
    params,
    xs,
    ys,
    y_std,
    emit,
    *,
    learning_rate,
    iterations,
    n_samples,
    log_y_std,
    log_every,
    history_size,
    max_line_search,
    tolerance,
    tolerance_window,
    grad_tolerance,
    what,
    prior,
) -> tuple[int, float, str, list[int]]:
    """One L-BFGS per output (:func:`gpmpc.gp.lbfgs_batched.minimise_batched`) on the loss -objective_p / N.

    ``params`` (raw lengthscale (P, D), raw signal variance (P,), raw noise std (P,)[, inducing (P, M, D)]) are
    flattened per output into x (P, n) and written back at the end. Returns (iterations of the longest run,
    summed objective in original units, the stop reason shared by all outputs or the per-output reasons joined
    by commas, the iterations of each output)."""
    P = ys.shape[1]
    sizes = [p[0].numel() for p in params]
    fixed_zu = None if len(params) == 4 else torch.as_tensor(model.inducing, dtype=xs.dtype, device=xs.device)

    def unpack(x: torch.Tensor, rows: torch.Tensor) -> tuple[torch.Tensor, ...]:
        parts = torch.split(x, sizes, dim=1)
        out = [part.reshape(rows.numel(), *p.shape[1:]) for part, p in zip(parts, params, strict=True)]
        return (*out, fixed_zu[rows]) if fixed_zu is not None else tuple(out)

    def evaluate(rows: torch.Tensor, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        x = x.detach().requires_grad_(True)
        with torch.enable_grad():
            obj_s, mean_fn = _objective_of_raw(model, xs, ys[:, rows], y_std[rows], *unpack(x, rows), prior)
            (grad,) = torch.autograd.grad(obj_s.sum() / -n_samples, x)
        return obj_s.detach() / -n_samples, grad, mean_fn()  # the mean at the training inputs: for the log

    def write_back(x: torch.Tensor) -> None:  # into params: emit (the training log) and the caller read them
        with torch.no_grad():
            for p, part in zip(params, unpack(x, torch.arange(P, device=xs.device)), strict=False):
                p.copy_(part)

    def on_step(it: int, x: torch.Tensor, loss: torch.Tensor, mean: torch.Tensor, last: bool) -> None:
        if it % log_every == 0 or last:
            write_back(x)
            emit(it, -n_samples * loss, lambda: mean)

    x0 = torch.cat([p.detach().reshape(P, -1) for p in params], dim=1)
    try:
        res = minimise_batched(
            evaluate,
            x0,
            iterations=iterations,
            tolerance=tolerance,
            tolerance_window=tolerance_window,
            grad_tolerance=grad_tolerance,
            history_size=history_size,
            learning_rate=learning_rate,
            max_line_search=max_line_search,
            offset=torch.as_tensor(log_y_std, dtype=xs.dtype, device=xs.device),
            on_step=on_step,
        )
    except ValueError as exc:
        raise NumericalError(f"{what} training objective", str(exc), "raise gp.noise_std_floor or gp.jitter") from exc
    write_back(res.x)
    f = float((-res.loss * n_samples).cpu().numpy().sum() - n_samples * np.sum(log_y_std))
    reason = res.reasons[0] if len(set(res.reasons)) == 1 else ",".join(res.reasons)
    return max(res.iterations), f, reason, res.iterations


def collapsed_class(method: str) -> type[CollapsedSparseGP]:
    """FITC or VFE class for ``method``."""
    _check_method(method)
    return FITC if method == "fitc" else VFE
