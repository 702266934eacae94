"""The garbage collector during a closed loop: off inside prepare()/feedback(), the young generations collected by
CPython's rule after each period, the caller's settings restored (gpmpc.loop_gc)."""

import gc
import weakref

import numpy as np
import pytest

from gpmpc.closed_loop import run_closed_loop
from gpmpc.loop_gc import DeferredCollection
from tests.test_closed_loop_velocity import NQ, FakeController

N = FakeController.horizon


@pytest.fixture
def collector_settings():
    """The test's changes to the collector undone afterwards."""
    enabled, threshold = gc.isenabled(), gc.get_threshold()
    yield
    gc.set_threshold(*threshold)
    (gc.enable if enabled else gc.disable)()


class Node:
    """A reference cycle (only the cyclic collector frees it)."""

    def __init__(self) -> None:
        self.me = self


class AllocatingController(FakeController):
    """Makes cyclic garbage in both timed phases, enough to cross generation 0's threshold several times a run;
    records whether the collector ran inside them and keeps weak references to its first cycles."""

    def __init__(self) -> None:
        super().__init__()
        self.inside, self.collected_inside, self.first = False, 0, []
        gc.callbacks.append(self._seen)

    def _seen(self, phase: str, info: dict) -> None:
        if phase == "start" and self.inside:
            self.collected_inside += 1

    def _garbage(self) -> None:
        for _ in range(300):
            node = Node()
            if len(self.first) < 5:
                self.first.append(weakref.ref(node))

    def prepare(self, ref):
        self.inside = True
        self._garbage()
        self.inside = False
        return 0.0

    def feedback(self, x0):
        self.inside = True
        self._garbage()
        res = super().feedback(x0)
        self.inside = False
        return res

    def close(self) -> None:
        gc.callbacks.remove(self._seen)


class Robot:
    """Torque-driven double integrator; reports how many of the first cycles were already freed at each step."""

    control_period = 0.01

    def __init__(self, ctrl: AllocatingController) -> None:
        self.ctrl, self.q, self.qd, self.freed = ctrl, np.zeros(NQ), np.zeros(NQ), []

    def reset(self, q0, qd0):
        self.q, self.qd = np.array(q0, float), np.array(qd0, float)

    def step(self, tau):
        self.qd = self.qd + 0.01 * np.asarray(tau)
        self.q = self.q + 0.01 * self.qd
        self.freed.append(sum(r() is None for r in self.ctrl.first))

    def measure(self):
        from gpmpc.sim.base import Measurement

        return Measurement(q=self.q.copy(), qd=self.qd.copy())

    @property
    def true_state(self):
        return np.concatenate([self.q, self.qd])


def _loop(ctrl, sim, steps: int) -> None:
    run_closed_loop(
        sim=sim,
        controller=ctrl,
        prior_inverse_dynamics=lambda q, qd, u: u,
        reference=np.zeros((steps + N + 1, 2 * NQ)),
        q0=np.zeros(NQ),
        qd0=np.zeros(NQ),
        steps=steps,
        writer=None,
    )


def test_no_collection_inside_the_timed_phases_and_cycles_freed_during_the_loop(collector_settings):
    gc.enable()
    gc.set_threshold(700, 10, 10)
    ctrl = AllocatingController()
    sim = Robot(ctrl)
    try:
        _loop(ctrl, sim, 40)  # 600 cycles a period: generation 0's threshold is crossed every period
    finally:
        ctrl.close()
    assert ctrl.collected_inside == 0
    assert sim.freed[-1] == len(ctrl.first), "the cycles of the first period were not collected during the loop"
    assert gc.isenabled()


def test_without_the_deferral_the_collector_runs_inside(collector_settings, monkeypatch):
    """The test above can fail: with the automatic collector left on, collections fall into the timed phases."""
    import gpmpc.closed_loop as loop

    class Noop(DeferredCollection):
        def __enter__(self):
            return self

        def tick(self) -> int:
            return -1

    monkeypatch.setattr(loop, "DeferredCollection", Noop)
    gc.enable()
    gc.set_threshold(700, 10, 10)
    ctrl = AllocatingController()
    try:
        _loop(ctrl, Robot(ctrl), 10)
    finally:
        ctrl.close()
    assert ctrl.collected_inside > 0


def test_tick_follows_cpythons_rule(collector_settings):
    """Generation 0 once its count passes its threshold; generation 1 once generation 0 was collected more often
    than generation 1's threshold since generation 1's last collection."""
    gc.enable()
    gc.set_threshold(100, 3, 10)
    keep = []
    with DeferredCollection() as collector:
        assert not gc.isenabled()
        gc.collect(1)  # the counts of generations 0 and 1 start from 0
        assert collector.tick() == -1  # nothing allocated yet
        seen = []
        for _ in range(6):
            keep.extend([[] for _ in range(300)])  # 300 new containers > 100: generation 0 due
            seen.append(collector.tick())
            assert collector.tick() == -1  # just collected
    assert seen == [0, 0, 0, 0, 1, 0]
    assert gc.isenabled()


def test_restores_on_error_and_leaves_a_disabled_collector_alone(collector_settings):
    gc.enable()
    with pytest.raises(RuntimeError), DeferredCollection():
        raise RuntimeError("boom")
    assert gc.isenabled()
    gc.disable()
    with DeferredCollection() as collector:
        keep = [[] for _ in range(5 * gc.get_threshold()[0])]
        assert collector.tick() == -1  # the caller runs without the collector: nothing collected
        assert keep
    assert not gc.isenabled()
