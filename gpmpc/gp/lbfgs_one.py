"""L-BFGS for ONE problem: :func:`gpmpc.gp.lbfgs_batched.minimise_batched`'s rules and arithmetic for P = 1, with
the control flow in Python numbers instead of masks over a batch.

A run of one problem is what :mod:`gpmpc.gp.lbfgs_per_output` does for every GP output. In the batched driver each
of its ~40 bookkeeping operations per iteration is a numpy call on arrays of one row (1-2 us each here); a
direction, a trial point and a curvature pair need only a handful. The vectors keep their (1, n) shape and go
through the same numpy operations as in the batched driver (the curvature memory is the same object), and every
scalar step (Armijo test, backtracking factor, stopping rule) is the same IEEE double arithmetic in the same order,
so the iterates are bit for bit those of ``minimise_batched`` on the same problem alone
(tests/gp/test_lbfgs_one.py). Measured on the 2-core machine (n 380, a quadratic whose evaluation takes ~60 us,
history 50, one BLAS thread; /tmp script): one iteration took 291 us in the batched driver at P = 1 before its own
trims, 255 us after them and 163 us here.
"""

from __future__ import annotations

import math

import numpy as np

from gpmpc.gp.lbfgs_batched import ARMIJO_C1, BatchedEvaluate, BatchedResult, CurvatureMemory, OnStep, backtrack_factor

_ROW = np.zeros(1, dtype=np.int64)  # the one problem's row, as the batched evaluate and memory take it


def minimise_one(
    evaluate: BatchedEvaluate,
    x0: np.ndarray,
    *,
    iterations: int,
    tolerance: float,
    tolerance_window: int = 1,
    grad_tolerance: float = 0.0,
    history_size: int = 20,
    learning_rate: float = 1.0,
    max_line_search: int = 25,
    offset: np.ndarray | None = None,
    on_step: OnStep | None = None,
) -> BatchedResult:
    """:func:`gpmpc.gp.lbfgs_batched.minimise_batched` for x0 (1, n) (same arguments, rules and result)."""
    x = np.array(x0, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] != 1:
        raise ValueError(f"minimise_one takes one problem, x0 of shape (1, n); got {x.shape}")
    off = 0.0 if offset is None else float(np.asarray(offset, dtype=np.float64).reshape(-1)[0])
    loss, g, aux = evaluate(_ROW, x)
    calls = 1
    if not np.isfinite(loss).all():
        raise ValueError(f"non-finite initial loss {loss.tolist()}")
    memory = CurvatureMemory(1, x.shape[1], history_size)
    w = max(1, int(tolerance_window))
    recent = [float(loss[0])]  # the losses of the last w + 1 iterations
    reason = None
    if grad_tolerance > 0 and float(np.abs(g).max()) <= grad_tolerance:
        reason = "grad_tolerance"
    if on_step is not None:
        on_step(0, x, loss, aux, reason is not None)
    it, restarted = 0, False
    with np.errstate(divide="ignore", invalid="ignore"):
        while reason is None and it < iterations:
            it += 1
            d = -memory.apply(_ROW, g)
            slope = float((g * d).sum(-1)[0])
            if not slope < 0:  # not a descent direction (or NaN): forget the memory, go along -g
                memory.clear(_ROW)
                d = -g
                slope = float((g * d).sum(-1)[0])
            if memory.count[0] == 0:
                g1 = float(np.abs(g).sum(-1)[0])
                alpha = learning_rate * min(1.0 / g1 if g1 != 0.0 else math.inf, 1.0)
            else:
                alpha = learning_rate
            f0, accepted = float(loss[0]), False
            for _ in range(max_line_search):
                lt, gt, at = evaluate(_ROW, x + alpha * d)
                calls += 1
                f1 = float(lt[0])
                if math.isfinite(f1) and f1 <= f0 + ARMIJO_C1 * alpha * slope:
                    accepted = True
                    break
                alpha *= backtrack_factor(alpha, f0, f1, slope)
            stalled = not accepted
            if accepted:
                s = alpha * d
                y = gt - g
                if float((s * y).sum(-1)[0]) > 0:
                    memory.push(_ROW, s, y)
                x = x + s
                loss, g = lt, gt
                if aux is not None:
                    aux = at
            else:  # no acceptable step: restart from -g once; a second time in a row ends the run
                memory.clear(_ROW)
                if restarted:
                    reason = "tolerance"
            restarted = stalled
            recent = [*recent[-w:], float(loss[0])]
            if reason is None and len(recent) == w + 1:
                scale = w * tolerance * max(abs(float(loss[0]) + off), 1.0)
                if abs(recent[-1] - recent[0]) <= scale:
                    reason = "tolerance"
            if reason is None and grad_tolerance > 0 and float(np.abs(g).max()) <= grad_tolerance:
                reason = "grad_tolerance"
            if on_step is not None:
                on_step(it, x, loss, aux, reason is not None or it == iterations)
    return BatchedResult(
        x=x, loss=np.array(loss, dtype=np.float64), iterations=[it], reasons=[reason or "iterations"], evaluations=calls
    )
