"""A sweep interrupted by SIGTERM / SIGINT stops its workers before it exits (gpmpc/process_tree.py): no job of a
process-pool launcher goes on to replace outputs after the command said "earlier outputs are left intact"."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from gpmpc.process_tree import _alive, descendants
from tests.test_faults import gpmpc


def _wait(predicate, timeout: float, what: str) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if predicate():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}")


def _in_child(body: str) -> dict:
    """Run ``body`` in a fresh Python process (so that stop_descendants() touches only what that process started,
    not the test runner's own helpers) and return the JSON it prints last."""
    script = (
        "import json, signal, subprocess, sys, time\n"
        "from gpmpc.process_tree import _alive, descendants, stop_descendants\n"
        "def wait(pred, timeout):\n"
        "    t0 = time.monotonic()\n"
        "    while not pred() and time.monotonic() - t0 < timeout:\n"
        "        time.sleep(0.05)\n" + body
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_descendants_are_found_and_stopped_grandchildren_included():
    res = _in_child(
        "sleeper = \"import subprocess, sys, time; subprocess.Popen([sys.executable, '-c', 'import time; "
        "time.sleep(60)']); time.sleep(60)\"\n"
        "child = subprocess.Popen([sys.executable, '-c', sleeper])\n"
        "wait(lambda: len(descendants()) == 2, 30)\n"
        "tree = descendants()\n"
        "killed = stop_descendants(signal.SIGTERM, grace_s=10)\n"
        "child.wait(timeout=10)\n"
        "print(json.dumps({'tree': tree, 'first': tree[0] == child.pid, 'killed': killed,\n"
        "                  'alive': [p for p in tree if _alive(p)]}))\n"
    )
    assert len(res["tree"]) == 2 and res["first"]  # the child, then its own child: parents before children
    assert res["killed"] == [] and res["alive"] == []  # both ended on SIGTERM: none had to be killed


def test_a_descendant_that_ignores_the_signal_is_killed_after_the_grace():
    res = _in_child(
        "stubborn = 'import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print(flush=True); "
        "time.sleep(60)'\n"
        "child = subprocess.Popen([sys.executable, '-c', stubborn], stdout=subprocess.PIPE)\n"
        "child.stdout.readline()\n"
        "killed = stop_descendants(signal.SIGTERM, grace_s=0.5)\n"
        "print(json.dumps({'killed': killed == [child.pid], 'code': child.wait(timeout=10)}))\n"
    )
    assert res == {"killed": True, "code": -signal.SIGKILL}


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
    workers: list[int] = []
    try:
        temps = lambda: [p for p in folder.iterdir() if ".tmp" in p.name]  # noqa: E731
        _wait(lambda: len(temps()) == 2 or proc.poll() is not None, 240, "both jobs writing")
        assert proc.poll() is None, proc.stderr.read()
        workers += descendants(proc.pid)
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
        for pid in workers:  # only what this sweep started, never the test runner's own helpers
            if _alive(pid):
                os.kill(pid, signal.SIGKILL)
