"""One L-BFGS per output of a collapsed sparse GP (``gp.lbfgs_outputs: separate``) on the loss -objective_p / N.

VFE: each output alone, over the numpy bound and its closed-form gradient (:mod:`gpmpc.gp.vfe_raw`), the outputs
side by side in ``output_workers`` processes (:mod:`gpmpc.gp.lbfgs_per_output`; the result does not depend on the
worker count). FITC: the outputs batched in one torch evaluation per trial point, differentiated by autograd
(:mod:`gpmpc.gp.lbfgs_batched`).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from gpmpc.errors import NumericalError
from gpmpc.gp.collapsed_objective import MeanFn, collapsed_objective
from gpmpc.gp.hyperprior import LengthscalePrior
from gpmpc.gp.kernels import constrained_hyperparameters, resolve_threads
from gpmpc.gp.lbfgs_batched import minimise_batched
from gpmpc.gp.lbfgs_per_output import minimise_per_output
from gpmpc.gp.vfe_bound import TrainingInputs
from gpmpc.gp.vfe_raw import VFETrainingLoss


def objective_of_raw(
    model, xs, ys, y_std, raw_ls, raw_sf2, raw_noise, zu, prior: LengthscalePrior | None
) -> tuple[torch.Tensor, MeanFn]:
    """collapsed_objective of ``model``'s method at raw (unconstrained) hyperparameters, plus the log prior density
    of the lengthscales when ``prior`` is set; ys / y_std may be a subset of the outputs (columns / entries matching
    the leading dimension of the raw parameters and zu)."""
    ls, sf2, nv = constrained_hyperparameters(raw_ls, raw_sf2, raw_noise, model.noise_std_floor, y_std)
    obj, mean = collapsed_objective(model.method, xs, ys, zu, ls, sf2, nv, model.jitter)
    return (obj if prior is None else obj + prior.log_density(raw_ls)), mean


def separate_lbfgs(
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
    output_workers: int | None = 1,
    on_progress: Callable[[int, float], None] | None = None,
    only: torch.Tensor | None = None,
) -> tuple[int, float, str, list[int]]:
    """One L-BFGS per output (module docstring).

    ``params`` (raw lengthscale (P, D), raw signal variance (P,), raw noise std (P,)[, inducing (P, M, D)]) are
    flattened per output into x (P, n) and written back at the end; ``only`` (P,) bool: train only these outputs;
    ``output_workers``: worker processes for the VFE outputs (None or 0: all cores); ``on_progress(iteration,
    summed objective in original units)``: their progress while they run (``emit`` records their rows afterwards).
    Returns (iterations of the longest run,
    summed objective in original units, the stop reason shared by all outputs or the per-output reasons joined
    by commas, the iterations of each output)."""
    P = ys.shape[1]
    sizes = [p[0].numel() for p in params]
    fixed_zu = None if len(params) == 4 else torch.as_tensor(model.inducing, dtype=xs.dtype, device=xs.device)

    def unpack(x: torch.Tensor, rows: torch.Tensor) -> tuple[torch.Tensor, ...]:
        parts = torch.split(x, sizes, dim=1)
        out = [part.reshape(rows.numel(), *p.shape[1:]) for part, p in zip(parts, params, strict=True)]
        return (*out, fixed_zu[rows]) if fixed_zu is not None else tuple(out)

    def evaluate(rows: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        rows_t = torch.as_tensor(rows, device=xs.device)
        xt = torch.as_tensor(x, device=xs.device).requires_grad_(True)
        with torch.enable_grad():
            obj_s, mean_fn = objective_of_raw(model, xs, ys[:, rows_t], y_std[rows_t], *unpack(xt, rows_t), prior)
            (grad,) = torch.autograd.grad(obj_s.sum() / -n_samples, xt)
        # the mean at the training inputs: for the log
        return _np(obj_s.detach() / -n_samples), _np(grad), _np(mean_fn())

    def write_back(x: np.ndarray) -> None:  # into params: emit (the training log) and the caller read them
        with torch.no_grad():
            xt = torch.as_tensor(x, device=xs.device)
            for p, part in zip(params, unpack(xt, torch.arange(P, device=xs.device)), strict=False):
                p.copy_(part)

    def original_units(loss: np.ndarray) -> float:  # summed objective
        return float((-loss * n_samples).sum() - n_samples * np.sum(log_y_std))

    def on_step(it: int, x: np.ndarray, loss: np.ndarray, mean: np.ndarray, last: bool, at: float | None = None):
        if it % log_every == 0 or last:
            write_back(x)
            emit(
                it,
                torch.as_tensor(-n_samples * loss, device=xs.device),
                lambda: torch.as_tensor(mean, device=xs.device),
                at,
            )

    x0 = _np(torch.cat([p.detach().reshape(P, -1) for p in params], dim=1))
    rules = dict(
        iterations=iterations,
        tolerance=tolerance,
        tolerance_window=tolerance_window,
        grad_tolerance=grad_tolerance,
        history_size=history_size,
        learning_rate=learning_rate,
        max_line_search=max_line_search,
        offset=np.asarray(log_y_std, dtype=np.float64),
        on_step=on_step,
        only=None if only is None else _np(only),
    )
    try:
        if model.method == "vfe":
            loss = VFETrainingLoss(
                TrainingInputs.of(_np(xs)),
                np.ascontiguousarray(_np(ys).T),
                _np(y_std),
                int(model.inducing.shape[1]),
                float(model.noise_std_floor),
                float(model.jitter),
                prior,
                None if fixed_zu is None else _np(fixed_zu),
            )
            workers = resolve_threads(output_workers)
            progress = None if on_progress is None else lambda it, losses: on_progress(it, original_units(losses))
            res = minimise_per_output(loss, x0, workers=workers, record_every=log_every, on_progress=progress, **rules)
        else:
            res = minimise_batched(evaluate, x0, **rules)
    except ValueError as exc:
        raise NumericalError(f"{what} training objective", str(exc), "raise gp.noise_std_floor or gp.jitter") from exc
    write_back(res.x)
    f = original_units(res.loss)
    reason = res.reasons[0] if len(set(res.reasons)) == 1 else ",".join(res.reasons)
    return max(res.iterations), f, reason, res.iterations


def _np(a: torch.Tensor) -> np.ndarray:
    """float64 numpy view (a copy only off the CPU) of a detached tensor: the L-BFGS bookkeeping is numpy."""
    return a.detach().cpu().numpy()
