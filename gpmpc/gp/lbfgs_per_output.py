"""P independent L-BFGS runs, one per problem (GP output), side by side in worker processes.

Every problem runs on its own (:func:`gpmpc.gp.lbfgs_one.minimise_one`: the batched driver's rules and arithmetic
for a batch of one), so its iterates do not depend on which other problems run, on how many workers run them or in
which order: batched products round differently with the batch size, a run of one does not. The BLAS is held at one
thread meanwhile (OpenBLAS' GEMMs round differently with its thread count). Workers are forked processes, which the
kernel ends with this one (on Linux; elsewhere, or with ``workers`` 1, the problems run one after another in this
process). Not threads: the evaluation's many small numpy calls hold the GIL (measured on the 2-core machine: two
threads ran the VFE bound 1.14x as fast as one, two processes 2x). ``on_step`` is replayed afterwards, in iteration
order, with the state of all problems, as the batched run calls it: at iteration 0, every ``record_every``
iterations and at the last.
"""

from __future__ import annotations

import bisect
import contextlib
import ctypes
import multiprocessing
import os
import signal
import sys
from collections.abc import Callable
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from time import perf_counter

import numpy as np
import torch
from threadpoolctl import threadpool_limits

from gpmpc.gp.lbfgs_batched import BatchedResult, OnStep
from gpmpc.gp.lbfgs_one import minimise_one

PR_SET_PDEATHSIG = 1  # linux/prctl.h
PROGRESS_POLL_S = 0.05  # how often the parent reads the workers' progress
#: (problem p, x (1, n)) -> loss (1,), gradient (1, n), aux (1, ...) or None (as BatchedEvaluate, for one problem);
#: picklable (it is sent to the worker processes)
EvaluateOne = Callable[[int, np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray | None]]


#: (problem p, iteration, loss): a problem's progress while it runs
Report = Callable[[int, int, float], None]


@dataclass
class _Trace:
    """What one problem's run recorded at iteration 0, every ``every`` iterations and at its last: iteration, state
    and the time.perf_counter() it was reached (the same clock in forked workers). ``report``: told at each record."""

    p: int
    every: int
    report: Report | None = None
    its: list[int] = field(default_factory=list)
    states: list[tuple[np.ndarray, np.ndarray, np.ndarray | None, float]] = field(default_factory=list)

    def __call__(self, it: int, x: np.ndarray, loss: np.ndarray, aux: np.ndarray | None, last: bool) -> None:
        if it % self.every == 0 or last:
            self.its.append(it)
            self.states.append((x[0].copy(), loss[0].copy(), None if aux is None else aux[0].copy(), perf_counter()))
            if self.report is not None:
                self.report(self.p, it, float(loss[0]))

    def at(self, it: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None, float]:
        """The state at iteration ``it`` (the last recorded one at or before it: its final state after its stop)."""
        return self.states[bisect.bisect_right(self.its, it) - 1]


#: set only inside a forked worker (by :func:`_start_worker`): the queue its progress goes to the parent by
_WORKER: dict = {}


def _solve(evaluate: EvaluateOne, p: int, x0: np.ndarray, run: bool, every: int, lbfgs: dict, report=None) -> tuple:
    """Problem p alone from x0 (1, n): (its BatchedResult, its _Trace). Not run: its value at x0 for the log.
    ``report``: progress here (in a worker: the parent's queue, if it gave one)."""
    queue = _WORKER.get("queue")
    if queue is not None:  # a forked worker whose parent follows the progress

        def report(q: int, it: int, loss: float) -> None:
            queue.put((q, it, loss))

    trace = _Trace(p, every, report)
    # a forked worker has the one BLAS thread it was forked with (_run_forked); setting it again would start
    # OpenBLAS' thread pool anew there, whose idle threads spin beside the runs (measured: ~0.1 s per worker)
    with contextlib.nullcontext() if "jobs" in _WORKER else threadpool_limits(limits=1, user_api="blas"):
        if run:
            res = minimise_one(lambda rows, x: evaluate(p, x), x0, on_step=trace, **lbfgs)
        else:
            loss, _, aux = evaluate(p, x0)
            trace(0, x0, loss, aux, True)
            res = BatchedResult(x0.copy(), loss, [0], ["not run"], 1)
    trace.report = None  # it goes back to the parent without its way of reporting
    return res, trace


def _start_worker(parent: int, queue, jobs: list) -> None:
    """Worker initialiser. The kernel kills this worker when its parent ends, however it ends (SIGKILL included), so
    an interrupted training leaves no process behind (Linux: prctl PR_SET_PDEATHSIG). torch's OpenMP pool did not
    survive the fork: with one thread torch never enters it (its first parallel op would hang). ``jobs`` come with
    the fork (the arguments of a forked worker are its copy of the parent's memory, nothing is pickled), so a job is
    sent as its index: the training data are not pickled once per output while the first outputs run."""
    ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    if os.getppid() != parent:  # the parent ended before the line above
        os._exit(1)
    torch.set_num_threads(1)
    _WORKER["queue"], _WORKER["jobs"] = queue, jobs


