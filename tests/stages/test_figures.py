"""Figures of `gpmpc tabulate` from small hand-made logs: every kind is drawn, names its thesis figure, leaves out
untracked quantities, and results/README.md maps every file tabulate writes to its thesis table or figure."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from gpmpc import closed_loop as ch
from gpmpc.geometry.rotations import euler_zyx_to_quat
from gpmpc.logs.reader import read_log
from gpmpc.logs.writer import LogWriter
from gpmpc.stages import common, figures
from gpmpc.stages.figures_common import THESIS_FIGURES, thesis_figure
from gpmpc.stages.figures_tracking import _tracking_errors
from gpmpc.stages.initial_state import initial_state
from gpmpc.stages.train import T_TRAINING, flat_record
from tests.conftest import compose_cfg

T = 40  # steps of a hand-made run
README = Path(__file__).resolve().parents[2] / "results" / "README.md"
RUNS = {
    "planar2_train": ["linear_mpc", "gp_mpc"],
    "planar2_test": ["linear_mpc", "gp_mpc"],
    "ur10e_task": ["linear_mpc", "gp_mpc"],
    "space_task": ["linear_mpc", "gp_mpc"],
}


def _write_run(path: Path, cfg, rng: np.random.Generator) -> None:
    """An evaluation log with every channel the figures read; the joint angles sit near q0."""
    robot = common.build_robot(cfg)
    nq = robot.limits.nq
    q0, _ = initial_state(cfg, nq)
    ts = float(cfg.sim.control_period)
    t = np.arange(T + 1) * ts
    q = q0 + 1e-3 * np.cumsum(rng.normal(size=(T + 1, nq)), axis=0)
    qd = np.gradient(q, ts, axis=0)
    task = common.trajectory_kind(cfg) == "trefoil3d" or cfg.controller.mpc.get("task_space") is not None
    floating = bool(getattr(getattr(robot, "kinematics", None), "base_params", 0))
    with LogWriter(path, metadata=common.run_metadata(cfg, "evaluate")) as w:
        for k in range(T + 1):
            w.write(ch.T_MEASURED, t[k], {"k": k, "q": q[k], "qd": qd[k]})
            base = np.r_[0.01 * k * ts, 0.0, 0.0, euler_zyx_to_quat(np.array([0.0, 0.0, 0.01 * k]))]
            if task:
                p, quat = (
                    robot.kinematics.forward_kinematics(q[k], base)
                    if floating
                    else robot.kinematics.forward_kinematics(q[k])
                )
                ref = {"p": np.asarray(p) + 1e-3, "quat": np.asarray(quat)}
            else:
                ref = {"q": q[k] + 1e-3, "qd": qd[k]}
            w.write(ch.T_REFERENCE, t[k], ref)
            if floating:
                w.write(ch.T_BASE, t[k], {"p": base[:3], "quat": base[3:], "v": [0.01, 0.0, 0.0], "w": [0, 0, 0.01]})
            if k < T:
                w.write(ch.T_U, t[k], {"u": rng.normal(size=nq)})
                w.write(ch.T_PRED, t[k], {"x": np.r_[q[k + 1], qd[k + 1]]})
                w.write(
                    ch.T_SOLVER,
                    t[k],
                    {
                        "t_prep_ms": 0.2 + 0.01 * k,
                        "t_feedback_ms": 0.5,
                        "t_total_ms": 0.7 + 0.01 * k,
                        "qp_iter": 2,
                        "status": "solved",
                        "failed": False,
                    },
                )
                if cfg.controller.name == "gp_mpc":
                    w.write(ch.T_GP, t[k], {"mean": rng.normal(size=nq), "var": np.full(nq, 0.01)})


def _write_training_log(path: Path, cfg, P: int = 2, D: int = 6, K: int = 5) -> None:
    with LogWriter(path, metadata=common.run_metadata(cfg, "train")) as w:
        for k in range(K):
            rec = {
                "iteration": float(10 * k),
                "objective": -100.0 + k,
                "objective_per_output": [-50.0 + k] * P,
                "rmse": [0.1 / (k + 1)] * P,
                "noise_var": [1e-3 * (k + 1)] * P,
                "signal_var": [0.5 + k] * P,
                "lengthscales": [[1.0 + k + d for d in range(D)] for _ in range(P)],
                "wall_s": 0.1 * k,
            }
            w.write(T_TRAINING, 1e-3 * rec["iteration"], flat_record(rec))


@pytest.fixture(scope="module")
def drawn(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("figures")
    rng = np.random.default_rng(0)
    logs = {}
    for exp, controllers in RUNS.items():
        for ctrl in controllers:
            cfg = compose_cfg([f"experiment={exp}", f"controller={ctrl}"], tmp)
            path = common.evaluation_log_path(cfg)
            _write_run(path, cfg, rng)
            logs[(exp, ctrl)] = read_log(path)
    train_cfg = compose_cfg(["experiment=planar2_train", "gp=vfe"], tmp)
    train_log = common.gp_training_log_path(train_cfg)
    _write_training_log(train_log, train_cfg)
    thesis = pd.read_csv(Path(__file__).resolve().parents[2] / "data" / "reference" / "thesis_tables.csv")
    # planar2_test uses planar2_train's GP: one training log, drawn once
    paths = figures.make_all(logs, {"planar2_train": train_log, "planar2_test": train_log}, tmp / "figures", thesis)
    return tmp, logs, paths


def test_every_kind_is_drawn_once_per_experiment(drawn):
    _, _, paths = drawn
    names = [p.name for p in paths]
    assert len(names) == len(set(names)) and all(p.exists() for p in paths)
    expected = {f"{kind}_{exp}.png" for exp in RUNS for kind in ("tracking_error", "solver_time")}
    expected |= {
        "ee_path_planar2_train.png",
        "ee_path_planar2_test.png",
        "gp_test_posterior_planar2_test.png",
        "gp_training_planar2_train.png",
        "gp_hyperparameters_planar2_train.png",
        "base_motion_space_task.png",
        "tool_path_space_task.png",
    }
    expected |= {f"gp_disturbance_{exp}.png" for exp in RUNS}
    assert set(names) == expected


def test_untracked_orientation_is_not_plotted(drawn):
    _, logs, _ = drawn
    _, names, rmses = _tracking_errors(logs[("space_task", "gp_mpc")])  # position-only references (Table D.4)
    assert len(names) == 3 and [m for m, *_ in rmses] == ["rmse_p"]
    _, names, rmses = _tracking_errors(logs[("ur10e_task", "gp_mpc")])  # pose tracking (Table 6.13)
    assert len(names) == 6 and [m for m, *_ in rmses] == ["rmse_p", "rmse_o_deg"]
    assert all(re.search(r"\[(rad|mm|deg)\]$", n) for n in names)


def test_titles_name_the_thesis_figure():
    assert (
        thesis_figure("tracking_error", "ur10e_task", ["linear_mpc", "nmpc"])
        == "cf. thesis Fig. 6.39 (linear_mpc), 6.42 (nmpc)"
    )
    assert thesis_figure("gp_training", "planar2_train") == "cf. thesis Fig. 6.11"
    assert "6.18" in thesis_figure("solver_time", "space_task")  # no such thesis figure there: the kind's one


def _readme_patterns() -> list[re.Pattern]:
    """The files results/README.md maps (backticked names under figures/ and the tables), as regexes."""
    text = README.read_text()
    names = re.findall(r"`((?:figures/)?[\w<>.{},-]+\.(?:png|md|csv))`", text)
    out = []
    for name in names:
        rx = re.escape(name).replace(re.escape("<experiment>"), r"[A-Za-z0-9_]+")
        rx = re.sub(r"\\<[a-z_]+\\>", r"[A-Za-z0-9_]+", rx)
        out.append(re.compile(rx + "$"))
    return out


def test_results_readme_maps_every_file_tabulate_writes(drawn):
    _, _, paths = drawn
    patterns = _readme_patterns()
    written = [f"figures/{p.name}" for p in paths] + ["tables.md", "tables.csv"]
    unmapped = [w for w in written if not any(rx.match(w) for rx in patterns)]
    assert not unmapped, f"add these to results/README.md with their thesis figure: {unmapped}"
    for kind in THESIS_FIGURES:  # and every kind the catalogue knows
        assert any(rx.match(f"figures/{kind}_planar2_train.png") for rx in patterns), kind
