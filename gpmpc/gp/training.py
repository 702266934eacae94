"""One entry point for GP training: :func:`fit_gp` -> (GPModel, TrainingHistory)."""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from gpmpc.errors import ConfigError
from gpmpc.gp.base import GPModel, InducingPointGP
from gpmpc.gp.collapsed import COLLAPSED_METHODS, collapsed_class, train_collapsed
from gpmpc.gp.collapsed_train import best_per_output
from gpmpc.gp.conditioning import RANK_TOLERANCE
from gpmpc.gp.dataset import GPDataset
from gpmpc.gp.exact import ExactGP, train_exact
from gpmpc.gp.hyperprior import lengthscale_prior
from gpmpc.gp.kernels import resolve_threads, torch_threads
from gpmpc.gp.svgp import SVGP, train_svgp
from gpmpc.gp.training_checks import _positive, resolve_device
from gpmpc.gp.training_history import TrainingHistory, _Recorder

__all__ = [
    "ADAM_DEFAULTS",
    "DEFAULTS",
    "METHODS",
    "OBJECTIVE_REVISIONS",
    "TrainingHistory",
    "_Recorder",
    "_positive",
    "best_per_output",
    "fit_gp",
    "resolve_device",
    "with_exact_ml_hyperparameters",
]

log = logging.getLogger(__name__)

METHODS = ("exact", "fitc", "vfe", "svgp")
#: revision of each method's training-objective numerics, raised when a change alters the optimisation path (not
#: just its speed); `gpmpc bench gp` does not reuse cached fits of an older revision. vfe 2: the bound through the
#: whitened A = L^-1 K_uf instead of the Gram K_uf K_fu (noisy by ~0.2 nat when K_uu is ill-conditioned); vfe 3: the
#: bound in numpy one output at a time (gpmpc/gp/vfe_bound.py; rounds differently from the batched torch one).
OBJECTIVE_REVISIONS = {"exact": 1, "fitc": 1, "vfe": 3, "svgp": 1}
# method -> (iterations, learning_rate, log_every) used when the argument is None
DEFAULTS = {"exact": (200, 1.0, 1), "fitc": (300, 1.0, 1), "vfe": (300, 1.0, 1), "svgp": (2000, 0.05, 50)}
# fitc / vfe with optimizer="adam": (iterations, learning_rate, log_every) when the argument is None
ADAM_DEFAULTS = (2000, 0.05, 50)