def _solve_job(k: int) -> tuple:
    """Job ``k`` of the list this worker was started with (:func:`_start_worker`)."""
    return _solve(*_WORKER["jobs"][k])


def _forked(workers: int, jobs: int) -> bool:
    """Forked workers on Linux (fork elsewhere is unsafe with the system's BLAS or cannot tie the workers' life to
    ours), else the problems one after another in this process."""
    return workers > 1 and jobs > 1 and sys.platform.startswith("linux")


def _run_forked(jobs: list, workers: int, report: Report | None) -> list:
    """The jobs in forked workers; their progress (``report``) while they run, the results once all are done."""
    ctx = multiprocessing.get_context("fork")
    queue = ctx.SimpleQueue() if report is not None else None  # put() writes at once: nothing is left in flight
    pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_start_worker, initargs=(os.getpid(), queue, jobs))
    with pool:
        futures = [pool.submit(_solve_job, k) for k in range(len(jobs))]
        pending = futures
        while pending:
            done, pending = wait(pending, timeout=PROGRESS_POLL_S, return_when=FIRST_EXCEPTION)
            while queue is not None and not queue.empty():
                report(*queue.get())
            failed = [f for f in done if f.exception() is not None]
            if failed:  # the first error, not the cancellation of the jobs queued behind it
                pool.shutdown(wait=False, cancel_futures=True)
                raise failed[0].exception()
        return [f.result() for f in futures]


def minimise_per_output(
    evaluate: EvaluateOne,
    x0: np.ndarray,
    *,
    workers: int,
    record_every: int,
    offset: np.ndarray | None = None,
    on_step: OnStep | None = None,
    on_progress: Callable[[int, np.ndarray], None] | None = None,
    only: np.ndarray | None = None,
    **lbfgs,
) -> BatchedResult:
    """As :func:`gpmpc.gp.lbfgs_batched.minimise_batched` (same rules, keyword arguments ``lbfgs`` and result), each
    problem run alone, ``workers`` of them at a time. ``on_step`` is replayed at the end (module docstring), with
    ``at=`` the time.perf_counter() the state of all problems was reached; ``on_progress(iteration, losses (P,))``
    while they run: the mean over the problems of the iteration each has reached (it grows whichever runs, and a
    problem that stopped counts with its last one) and each problem's latest loss."""
    x0 = np.array(x0, dtype=np.float64)
    P = x0.shape[0]
    offset = np.zeros(P) if offset is None else np.asarray(offset, dtype=np.float64)
    run = np.ones(P, dtype=bool) if only is None else np.asarray(only, dtype=bool)
    every = max(1, int(record_every))
    jobs = [(evaluate, p, x0[p : p + 1], bool(run[p]), every, {**lbfgs, "offset": offset[p : p + 1]}) for p in range(P)]
    report = None
    if on_progress is not None:
        with threadpool_limits(limits=1, user_api="blas"):  # as in the runs: the problems not started yet
            latest = np.array([evaluate(p, x0[p : p + 1])[0][0] for p in range(P)])
        reached, shown = np.zeros(P, dtype=np.int64), [0]

        def report(p: int, it: int, loss: float) -> None:
            latest[p], reached[p] = loss, it
            mean = int(reached.sum()) // P
            if mean > shown[0]:
                shown[0] = mean
                on_progress(mean, latest.copy())

    if _forked(int(workers), int(run.sum())):
        with threadpool_limits(limits=1, user_api="blas"):  # forked with one BLAS thread: no idle BLAS threads
            done = _run_forked(jobs, min(int(workers), P), report)  # spinning beside the workers
    else:
        done = [_solve(*job, report=report) for job in jobs]
    results, traces = [r for r, _ in done], [t for _, t in done]
    iterations = [r.iterations[0] for r in results]
    if on_step is not None:
        last = max(iterations)
        for it in sorted({*range(0, last + 1, every), last}):
            x, loss, aux, at = zip(*(t.at(it) for t in traces), strict=True)
            aux = None if aux[0] is None else np.stack(aux)
            on_step(it, np.stack(x), np.stack(loss), aux, it == last, max(at))
    return BatchedResult(
        x=np.concatenate([r.x for r in results]),
        loss=np.concatenate([r.loss for r in results]),
        iterations=iterations,
        reasons=[r.reasons[0] for r in results],
        evaluations=sum(r.evaluations for r in results),
    )
