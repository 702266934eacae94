"""The per-problem L-BFGS driver (gpmpc/gp/lbfgs_per_output.py): each problem as if alone, the same result for
any worker count, the batched run's on_step replayed, errors from the workers intact."""

from __future__ import annotations

import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from gpmpc.errors import NumericalError
from gpmpc.gp.lbfgs_batched import minimise_batched
from gpmpc.gp.lbfgs_per_output import minimise_per_output

SCALES = np.array([1.0, 30.0, 0.01])
X0 = np.array([[-1.2, 1.0], [0.5, -0.5], [2.0, 2.0]])
RULES = dict(iterations=400, tolerance=1e-12, tolerance_window=3, history_size=5)


@dataclass(frozen=True)
class Rosenbrock:
    """l_p(x) = s_p ((1 - x0)^2 + 100 (x1 - x0^2)^2) of problem p (picklable: it goes to the workers); aux = x.
    ``fail``: the problem whose evaluation raises."""

    scales: np.ndarray
    fail: int = -1

    def __call__(self, p: int, x: np.ndarray):
        if p == self.fail:
            raise NumericalError("problem", f"{p} fails", "none")
        s, a, b = self.scales[p], x[:, 0], x[:, 1]
        loss = s * ((1 - a) ** 2 + 100 * (b - a * a) ** 2)
        grad = np.stack([s * (-2 * (1 - a) - 400 * a * (b - a * a)), s * 200 * (b - a * a)], -1)
        return loss, grad, x.copy()


@pytest.mark.parametrize("workers", [1, 2, 3])
def test_each_problem_runs_as_if_alone_for_any_worker_count(workers):
    res = minimise_per_output(Rosenbrock(SCALES), X0, workers=workers, record_every=1, **RULES)
    for p in range(3):
        alone = minimise_batched(lambda rows, x, p=p: Rosenbrock(SCALES)(p, x), X0[[p]], **RULES)
        np.testing.assert_array_equal(res.x[p], alone.x[0])
        assert res.iterations[p] == alone.iterations[0] and res.reasons[p] == alone.reasons[0]
    np.testing.assert_allclose(res.x, np.ones((3, 2)), rtol=0, atol=1e-4)
    assert len(set(res.iterations)) > 1


@pytest.mark.parametrize("every", [1, 7])
def test_on_step_is_replayed_in_iteration_order_with_every_problems_state(every):
    seen = []
    res = minimise_per_output(
        Rosenbrock(SCALES),
        X0,
        workers=2,
        record_every=every,
        on_step=lambda it, x, loss, aux, last, at: seen.append((it, x.copy(), loss.copy(), aux.copy(), last, at)),
        **RULES,
    )
    last = max(res.iterations)
    assert [s[0] for s in seen] == sorted({*range(0, last + 1, every), last})
    assert seen[-1][4] and not any(s[4] for s in seen[:-1])
    np.testing.assert_array_equal(seen[0][1], X0)
    np.testing.assert_array_equal(seen[-1][1], res.x)  # each problem at its end point, stopped or not
    assert all(a <= b for a, b in zip([s[5] for s in seen], [s[5] for s in seen][1:], strict=False))
    for it, x, _, aux, _, _ in seen:
        np.testing.assert_array_equal(aux, x)
        for p in range(3):
            if it >= res.iterations[p]:  # stopped: its final state
                np.testing.assert_array_equal(x[p], res.x[p])
    losses = np.stack([s[2] for s in seen])
    assert bool((losses[1:] <= losses[:-1]).all())


def test_problems_left_out_keep_their_start_and_report_their_value():
    only = np.array([True, False, True])
    res = minimise_per_output(Rosenbrock(SCALES), X0, workers=2, record_every=1, only=only, **RULES)
    np.testing.assert_array_equal(res.x[1], X0[1])
    assert res.iterations[1] == 0 and res.reasons[1] == "not run"
    np.testing.assert_array_equal(res.loss[1], Rosenbrock(SCALES)(1, X0[[1]])[0][0])
    assert res.iterations[0] > 0 and res.iterations[2] > 0


@pytest.mark.parametrize("workers", [1, 2])
@pytest.mark.parametrize("fail", [0, 1, 2])
def test_an_error_in_a_worker_arrives_whole(workers, fail):
    with pytest.raises(NumericalError, match=f"{fail} fails") as info:
        minimise_per_output(Rosenbrock(SCALES, fail=fail), X0, workers=workers, record_every=1, **RULES)
    assert info.value.what == "problem" and info.value.fix == "none"


WORKER_SCRIPT = """
import time, numpy as np
from gpmpc.gp.lbfgs_per_output import minimise_per_output

class Slow:
    def __call__(self, p, x):
        time.sleep(0.05)
        return (x * x).sum(-1), 2 * x, None

minimise_per_output(Slow(), np.ones((2, 3)), workers=2, record_every=1, iterations=10**6, tolerance=0.0)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="forked workers are Linux-only")
def test_killing_the_parent_leaves_no_worker_behind():
    parent = subprocess.Popen([sys.executable, "-c", WORKER_SCRIPT])
    try:
        deadline = time.monotonic() + 60
        while len(children := _children(parent.pid)) < 2:
            assert parent.poll() is None and time.monotonic() < deadline, "the workers did not start"
            time.sleep(0.1)
    finally:
        parent.kill()
        parent.wait()
    deadline = time.monotonic() + 10
    while any(_alive(pid) for pid in children) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not any(_alive(pid) for pid in children)


def _children(pid: int) -> list[int]:
    path = Path(f"/proc/{pid}/task/{pid}/children")
    return [int(c) for c in path.read_text().split()] if path.exists() else []


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state != "Z"  # a zombie has ended (its parent, init here, reaps it)


@pytest.mark.parametrize("workers", [1, 2])
def test_progress_while_running_is_the_mean_iteration(workers):
    seen = []
    res = minimise_per_output(
        Rosenbrock(SCALES),
        X0,
        workers=workers,
        record_every=5,
        on_progress=lambda it, losses: seen.append((it, losses)),
        **RULES,
    )
    its = [s[0] for s in seen]
    assert its == sorted(set(its)) and its[0] > 0  # increasing, once per new value
    assert its[-1] == sum(res.iterations) // 3  # each problem's last iteration is recorded, so the end is exact
    assert all(s[1].shape == (3,) and np.isfinite(s[1]).all() for s in seen)
    if workers == 1:  # in order: the last report is the end of the last problem, all others long done
        np.testing.assert_array_equal(seen[-1][1], res.loss)


@dataclass(frozen=True)
class OneBlasThread(Rosenbrock):
    """Rosenbrock that raises unless every BLAS library runs on one thread where it is evaluated."""

    def __call__(self, p: int, x: np.ndarray):
        from threadpoolctl import threadpool_info

        threads = {lib["internal_api"]: lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}
        if any(n != 1 for n in threads.values()):
            raise NumericalError("problem", f"BLAS threads {threads}", "hold the BLAS at one thread")
        return super().__call__(p, x)


@pytest.mark.parametrize("workers", [1, 2])
def test_every_run_has_one_blas_thread(workers):
    rules = {**RULES, "iterations": 5}
    res = minimise_per_output(OneBlasThread(SCALES), X0, workers=workers, record_every=1, **rules)
    assert res.iterations == [5, 5, 5]