def fit_gp(
    dataset: GPDataset,
    method: str,
    *,
    num_inducing: int = 20,
    iterations: int | None = None,
    learning_rate: float | None = None,
    batch_size: int = 128,
    noise_std_floor: float = 1e-4,
    init_inducing: str | np.ndarray = "kmeans",
    seed: int = 0,
    log_every: int | None = None,
    device: str = "cpu",
    progress: Callable[[int, int, float], None] | None = None,
    init_lengthscale: float = 3.0,
    init_signal_var: float = 1.0,
    init_noise_var: float = 0.01,
    normalise: bool = True,
    std_floor: float = 1e-8,
    optimizer: str = "lbfgs",
    tolerance: float = 1e-9,
    grad_tolerance: float = 0.0,
    tolerance_window: int = 1,
    history_size: int = 20,
    init_q: str = "collapsed",
    q_update: str = "natgrad",
    natgrad_step: float = 0.3,
    final_lr_fraction: float = 0.06,
    final_q: str = "collapsed",
    jitter: float = 1e-6,
    num_threads: int | None = None,
    train_inducing: bool = True,
    restarts: int = 1,
    warm_start_steps: int = 0,
    warm_start_learning_rate: float = 0.05,
    lbfgs_outputs: str = "separate",
    lengthscale_prior_std: float | None = None,
    lengthscale_prior_median: float = 3.0,
    reinit_rounds: int = 0,
    reinit_tolerance: float = RANK_TOLERANCE,
    output_workers: int | None = None,
) -> tuple[GPModel, TrainingHistory]:
    """Train a GP of ``method`` ("exact", "fitc", "vfe" or "svgp") on ``dataset``; returns (model, history).

    Common: ``iterations`` (None -> exact 200 L-BFGS iterations, stopping early when the relative
    objective change per iteration is below ``tolerance``; svgp 2000 Adam steps), ``learning_rate``
    (None -> exact 1.0 = L-BFGS initial step, use ~0.05 with optimizer="adam"; svgp 0.05),
    ``log_every`` (None -> exact 1, svgp 50), noise_std_floor (original output units), ``seed``,
    ``device`` ("cpu" | "cuda"), ``progress(iteration, total, objective)`` called at each logged step.
    init_lengthscale / init_signal_var / init_noise_var are in standardised units (inputs and targets
    scaled to zero mean, unit std when ``normalise``; stds floored at ``std_floor``).
    Exact, FITC and VFE: ``optimizer`` ("lbfgs" | "adam"), ``tolerance`` (L-BFGS stop on the relative
    objective change per iteration, averaged over the last ``tolerance_window`` iterations) and
    ``history_size`` (L-BFGS curvature pairs kept), ``grad_tolerance`` (L-BFGS stop on the largest gradient entry of
    the per-sample loss; 0 = off); see :mod:`gpmpc.gp.optimise`. With adam exactly ``iterations`` steps run.
    FITC / VFE (see :mod:`gpmpc.gp.collapsed`): iterations None -> 300 L-BFGS iterations (2000 with
    adam), learning_rate None -> 1.0 (0.05 with adam), log_every None -> 1 (50 with adam); num_inducing,
    init_inducing and jitter as for SVGP; ``train_inducing`` (optimise the inducing inputs too);
    ``warm_start_steps`` / ``warm_start_learning_rate``: full-batch Adam steps before L-BFGS; ``restarts``: fits
    from ``init_inducing`` and from restarts - 1 further seeded random subsets (seeds seed+1, ...), keeping per
    output the fit with the highest objective (log marginal likelihood / bound); the history is the first fit's.
    ``lbfgs_outputs``: "summed" (one L-BFGS on the summed objective) or "separate" (one L-BFGS per output;
    see :func:`gpmpc.gp.collapsed.train_collapsed`). ``lengthscale_prior_std`` (None: type-II maximum likelihood) /
    ``lengthscale_prior_median``: log-normal prior on the standardised lengthscales, type-II MAP
    (:mod:`gpmpc.gp.hyperprior`); restarts are then compared by objective + log prior. ``reinit_rounds`` /
    ``reinit_tolerance``: rounds that replace redundant inducing inputs after the L-BFGS run
    (:func:`gpmpc.gp.collapsed_train.train_collapsed`; 0 = none). ``output_workers`` (VFE with separate L-BFGS):
    worker processes training the outputs side by side (None or 0: all available cores; the result is the same for any).
    SVGP only (see :func:`gpmpc.gp.svgp.train_svgp`): num_inducing M, batch_size, init_inducing
    ("kmeans" | "random" | (M, D) array in original units), init_q ("collapsed" | "prior"),
    q_update ("natgrad" | "adam"), natgrad_step, final_lr_fraction (Adam learning rate decays
    geometrically to learning_rate * final_lr_fraction), final_q ("collapsed" | "none"), jitter
    (relative to sf2 on K_uu).
    ``num_threads``: torch intra-op threads while training, restored afterwards (0: all available cores; None:
    all available cores for exact/fitc/vfe and 1 for svgp, whose minibatch-128 ops are too small to gain from
    threads; 1 is also the robust choice on a machine other processes keep busy: idle OpenMP threads spin).
    Deterministic for a given seed on a given device and thread count.
    """
    if method not in METHODS:
        raise ConfigError("gp.method", f"unknown GP method {method!r}", f"use one of {list(METHODS)}")
    prior = lengthscale_prior(lengthscale_prior_median, lengthscale_prior_std)
    if prior is not None and method not in COLLAPSED_METHODS:
        raise ConfigError(
            "gp.lengthscale_prior_std",
            f"a lengthscale prior is only implemented for {list(COLLAPSED_METHODS)}, not {method!r}",
            "set gp.lengthscale_prior_std=null",
        )
    if not isinstance(dataset, GPDataset):
        raise ConfigError(
            "gp.dataset",
            f"expected a GPDataset, got {type(dataset).__name__}",
            "build it with GPDataset(Z, Y) or residual_dataset(...)",
        )
    d_iter, d_lr, d_log = DEFAULTS[method]
    if method in COLLAPSED_METHODS and optimizer == "adam":
        d_iter, d_lr, d_log = ADAM_DEFAULTS
    iterations = d_iter if iterations is None else iterations
    learning_rate = d_lr if learning_rate is None else learning_rate
    log_every = d_log if log_every is None else log_every
    _positive("gp.iterations", iterations, integer=True, allow_zero=True)
    _positive("gp.learning_rate", learning_rate)
    _positive("gp.log_every", log_every, integer=True)
    _positive("gp.tolerance_window", tolerance_window, integer=True)
    _positive("gp.history_size", history_size, integer=True)
    _positive("gp.tolerance", tolerance, allow_zero=True)
    _positive("gp.grad_tolerance", grad_tolerance, allow_zero=True)
    _positive("gp.batch_size", batch_size, integer=True)
    _positive("gp.noise_std_floor", noise_std_floor)
    dev = resolve_device(device)
    for name, val in (("output_workers", output_workers), ("num_threads", num_threads)):  # None or 0: all cores
        if val is not None:
            _positive(f"gp.{name}", val, integer=True, allow_zero=True)
    if num_threads is None and method == "svgp":
        num_threads = 1  # minibatch ops: a second thread only adds synchronisation (and spins on a busy machine)
    torch.manual_seed(seed)
    rec = _Recorder(int(iterations), progress)
    t0 = time.perf_counter()
    inits = {"init_lengthscale": init_lengthscale, "init_signal_var": init_signal_var, "init_noise_var": init_noise_var}
    for name, val in inits.items():
        _positive(f"gp.{name}", val)
    inits.update(noise_std_floor=noise_std_floor, normalise=normalise, std_floor=std_floor)
    settings: dict = {
        "method": method,
        "iterations": int(iterations),
        "learning_rate": float(learning_rate),
        "seed": int(seed),
        "device": str(dev),
        "num_threads": resolve_threads(num_threads),
        "history_size": int(history_size),
        **inits,
    }
    with torch_threads(num_threads):
        if method == "exact":
            model: GPModel = train_exact(
                ExactGP.initial(dataset, **inits),
                iterations=int(iterations),
                optimizer=optimizer,
                learning_rate=float(learning_rate),
                tolerance=tolerance,
                grad_tolerance=grad_tolerance,
                tolerance_window=int(tolerance_window),
                history_size=int(history_size),
                log_every=int(log_every),
                device=dev,
                num_threads=num_threads,
                on_log=rec,
            )
            settings.update(
                optimizer=optimizer,
                tolerance=tolerance,
                grad_tolerance=grad_tolerance,
                tolerance_window=int(tolerance_window),
                stop_reason=model.metadata.get("stop_reason"),
            )
        elif method in COLLAPSED_METHODS:
            _positive("gp.num_inducing", num_inducing, integer=True)
            _positive("gp.restarts", restarts, integer=True)
            _positive("gp.warm_start_steps", warm_start_steps, integer=True, allow_zero=True)
            _positive("gp.warm_start_learning_rate", warm_start_learning_rate)
            fits = []
            for r in range(int(restarts)):
                init = collapsed_class(method).initial(
                    dataset,
                    int(num_inducing),
                    init_inducing=init_inducing if r == 0 else "random",
                    seed=seed + r,
                    jitter=jitter,
                    **inits,
                )
                fits.append(
                    train_collapsed(
                        init,
                        iterations=int(iterations),
                        optimizer=optimizer,
                        learning_rate=float(learning_rate),
                        tolerance=tolerance,
                        grad_tolerance=grad_tolerance,
                        tolerance_window=int(tolerance_window),
                        history_size=int(history_size),
                        train_inducing=bool(train_inducing),
                        log_every=int(log_every),
                        device=dev,
                        num_threads=num_threads,
                        on_log=rec if r == 0 else None,
                        on_progress=rec.live if r == 0 else None,
                        warm_start_steps=int(warm_start_steps),
                        warm_start_learning_rate=float(warm_start_learning_rate),
                        lbfgs_outputs=str(lbfgs_outputs),
                        lengthscale_prior=prior,
                        reinit_rounds=reinit_rounds,
                        reinit_tolerance=reinit_tolerance,
                        output_workers=output_workers,
                    )
                )
            model = best_per_output(fits, prior)
            settings.update(restarts=int(restarts), **(prior.settings() if prior is not None else {}))
            if optimizer == "lbfgs":
                settings.update(lbfgs_outputs=str(lbfgs_outputs))
            if reinit_rounds:
                settings.update(
                    reinit_rounds=int(reinit_rounds),
                    reinit_tolerance=float(reinit_tolerance),
                    reinit=model.metadata.get("reinit", []),
                )
            if optimizer == "lbfgs" and warm_start_steps > 0:
                settings.update(
                    warm_start_steps=int(warm_start_steps), warm_start_learning_rate=float(warm_start_learning_rate)
                )
            if restarts > 1:
                settings.update(
                    restart_objectives=model.metadata["restart_objectives"],
                    restart_chosen=model.metadata["restart_chosen"],
                )
            settings.update(
                num_inducing=int(model.num_inducing),
                optimizer=optimizer,
                tolerance=tolerance,
                grad_tolerance=grad_tolerance,
                tolerance_window=int(tolerance_window),
                stop_reason=model.metadata.get("stop_reason"),
                jitter=jitter,
                train_inducing=bool(train_inducing),
                init_inducing=init_inducing if isinstance(init_inducing, str) else "array",
            )
            if "iterations_per_output" in model.metadata:  # separate L-BFGS (of the first fit with restarts)
                settings.update(iterations_per_output=model.metadata["iterations_per_output"])
        else:
            _positive("gp.num_inducing", num_inducing, integer=True)
            svgp = SVGP.initial(
                dataset,
                int(num_inducing),
                init_inducing=init_inducing,
                seed=seed,
                init_q=init_q,
                jitter=jitter,
                **inits,
            )
            model = train_svgp(
                svgp,
                dataset,
                iterations=int(iterations),
                learning_rate=float(learning_rate),
                final_lr_fraction=final_lr_fraction,
                batch_size=int(batch_size),
                q_update=q_update,
                natgrad_step=natgrad_step,
                final_q=final_q,
                seed=seed,
                log_every=int(log_every),
                device=dev,
                num_threads=num_threads,
                on_log=rec,
            )
            settings.update(
                num_inducing=int(model.num_inducing),
                batch_size=int(batch_size),
                init_q=init_q,
                q_update=q_update,
                natgrad_step=natgrad_step,
                final_lr_fraction=final_lr_fraction,
                final_q=final_q,
                jitter=jitter,
                init_inducing=init_inducing if isinstance(init_inducing, str) else "array",
            )
    if isinstance(model, InducingPointGP):  # jitter used, effective rank, bound with and without jitter
        # with the training's threads and the BLAS on one: the same values on any core count, and on the 2-core
        # machine the VFE bound's two evaluations took 52-60 ms each with 2 spinning threads instead of ~6
        with torch_threads(num_threads), threadpool_limits(limits=1, user_api="blas"):
            settings["conditioning"] = model.conditioning()
        log.info(
            "%s inducing set: effective rank %s of %d, jitter used %s",
            method,
            settings["conditioning"]["effective_rank"],
            model.num_inducing,
            np.array2string(np.asarray(settings["conditioning"]["jitter_used"]), precision=2),
        )
    hist = rec.history()
    model.metadata = {
        **settings,
        "num_samples": dataset.num_samples,
        "wall_s": time.perf_counter() - t0,
        "iterations_run": int(hist.iteration[-1]),
        "final_objective": float(hist.objective[-1]),
        "final_rmse": hist.rmse[-1].tolist(),
        "torch_version": torch.__version__,
    }
    log.info(
        "trained %s GP in %.2f s: objective %.6g, train RMSE %s",
        method,
        model.metadata["wall_s"],
        hist.objective[-1],
        np.array2string(hist.rmse[-1], precision=4),
    )
    return model, hist


