"""The optimisation loop shared by the full-batch objectives (exact log marginal likelihood, FITC, VFE).

Maximises a per-output objective (P,) summed over outputs with torch L-BFGS (strong-Wolfe line search, one
iteration per ``step()`` so every iteration can be logged and tested for convergence) or Adam.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import torch

from gpmpc.errors import NumericalError

Evaluate = Callable[[bool], tuple[torch.Tensor, torch.Tensor]]  # grad? -> (objective_std (P,), mean_std)
Emit = Callable[[int, torch.Tensor, torch.Tensor], float]  # (iteration, objective_std, mean_std) -> objective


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
) -> tuple[int, float]:
    """Run the loop; returns (last iteration, objective in original units).

    L-BFGS stops when the relative change of the objective in one iteration is <= ``tolerance``. A non-finite
    objective raises NumericalError naming ``what``.
    """
    if optimizer == "lbfgs":
        opt: torch.optim.Optimizer = torch.optim.LBFGS(
            params, lr=learning_rate, max_iter=1,  # one iteration per step(): log and test every iteration
            max_eval=1 + max_line_search,  # torch caps line-search evaluations at max_eval - 1
            history_size=history_size, line_search_fn="strong_wolfe")
    else:
        opt = torch.optim.Adam(params, lr=learning_rate)
    # Memo of recent evaluations keyed by the parameter bytes: torch's LBFGS re-evaluates the point accepted
    # by the previous line search at the start of every step(); logging needs it too.
    cache: dict[bytes, tuple] = {}

    def key() -> bytes:
        return b"".join(p.detach().cpu().numpy().tobytes() for p in params)

    def closure() -> torch.Tensor:
        k = key()
        hit = cache.get(k)
        if hit is None:
            opt.zero_grad()
            obj_s, mean_s = evaluate(True)
            loss = -obj_s.sum() / n_samples
            loss.backward()
            hit = (loss.detach(), [p.grad.clone() for p in params], obj_s.detach(), mean_s)
            cache[k] = hit
            while len(cache) > cache_size:
                cache.pop(next(iter(cache)))
        else:
            for p, g in zip(params, hit[1], strict=True):
                p.grad = g.clone()
        return hit[0]

    def at_current() -> tuple[torch.Tensor, torch.Tensor]:
        hit = cache.get(key())
        return (hit[2], hit[3]) if hit is not None else evaluate(False)

    f = f_prev = emit(0, *at_current())
    it = 0
    for it in range(1, iterations + 1):
        if optimizer == "lbfgs":
            opt.step(closure)
        else:
            closure()
            opt.step()
        should_log = it % log_every == 0 or it == iterations
        if not (should_log or optimizer == "lbfgs"):
            continue
        obj_s, mean_s = at_current()
        f = float((obj_s.detach().cpu().numpy() - n_samples * log_y_std).sum())
        if not math.isfinite(f):
            raise NumericalError(f"{what} training objective", f"became {f} at iteration {it}",
                                 "raise gp.noise_std_floor or gp.jitter, or lower gp.learning_rate")
        converged = optimizer == "lbfgs" and abs(f - f_prev) <= tolerance * max(1.0, abs(f))
        if should_log or converged:
            emit(it, obj_s, mean_s)
        if converged:
            break
        f_prev = f
    return it, f
