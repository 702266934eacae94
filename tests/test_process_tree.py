"""A sweep interrupted by SIGTERM / SIGINT stops its workers before it exits (gpmpc/process_tree.py): no job of a
process-pool launcher goes on to replace outputs after the command said "earlier outputs are left intact"."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gpmpc.process_tree import _alive, descendants, stop_descendants
from tests.test_faults import gpmpc

_SPAWN_TREE = (
    "import subprocess, sys, time; subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(60)']); "
    "time.sleep(60)"
)


def _wait(predicate, timeout: float, what: str) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if predicate():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def test_descendants_are_found_and_stopped_grandchildren_included():
    child = subprocess.Popen([sys.executable, "-c", _SPAWN_TREE])
    try:
        _wait(lambda: len(descendants(child.pid)) == 1, 30, "the grandchild")
        tree = [child.pid, *descendants(child.pid)]
        assert set(tree) <= set(descendants()) and len(tree) == 2
        assert stop_descendants(signal.SIGTERM, grace_s=10) == []  # both end on SIGTERM: none had to be killed
        child.wait(timeout=10)
        assert not any(_alive(p) for p in tree)
    finally:
        child.kill()


def test_a_descendant_that_ignores_the_signal_is_killed_after_the_grace():
    stubborn = "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print(flush=True); time.sleep(60)"
    child = subprocess.Popen([sys.executable, "-c", stubborn], stdout=subprocess.PIPE)
    try:
        child.stdout.readline()  # its handler is set
        assert stop_descendants(signal.SIGTERM, grace_s=0.5) == [child.pid]
        assert child.wait(timeout=10) == -signal.SIGKILL
    finally:
        child.kill()


@pytest.mark.parametrize(
    "sig, code", [(signal.SIGTERM, 143), pytest.param(signal.SIGINT, 130, marks=pytest.mark.slow)]
)  # SIGTERM: what timeout, SLURM and systemd send; Ctrl-C with the slow tests (about a minute each)
def test_an_interrupted_joblib_sweep_stops_its_workers_and_leaves_earlier_outputs(tmp_path: Path, sig, code):
    folder = tmp_path / "data" / "planar2_train"
    folder.mkdir(parents=True)
    earlier = {v: folder / f"collect{v}.mcap" for v in ("_a", "_b")}
    for path in earlier.values():
        path.write_bytes(b"earlier result")
    proc = gpmpc(
        "collect",
        "-m",
        "experiment=planar2_train",
        "experiment.duration=600",
        "paths.variant=_a,_b",
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        f"hydra.sweep.dir={tmp_path / 'sweep'}",
        tmp=tmp_path,
        wait=False,
    )
    try:
        temps = lambda: [p for p in folder.iterdir() if ".tmp" in p.name]  # noqa: E731
        _wait(lambda: len(temps()) == 2 or proc.poll() is not None, 240, "both jobs writing")
        assert proc.poll() is None, proc.stderr.read()
        workers = descendants(proc.pid)
        assert workers
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=90)
        assert proc.returncode == code, err
        assert "earlier outputs are left intact" in err and "stopping the sweep's workers" in err
        assert not [p for p in workers if _alive(p)]  # no orphan goes on with its job
        time.sleep(1.0)
        assert all(p.read_bytes() == b"earlier result" for p in earlier.values())
        assert temps() == []
    finally:
        proc.kill()
        stop_descendants(signal.SIGKILL, grace_s=1)
