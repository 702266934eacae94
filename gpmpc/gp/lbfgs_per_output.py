"""P independent L-BFGS runs, one per problem (GP output), side by side in worker processes.

Every problem runs :func:`gpmpc.gp.lbfgs_batched.minimise_batched` on its own (a batch of one), so its iterates do
not depend on which other problems run, on how many workers run them or in which order: batched products round
differently with the batch size, a run of one does not. The BLAS is held at one thread meanwhile (OpenBLAS'
GEMMs round differently with its thread count). Workers are forked processes, which the kernel ends with this one
(on Linux; elsewhere, or with ``workers`` 1, the problems run one after another in this process). Not threads: the
evaluation's many small numpy calls hold the GIL (measured on the 2-core machine: two threads ran the VFE bound
1.14x as fast as one, two processes 2x). ``on_step`` is replayed afterwards, in iteration order, with the state
of all problems, as the batched run calls it: at iteration 0, every ``record_every`` iterations and at the last.
"""

from __future__ import annotations

import bisect
import ctypes
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable
from concurrent.futures import Executor, ProcessPoolExecutor
from dataclasses import dataclass, field

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from gpmpc.gp.lbfgs_batched import BatchedResult, OnStep, minimise_batched

PR_SET_PDEATHSIG = 1  # linux/prctl.h
#: (problem p, x (1, n)) -> loss (1,), gradient (1, n), aux (1, ...) or None (as BatchedEvaluate, for one problem);
#: picklable (it is sent to the worker processes)
EvaluateOne = Callable[[int, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray | None]]


@dataclass
class _Trace:
    """What one problem's run recorded at iteration 0, every ``every`` iterations and at its last."""

    every: int
    its: list[int] = field(default_factory=list)
    states: list[tuple[np.ndarray, np.ndarray, np.ndarray | None]] = field(default_factory=list)

    def __call__(self, it: int, x: np.ndarray, loss: np.ndarray, aux: np.ndarray | None, last: bool) -> None:
        if it % self.every == 0 or last:
            self.its.append(it)
            self.states.append((x[0].copy(), loss[0].copy(), None if aux is None else aux[0].copy()))

    def at(self, it: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The state at iteration ``it`` (the last recorded one at or before it: its final state after its stop)."""
        return self.states[bisect.bisect_right(self.its, it) - 1]


def _solve(evaluate: EvaluateOne, p: int, x0: np.ndarray, run: bool, every: int, lbfgs: dict) -> tuple:
    """Problem p alone from x0 (1, n): (its BatchedResult, its _Trace). Not run: its value at x0 for the log."""
    trace = _Trace(every)
    if multiprocessing.parent_process() is not None:  # a forked worker: torch's OpenMP pool did not survive the fork,
        torch.set_num_threads(1)  # and with one thread torch never enters it (else its first parallel op hangs)
    with threadpool_limits(limits=1, user_api="blas"):
        if not run:
            loss, _, aux = evaluate(p, x0)
            trace(0, x0, loss, aux, True)
            return BatchedResult(x0.copy(), loss, [0], ["not run"], 1), trace
        return minimise_batched(lambda rows, x: evaluate(p, x), x0, on_step=trace, **lbfgs), trace


class _InProcess(Executor):
    """The problems one after another here (one worker, or no fork)."""

    def map(self, fn, *iterables, **_):  # noqa: D102
        return map(fn, *iterables)


def _die_with_parent(parent: int) -> None:
    """Worker initialiser: the kernel kills this worker when its parent ends, however it ends (SIGKILL included), so
    an interrupted training leaves no process behind (Linux: prctl PR_SET_PDEATHSIG)."""
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent ended before the line above
        os._exit(1)


def _executor(workers: int, jobs: int) -> Executor:
    """Forked workers on Linux (fork elsewhere is unsafe with the system's BLAS or cannot tie the workers' life to
    ours), else the problems one after another in this process."""
    if workers <= 1 or jobs <= 1 or not sys.platform.startswith("linux"):
        return _InProcess()
    return ProcessPoolExecutor(
        max_workers=min(workers, jobs),
        mp_context=multiprocessing.get_context("fork"),
        initializer=_die_with_parent,
        initargs=(os.getpid(),),
    )


def minimise_per_output(
    evaluate: EvaluateOne,
    x0: np.ndarray,
    *,
    workers: int,
    record_every: int,
    offset: np.ndarray | None = None,
    on_step: OnStep | None = None,
    only: np.ndarray | None = None,
    **lbfgs,
) -> BatchedResult:
    """As :func:`gpmpc.gp.lbfgs_batched.minimise_batched` (same rules, keyword arguments ``lbfgs`` and result), each
    problem run alone, ``workers`` of them at a time; ``on_step`` is replayed at the end (module docstring)."""
    x0 = np.array(x0, dtype=np.float64)
    P = x0.shape[0]
    offset = np.zeros(P) if offset is None else np.asarray(offset, dtype=np.float64)
    run = np.ones(P, dtype=bool) if only is None else np.asarray(only, dtype=bool)
    every = max(1, int(record_every))
    jobs = [(evaluate, p, x0[p : p + 1], bool(run[p]), every, {**lbfgs, "offset": offset[p : p + 1]}) for p in range(P)]
    with _executor(int(workers), int(run.sum())) as pool:
        done = list(pool.map(_solve, *zip(*jobs, strict=True)))
    results, traces = [r for r, _ in done], [t for _, t in done]
    iterations = [r.iterations[0] for r in results]
    if on_step is not None:
        last = max(iterations)
        for it in sorted({*range(0, last + 1, every), last}):
            states = [t.at(it) for t in traces]
            aux = None if states[0][2] is None else np.stack([s[2] for s in states])
            on_step(it, np.stack([s[0] for s in states]), np.stack([s[1] for s in states]), aux, it == last)
    return BatchedResult(
        x=np.concatenate([r.x for r in results]),
        loss=np.concatenate([r.loss for r in results]),
        iterations=iterations,
        reasons=[r.reasons[0] for r in results],
        evaluations=sum(r.evaluations for r in results),
    )
