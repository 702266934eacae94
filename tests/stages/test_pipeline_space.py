"""A short space-manipulator chain (PyBullet, free base): collect -> train (SVGP) -> evaluate linear MPC, GP-MPC,
NMPC -> tabulate, joint and task space, with tiny settings."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gpmpc.logs.reader import read_log
from tests.conftest import chain_path, run_chain

TINY = [
    "experiment.duration=0.2",
    "experiment.collect_duration=0.4",
    "gp.num_inducing=5",
    "gp.iterations=15",
    "progress_every=0",
    "controller.mpc.codegen.enabled=false",
]


@pytest.fixture(scope="module")
def space_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("space")
    return tmp, run_chain(tmp, ("space_joint", "space_task"), TINY)


def test_tables_6_21_and_d4_rows_and_figures(space_dir):
    tmp, out = space_dir
    table = pd.read_csv(tmp / "results/tables.csv")
    ours = table[table.source == "gpmpc"].set_index(["experiment", "controller"])
    assert len(ours) == 6 and set(table[table.source == "thesis"].experiment) == {"space_joint", "space_task"}
    joint, task = ours.loc["space_joint"], ours.loc["space_task"]
    assert np.all(np.isfinite(joint[["rmse_q", "rmse_pred"]].to_numpy())) and joint.rmse_p.isna().all()
    assert np.all(np.isfinite(task[["rmse_p", "rmse_pred"]].to_numpy())) and task.rmse_q.isna().all()
    assert task.rmse_o_deg.isna().all()  # position-only tracking (orientation weight 0): no RMSE_o, as Table D.4
    names = {p.name for p in out["figures"]}
    assert {"base_motion_space_joint.png", "base_motion_space_task.png", "tool_path_space_task.png"} <= names


def test_runs_log_the_moving_base_and_the_task_reference_is_inertial(space_dir):
    tmp, _ = space_dir
    log = read_log(chain_path("eval", tmp, "space_task", TINY, "nmpc"))
    p, quat = log.vector("/base/state", "p"), log.vector("/base/state", "quat")
    assert p.shape == (log.vector("/state/measured", "q").shape[0], 3)
    np.testing.assert_allclose(p[0], [0.0, 0.0, 1.0], atol=1e-9)  # Table D.3: p0
    np.testing.assert_allclose(np.linalg.norm(quat, axis=1), 1.0, atol=1e-9)
    assert np.abs(log.vector("/base/state", "w")).max() > 0  # the base reacts to the arm
    ref = log.vector("/reference", "p")
    assert np.linalg.norm(ref[0] - [0.0, 0.0, 1.0]) > 0.5  # end effector, not base, in the inertial frame
    for ctrl in ("linear_mpc", "gp_mpc", "nmpc"):
        assert not read_log(chain_path("eval", tmp, "space_task", TINY, ctrl)).topic("/solver/stats")["failed"].any()
