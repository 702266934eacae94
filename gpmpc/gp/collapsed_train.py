"""Training of the collapsed sparse GPs (see :mod:`gpmpc.gp.collapsed`): hyperparameters and inducing inputs by
L-BFGS (summed or one per output) or Adam, and the per-output choice among restarts."""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
import torch

from gpmpc.errors import ConfigError
from gpmpc.gp.base import GPModel
from gpmpc.gp.conditioning import RANK_TOLERANCE, redundant_inducing
from gpmpc.gp.hyperprior import LengthscalePrior
from gpmpc.gp.inducing import conditional_variance_picks
from gpmpc.gp.kernels import DTYPE, constrained_hyperparameters, with_torch_threads
from gpmpc.gp.optimise import maximise_full_batch
from gpmpc.gp.separate_lbfgs import objective_of_raw, separate_lbfgs

if TYPE_CHECKING:
    from gpmpc.gp.collapsed import CollapsedSparseGP

log = logging.getLogger("gpmpc.gp.collapsed")  # the logger these messages had before the module split

LBFGS_OUTPUTS = ("summed", "separate")
LogFn = Callable[[int, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray], None]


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
    reinit_rounds: int = 0,
    reinit_tolerance: float = RANK_TOLERANCE,
    output_workers: int | None = None,
    on_progress: Callable[[int, float], None] | None = None,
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
    "separate" (one L-BFGS per output, each with its own memory, line search and stopping rule: VFE each output
    alone, FITC all outputs evaluated in one batched call; :mod:`gpmpc.gp.separate_lbfgs`; its relative tolerance
    is per output, on the per-sample objective). ``lengthscale_prior`` (:mod:`gpmpc.gp.hyperprior`; None: maximum
    likelihood): maximise
    objective + log prior instead (the logged objective is that sum; ``objective()`` of the result is not).
    ``on_log(it, objective (P,), rmse (P,), lengthscales, signal_var, noise_var)`` (original units) at
    iteration 0, every ``log_every``, at the stop and at the end (rows the per-output VFE runs record after the
    fact come with ``at=`` the time.perf_counter() their state was reached). ``num_threads``: torch intra-op threads
    while training (None: all available cores; restored afterwards). ``reinit_rounds`` (separate L-BFGS with
    trained inducing inputs only): after the run, up to that many rounds that replace redundant inducing inputs
    and train the outputs concerned on (:func:`_reinitialise_redundant`; ``reinit_tolerance`` as its tolerance).
    ``on_progress(it, summed objective)``: progress of the per-output VFE runs while they run (their ``on_log`` rows
    are recorded afterwards, with the time each state was reached). ``output_workers`` (VFE, separate L-BFGS):
    worker processes that train the outputs side by side, each output alone
    (:mod:`gpmpc.gp.separate_lbfgs`; None or 0: all available cores; the result does not depend on it).
    """
    if optimizer not in ("lbfgs", "adam"):
        raise ConfigError(
            "gp.optimizer", f"unknown optimizer {optimizer!r} for {model.method}", "use 'lbfgs' or 'adam'"
        )
    if lbfgs_outputs not in LBFGS_OUTPUTS:
        raise ConfigError("gp.lbfgs_outputs", f"unknown choice {lbfgs_outputs!r}", f"use one of {LBFGS_OUTPUTS}")
    _check_reinit(reinit_rounds, reinit_tolerance, optimizer == "lbfgs" and lbfgs_outputs == "separate", train_inducing)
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
            return objective_of_raw(model, xs, ys, y_std, *hyp, zu, lengthscale_prior)

    def emit(it: int, obj_s: torch.Tensor, mean_fn: Callable[[], torch.Tensor], at: float | None = None) -> float:
        obj = obj_s.detach().cpu().numpy() - N * log_y_std
        if on_log is not None:
            err = (mean_fn() - ys.T).cpu().numpy() * s.y_std[:, None]
            cur = current()
            rmse = np.sqrt(np.mean(err**2, axis=1))
            extra = {} if at is None else {"at": at}
            on_log(it, obj, rmse, cur.lengthscales, cur.signal_variance, cur.noise_variance, **extra)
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
    separate = dict(prior=lengthscale_prior, output_workers=output_workers, on_progress=on_progress)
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

    def emit_after(it: int, obj_s: torch.Tensor, mean_fn: Callable[[], torch.Tensor], at: float | None = None) -> float:
        if offset and it == 0:  # the point the Adam steps ended at: already recorded as their last step
            return float("nan")
        return emit(it + offset, obj_s, mean_fn, at)

    extra: dict = {}
    if optimizer == "lbfgs" and lbfgs_outputs == "separate":
        it, f, reason, per_output = separate_lbfgs(
            model,
            params,
            xs,
            ys,
            y_std,
            emit_after,
            learning_rate=learning_rate,
            iterations=iterations,
            **separate,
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
    if reinit_rounds:
        extra["reinit"] = _reinitialise_redundant(
            model,
            params,
            xs,
            ys,
            y_std,
            lambda: evaluate(False)[0].detach().clone(),
            emit,
            first=it,
            rounds=int(reinit_rounds),
            redundancy=float(reinit_tolerance),
            per_output=extra["iterations_per_output"],
            learning_rate=learning_rate,
            iterations=iterations,
            **separate,
            **shared,
        )
        it += sum(r["iterations"] for r in extra["reinit"])
    log.info("%s %s stopped after %d iterations (%s; objective %.6g)", model.method, optimizer, it, reason, f)
    out = current()
    out.metadata = {**out.metadata, "stop_reason": reason, **extra}
    return out


def _check_reinit(rounds, tolerance, separate: bool, train_inducing: bool) -> None:
    if isinstance(rounds, bool) or not isinstance(rounds, int | np.integer) or rounds < 0:
        raise ConfigError("gp.reinit_rounds", f"must be an integer >= 0, got {rounds!r}", "use e.g. gp.reinit_rounds=2")
    if not isinstance(tolerance, int | float) or not 0.0 < float(tolerance) < 1.0:
        raise ConfigError(
            "gp.reinit_tolerance", f"must be a number in (0, 1), got {tolerance!r}", "use e.g. gp.reinit_tolerance=1e-6"
        )
    if rounds and not (separate and train_inducing):
        raise ConfigError(
            "gp.reinit_rounds",
            "replacing redundant inducing inputs needs trained inducing inputs and one L-BFGS per output",
            "set gp.optimizer=lbfgs, gp.lbfgs_outputs=separate and gp.train_inducing=true, or gp.reinit_rounds=0",
        )


def _reinitialise_redundant(
    model, params, xs, ys, y_std, objective, emit, *, first, rounds, redundancy, per_output, **lbfgs
) -> list[dict]:
    """Up to ``rounds`` times: per output, replace the inducing inputs beyond the effective rank (conditional
    variance <= ``redundancy`` sf2 given the others: :func:`gpmpc.gp.conditioning.redundant_inducing`) by the
    training inputs of largest conditional variance (:func:`gpmpc.gp.inducing.conditional_variance_picks`) and train
    those outputs on from there with a fresh L-BFGS memory; an output keeps a round's result only where its
    objective (``objective()``: (P,), prior included) rose. Stops early once no output has a redundant input or
    no output kept a round (the next would repeat it).
    ``per_output`` (iterations per output) is updated in place. Returns one record per round that ran."""
    raw_ls, raw_sf2, raw_noise, zu = params
    records: list[dict] = []
    done = first
    for r in range(rounds):
        with torch.no_grad():
            ls, sf2, _ = constrained_hyperparameters(raw_ls, raw_sf2, raw_noise, model.noise_std_floor, y_std)
        redundant = redundant_inducing(zu.detach().cpu().numpy(), ls.cpu().numpy(), redundancy)
        which = [p for p, idx in enumerate(redundant) if idx.size]
        if not which:
            break
        before, saved = objective(), [p.detach().clone() for p in params]
        with torch.no_grad():
            for p in which:
                keep = torch.as_tensor(np.setdiff1d(np.arange(zu.shape[1]), redundant[p]), device=zu.device)
                new = conditional_variance_picks(xs, zu[p, keep], ls[p], sf2[p], redundant[p].size, model.jitter)
                zu[p] = torch.cat([zu[p, keep], new])
        only = torch.zeros(len(redundant), dtype=torch.bool, device=xs.device)
        only[which] = True

        def emit_round(i, obj_s, mean_fn, at=None, base=done):  # iteration 0: the previous run's last logged point
            return emit(i + base, obj_s, mean_fn, at) if i else float("nan")

        it, _, _, iters = separate_lbfgs(model, params, xs, ys, y_std, emit_round, only=only, **lbfgs)
        after = objective()
        kept = [bool(after[p] >= before[p]) for p in which]
        with torch.no_grad():
            for p in (p for p, k in zip(which, kept, strict=True) if not k):
                for current, old in zip(params, saved, strict=True):
                    current[p] = old[p]
        for p in which:
            per_output[p] += iters[p]
        done += it
        gain = [float(after[p] - before[p]) for p in which]
        replaced = [int(redundant[p].size) for p in which]
        records.append({"outputs": which, "replaced": replaced, "gain": gain, "kept": kept, "iterations": int(it)})
        log.info(
            "%s re-initialisation round %d: outputs %s, inputs replaced %s, objective gain %s nat (kept %s)",
            model.method,
            r + 1,
            which,
            replaced,
            np.round(gain, 2).tolist(),
            kept,
        )
        if not any(kept):  # back where the round started: another round would repeat it
            break
    return records


def best_per_output(fits: list, prior: LengthscalePrior | None = None) -> GPModel:
    """One collapsed model taking, for each output, the parameters of the fit in ``fits`` with the highest
    objective (plus the log prior density of its lengthscales when ``prior`` is set; outputs are independent GPs).
    The choice and every fit's score go into the metadata."""
    if len(fits) == 1:
        return fits[0]
    obj = np.stack([f.objective() for f in fits])  # (R, P)
    if prior is not None:
        obj = obj + np.stack([prior.log_density(torch.as_tensor(f.raw_lengthscale)).numpy() for f in fits])
    pick = np.argmax(obj, axis=0)
    rows = np.arange(obj.shape[1])

    def take(name: str) -> np.ndarray:
        return np.stack([getattr(f, name) for f in fits])[pick, rows]

    best = fits[0].replace(
        inducing=take("inducing"),
        raw_lengthscale=take("raw_lengthscale"),
        raw_signal_var=take("raw_signal_var"),
        raw_noise_std=take("raw_noise_std"),
        metadata={**fits[0].metadata, "restart_objectives": obj.tolist(), "restart_chosen": pick.tolist()},
    )
    return best
