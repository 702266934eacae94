"""A short UR10e chain (PyBullet): collect -> train (VFE) -> evaluate linear MPC, GP-MPC, NMPC -> tabulate, joint and
task space, with tiny settings."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from gpmpc.logs.reader import read_log
from tests.conftest import chain_path, run_chain

TINY = [
    "experiment.duration=0.2",
    "experiment.collect_duration=0.5",
    "gp.num_inducing=5",
    "gp.iterations=15",
    "progress_every=0",
    "controller.mpc.codegen.enabled=false",
]  # no gcc in tests: the VM runs the few steps


@pytest.fixture(scope="module")
def ur10e_dir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ur10e")
    return tmp, run_chain(tmp, ("ur10e_joint", "ur10e_task"), TINY)


def test_collect_uses_the_collect_duration(ur10e_dir):
    tmp, _ = ur10e_dir
    log = read_log(chain_path("collect", tmp, "ur10e_task", TINY))
    assert len(log.topic("/control/u")) == round(0.5 / 0.015)
    assert len(read_log(chain_path("eval", tmp, "ur10e_task", TINY, "nmpc")).topic("/control/u")) == round(0.2 / 0.015)


def test_tables_6_11_and_6_13_rows(ur10e_dir):
    tmp, out = ur10e_dir
    table = pd.read_csv(tmp / "results/tables.csv")
    ours = table[table.source == "gpmpc"].set_index(["experiment", "controller"])
    assert len(ours) == 6 and set(table[table.source == "thesis"].experiment) == {"ur10e_joint", "ur10e_task"}
    joint, task = ours.loc["ur10e_joint"], ours.loc["ur10e_task"]
    assert np.all(np.isfinite(joint[["rmse_q", "rmse_pred"]].to_numpy())) and joint.rmse_p.isna().all()
    assert np.all(np.isfinite(task[["rmse_p", "rmse_o_deg", "rmse_pred"]].to_numpy())) and task.rmse_q.isna().all()
    assert task.rmse_o_deg.max() < 30.0  # blended from the initial pose: small errors over 0.2 s
    assert {p.name for p in out["figures"]} >= {"tracking_error_ur10e_task.png", "gp_disturbance_ur10e_joint.png"}


def test_task_space_run_logs_pose_references(ur10e_dir):
    tmp, _ = ur10e_dir
    log = read_log(chain_path("eval", tmp, "ur10e_task", TINY, "gp_mpc"))
    quat = log.vector("/reference", "quat")
    assert log.vector("/reference", "p").shape[1] == 3 and np.allclose(np.linalg.norm(quat, axis=1), 1.0)
    assert not log.topic("/solver/stats")["failed"].any()