def with_exact_ml_hyperparameters(
    model: SVGP,
    dataset: GPDataset,
    *,
    iterations: int | None = None,
    seed: int = 0,
    noise_std_floor: float = 1e-4,
    num_threads: int | None = 1,
    progress: Callable[[int, int, float], None] | None = None,
) -> SVGP:
    """Replace an SVGP's kernel hyperparameters by the exact GP's type-II ML estimate (eqs. 4.20-4.21).

    The inducing inputs of ``model`` are kept and q(u) is set to the collapsed (Titsias) optimum for the
    new hyperparameters, i.e. the sparse posterior (4.28-4.29) with M inducing points. For trajectory
    data (N ~ 1e3) the exact marginal likelihood is cheap and picks longer, better-extrapolating
    lengthscales than the M-point ELBO.
    """
    exact, _ = fit_gp(
        dataset,
        "exact",
        iterations=iterations,
        seed=seed,
        noise_std_floor=noise_std_floor,
        num_threads=num_threads,
        progress=progress,
    )
    out = SVGP.from_hyperparameters(
        dataset,
        model.inducing_inputs(),
        exact.lengthscales,
        exact.signal_variance,
        exact.noise_variance,
        init_q="collapsed",
        noise_std_floor=noise_std_floor,
    )
    out.metadata = {
        **model.metadata,
        "hyperparameters": "exact_ml",
        "exact_ml_iterations_run": exact.metadata["iterations_run"],
        "exact_ml_wall_s": exact.metadata["wall_s"],
    }
    return out
