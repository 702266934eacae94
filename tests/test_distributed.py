"""Sweeps on the real engines (`make test-distributed`): a local Ray cluster started and stopped here on 127.0.0.1,
and submitit's local executor; each sweep aggregates to the same table as Hydra's basic launcher."""

from __future__ import annotations

import os
import secrets
import shutil
import socket
import subprocess
import sys
import tempfile
from pathlib import Path

import pandas as pd
import pytest

pytestmark = pytest.mark.distributed
ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
# collect and train once; the sweep varies what only the evaluation uses
BASE = [
    "experiment=planar2_train",
    "experiment.duration=0.3",
    "gp.iterations=20",
    "gp.log_every=10",
    "progress_every=0",
]
SWEEP = ["controller=linear_mpc,gp_mpc", "tuning.epsilon=0.0456,0.2", "controller.mpc.codegen.enabled=false"]
COMPARED = ["controller", "tuning.epsilon", "rmse_q", "rmse_p", "rmse_pred", "qp_failure_share"]


def gpmpc(*args: str, tmp: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    cmd = [
        sys.executable,
        "-m",
        "gpmpc.cli",
        *args,
        f"paths.data_dir={tmp / 'data'}",
        f"paths.results_dir={tmp / 'results'}",
    ]
    out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=900, env={**os.environ, **(env or {})})
    assert out.returncode == 0, out.stderr[-3000:]
    return out


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("dist")
    gpmpc("collect", *BASE, tmp=tmp)
    gpmpc("train", *BASE, tmp=tmp)
    return tmp


def sweep_table(tmp: Path, name: str, *launcher: str, env: dict | None = None) -> pd.DataFrame:
    sweep = tmp / "results" / "multirun" / name
    gpmpc("evaluate", "-m", *BASE, *SWEEP, *launcher, f"hydra.sweep.dir={sweep}", tmp=tmp, env=env)
    gpmpc("aggregate", f"aggregate.sweep={sweep}", f"aggregate.out={tmp / 'agg' / name}", tmp=tmp)
    failed = pd.read_csv(tmp / "agg" / name / "failed.csv")
    assert failed.empty, failed
    runs = pd.read_csv(tmp / "agg" / name / "runs.csv")
    assert len(runs) == 4 and set(runs["status"]) == {"COMPLETED"}
    return runs[COMPARED].sort_values(["controller", "tuning.epsilon"], ignore_index=True)


@pytest.fixture(scope="module")
def basic(trained) -> pd.DataFrame:
    return sweep_table(trained, "basic")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def ray_cluster():
    ray = shutil.which("ray", path=str(BIN))
    if ray is None:
        pytest.skip("the ray extra is not installed (pip install -e '.[ray]')")
    port = _free_port()
    env = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32), "RAY_USAGE_STATS_ENABLED": "0"}
    full = {**os.environ, **env}
    temp = tempfile.mkdtemp(prefix="ray", dir="/tmp")  # short: Ray's socket paths must stay under 108 bytes
    start = [
        ray,
        "start",
        "--head",
        "--node-ip-address=127.0.0.1",
        f"--port={port}",
        "--num-cpus=2",
        "--include-dashboard=false",
        "--disable-usage-stats",
        f"--temp-dir={temp}",
    ]
    out = subprocess.run(start, capture_output=True, text=True, timeout=180, env=full)
    assert out.returncode == 0, out.stderr[-2000:]
    try:
        yield f"127.0.0.1:{port}", env
    finally:
        subprocess.run([ray, "stop", "--force"], capture_output=True, timeout=120, env=full)
        shutil.rmtree(temp, ignore_errors=True)


def test_a_sweep_on_a_local_ray_cluster_aggregates_to_the_basic_launchers_table(trained, basic, ray_cluster):
    address, env = ray_cluster
    table = sweep_table(
        trained, "ray", "hydra/launcher=ray_cluster", f"hydra.launcher.ray.init.address={address}", env=env
    )
    pd.testing.assert_frame_equal(table, basic)


def test_a_sweep_through_submitit_aggregates_to_the_basic_launchers_table(trained, basic):
    pytest.importorskip("hydra_plugins.hydra_submitit_launcher")
    table = sweep_table(trained, "submitit", "hydra/launcher=submitit_local")
    pd.testing.assert_frame_equal(table, basic)


def test_a_sweep_on_joblib_aggregates_to_the_basic_launchers_table(trained, basic):
    table = sweep_table(trained, "joblib", "hydra/launcher=joblib", "hydra.launcher.n_jobs=2")
    pd.testing.assert_frame_equal(table, basic)
