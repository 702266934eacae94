"""The optimisation loop shared by the full-batch objectives (exact log marginal likelihood, FITC, VFE).

Maximises a per-output objective (P,) summed over outputs with torch L-BFGS (strong-Wolfe line search, one
iteration per ``step()`` so every iteration can be tested for convergence) or Adam.

L-BFGS stops at the first of (all float64, on the summed objective f in original units and the gradient of the
per-sample loss -f_std / N that the optimiser sees):
* ``tolerance``: mean relative objective change per iteration over the last ``tolerance_window`` (w) iterations,
  |f_k - f_{k-w}| <= w * tolerance * max(1, |f_k|) (w = 1: the change of one iteration). A window keeps one
  short step of the line search from ending a run that is still making progress;
* ``grad_tolerance``: max_i |d(-f_std / N) / d theta_i| <= grad_tolerance (0 disables);
* ``iterations`` (a cap, not the intended stop).
An iteration that takes no step (the quasi-Newton direction is not a descent direction) clears the L-BFGS memory
and restarts along the gradient; two such iterations in a row stop the run (reason ``tolerance``).
Adam runs exactly ``iterations`` steps (thesis-style baseline) and only evaluates the diagnostics (training
RMSE, objective at the new parameters) every ``log_every`` steps.
"""

from __future__ import annotations

import collections
import math
from collections.abc import Callable

import numpy as np
import torch

from gpmpc.errors import NumericalError

MeanFn = Callable[[], torch.Tensor]  # () -> predictive mean at the training inputs (P, N), standardised
Evaluate = Callable[[bool], tuple[torch.Tensor, MeanFn]]  # grad? -> (objective_std (P,), mean on demand)
Emit = Callable[[int, torch.Tensor, MeanFn], float]  # (iteration, objective_std, mean_fn) -> objective

STOP_REASONS = ("tolerance", "grad_tolerance", "iterations")


def _nonfinite(what: str, value: float, it: int) -> NumericalError:
    return NumericalError(
        f"{what} training objective",
        f"became {value} at iteration {it}",
        "raise gp.noise_std_floor or gp.jitter, or lower gp.learning_rate",
    )


def maximise_full_batch(
    params: list[torch.Tensor],
    evaluate: Evaluate,
    emit: Emit,
    *,
    n_samples: int,
    log_y_std: np.ndarray,
    optimizer: str,
    learning_rate: float,
    iterations: int,
    tolerance: float,
    log_every: int,
    history_size: int,
    max_line_search: int,
    cache_size: int,
    what: str,
    grad_tolerance: float = 0.0,
    tolerance_window: int = 1,
) -> tuple[int, float, str]:
    """Run the loop; returns (last iteration, objective in original units, stop reason in STOP_REASONS).

    ``emit`` is called at iteration 0, every ``log_every`` iterations, at the stop and at the last iteration.
    A non-finite objective raises NumericalError naming ``what``.
    """
    if optimizer == "adam":
        return _adam(params, evaluate, emit, n_samples, log_y_std, learning_rate, iterations, log_every, what)
    opt = torch.optim.LBFGS(
        params,
        lr=learning_rate,
        max_iter=1,  # one iteration per step(): test every iteration
        max_eval=1 + max_line_search,  # torch caps line-search evaluations at max_eval - 1
        history_size=history_size,
        line_search_fn="strong_wolfe",
        tolerance_grad=0.0,
        tolerance_change=0.0,
    )  # the stopping rules are ours (module docstring)
    # Memo of recent evaluations keyed by the parameter bytes: torch's LBFGS re-evaluates the point accepted
    # by the previous line search at the start of every step(); the convergence test and logging need it too.
    cache: dict[bytes, tuple] = {}

    def key() -> bytes:
        return b"".join(p.detach().cpu().numpy().tobytes() for p in params)

    def closure() -> torch.Tensor:
        k = key()
        hit = cache.get(k)
        if hit is None:
            opt.zero_grad()
            obj_s, mean_fn = evaluate(True)
            loss = -obj_s.sum() / n_samples
            loss.backward()
            gmax = max(float(p.grad.abs().max()) for p in params)
            hit = (loss.detach(), [p.grad.clone() for p in params], obj_s.detach(), mean_fn, gmax)
            cache[k] = hit
            while len(cache) > cache_size:
                cache.pop(next(iter(cache)))
        else:
            for p, g in zip(params, hit[1], strict=True):
                p.grad = g.clone()
        return hit[0]

    def at_current() -> tuple[torch.Tensor, MeanFn, float]:
        closure()  # a cache hit except before the first step
        hit = cache[key()]
        return hit[2], hit[3], hit[4]

    def total(obj_s: torch.Tensor) -> float:
        return float((obj_s.cpu().numpy() - n_samples * log_y_std).sum())

    obj_s, mean_fn, gmax = at_current()
    f = total(obj_s)
    recent = collections.deque([f], maxlen=max(1, int(tolerance_window)) + 1)  # f_{k-w} .. f_k
    if not math.isfinite(f):
        raise _nonfinite(what, f, 0)
    emit(0, obj_s, mean_fn)
    it, reason = 0, "iterations"
    if grad_tolerance > 0 and gmax <= grad_tolerance:
        return 0, f, "grad_tolerance"
    restarted = False
    for it in range(1, iterations + 1):
        opt.step(closure)
        obj_s, mean_fn, gmax = at_current()
        f_last, f = f, total(obj_s)
        if not math.isfinite(f):
            raise _nonfinite(what, f, it)
        if f == f_last:  # no step taken (the L-BFGS direction was not a descent direction): restart the memory once
            if restarted:
                reason = "tolerance"
            opt.state.clear()
            restarted = True
        else:
            restarted = False
        recent.append(f)
        w = len(recent) - 1
        if reason == "tolerance":
            pass
        elif w == recent.maxlen - 1 and abs(f - recent[0]) <= w * tolerance * max(1.0, abs(f)):
            reason = "tolerance"
        elif grad_tolerance > 0 and gmax <= grad_tolerance:
            reason = "grad_tolerance"
        stop = reason != "iterations"
        if stop or it % log_every == 0 or it == iterations:
            emit(it, obj_s, mean_fn)
        if stop:
            break
    return it, f, reason


def _adam(params, evaluate, emit, n_samples, log_y_std, learning_rate, iterations, log_every, what):
    """Plain full-batch Adam: one objective + gradient per step; diagnostics only at logged steps."""
    opt = torch.optim.Adam(params, lr=learning_rate)

    def logged(it: int) -> float:
        with torch.no_grad():
            obj_s, mean_fn = evaluate(False)
        f = float((obj_s.cpu().numpy() - n_samples * log_y_std).sum())
        if not math.isfinite(f):
            raise _nonfinite(what, f, it)
        emit(it, obj_s, mean_fn)
        return f

    f = logged(0)
    for it in range(1, iterations + 1):
        opt.zero_grad(set_to_none=True)
        obj_s, _ = evaluate(True)
        loss = -obj_s.sum() / n_samples
        loss.backward()
        value = float(loss.detach())
        if not math.isfinite(value):
            raise _nonfinite(what, -value * n_samples, it - 1)
        opt.step()
        if it % log_every == 0 or it == iterations:
            f = logged(it)
    return iterations, f, "iterations"
