"""`gpmpc tabulate`: results/tables.{md,csv} and figures, computed from the evaluation logs only."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from gpmpc import closed_loop as ch
from gpmpc.atomic import atomic_write_text
from gpmpc.errors import ConfigError
from gpmpc.logs.reader import LogData, read_log
from gpmpc.metrics import rmse_orientation_deg, rmse_prediction, rmse_rows, timing_stats
from gpmpc.stages import common, figures

COLUMNS = ["experiment", "controller", "source", "rmse_q", "rmse_p", "rmse_o_deg", "rmse_pred",
           "t_solver_mean_ms", "t_solver_median_ms", "t_solver_p99_ms", "t_prep_median_ms", "t_feedback_median_ms"]


def metrics_from_log(log: LogData) -> dict[str, float]:
    """Table 6.5 / 6.11 / 6.13 metrics of one run, from the log and the run's own logged robot/trajectory config.

    Joint-space runs (/reference has q, qd): RMSE_q (6.3), and RMSE_p of the planar arm's end effector. Task-space
    runs (/reference has p, quat): RMSE_p (6.7) and RMSE_o (6.8, Euler ZYX, deg) of the tool frame; RMSE_o is left
    empty when the run's task-space cost weights orientation with 0 (position-only references, Table D.4)."""
    run_cfg = OmegaConf.create(log.meta_json("run", "config"))
    robot = common.build_robot(run_cfg)
    q = log.vector(ch.T_MEASURED, "q")
    x = np.hstack([q, log.vector(ch.T_MEASURED, "qd")])
    out = {"rmse_q": np.nan, "rmse_p": np.nan, "rmse_o_deg": np.nan}
    if log.has_field(ch.T_REFERENCE, "p"):  # task space
        p, euler = common.logged_tool_pose(robot, log)
        rp, rquat = log.vector(ch.T_REFERENCE, "p"), log.vector(ch.T_REFERENCE, "quat")
        out["rmse_p"] = rmse_rows(p, rp)
        w = OmegaConf.select(run_cfg, "controller.mpc.task_space.pose_weight")
        if w is None or any(float(v) > 0 for v in list(w)[3:]):  # position-only tracking (D.1): no RMSE_o
            out["rmse_o_deg"] = rmse_orientation_deg(euler, common.quat_to_euler_deg(rquat))
    else:
        out["rmse_q"] = rmse_rows(q, log.vector(ch.T_REFERENCE, "q"))
        if common.trajectory_kind(run_cfg) == "planar":
            t = log.topic(ch.T_MEASURED)["t"].to_numpy()
            out["rmse_p"] = rmse_rows(robot.prior_model.forward_kinematics(q), common.task_reference(run_cfg, t))
    stats = log.topic(ch.T_SOLVER)
    tot = timing_stats(stats["t_total_ms"].to_numpy())
    return {
        **out,
        "rmse_pred": rmse_prediction(log.vector(ch.T_PRED, "x"), x),
        "t_solver_mean_ms": tot["mean"],
        "t_solver_median_ms": tot["median"],
        "t_solver_p99_ms": tot["p99"],
        "t_prep_median_ms": float(np.median(stats["t_prep_ms"])),
        "t_feedback_median_ms": float(np.median(stats["t_feedback_ms"])),
    }


def _fmt(v: Any) -> str:
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return ""
    return f"{v:.4g}" if abs(v) >= 1e-2 or v == 0 else f"{v:.3e}"


def to_markdown(df: pd.DataFrame) -> str:
    lines = ["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(_fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


def tabulation_plan(tcfg: DictConfig) -> dict[str, list[str]]:
    """experiment -> controllers from ``tabulate.experiments`` (a mapping, or a list with ``tabulate.controllers``)."""
    exps = tcfg.get("experiments")
    if isinstance(exps, DictConfig):
        plan = {str(e): [str(c) for c in cs] for e, cs in exps.items()}
    else:
        plan = {str(e): [str(c) for c in (tcfg.get("controllers") or [])] for e in (exps or [])}
    if not plan or not all(plan.values()):
        raise ConfigError("tabulate.experiments", "nothing to tabulate",
                          "map each experiment to its controllers, e.g. {planar2_test: [linear_mpc, gp_mpc]}")
    return plan


def run(cfg: DictConfig) -> dict[str, Any]:
    tcfg = cfg.tabulate
    plan = tabulation_plan(tcfg)
    rows, logs = [], {}
    emulated = {str(e) for e in (tcfg.get("emulated") or [])}
    for exp, controllers in plan.items():
        for ctrl in controllers:
            path = common.evaluation_log_path(cfg, exp, ctrl)
            log = read_log(path, producer=f"gpmpc evaluate experiment={exp} controller={ctrl}",
                           require_topics=(ch.T_MEASURED, ch.T_REFERENCE, ch.T_PRED, ch.T_SOLVER))
            logs[(exp, ctrl)] = log
            source = "gpmpc (emulated)" if exp in emulated else "gpmpc"
            rows.append({"experiment": exp, "controller": ctrl, "source": source, **metrics_from_log(log)})
    ours = pd.DataFrame(rows, columns=COLUMNS)
    ref_path = Path(str(tcfg.reference_table))
    ref = pd.read_csv(ref_path) if ref_path.exists() else pd.DataFrame(columns=COLUMNS)
    wanted = {(e, c) for e, cs in plan.items() for c in cs}
    ref = ref[[(e, c) in wanted for e, c in zip(ref["experiment"], ref["controller"], strict=True)]]
    table = pd.concat([ours, ref.reindex(columns=COLUMNS)], ignore_index=True)
    table = table.sort_values(["experiment", "controller", "source"], kind="stable", ignore_index=True)
    results = Path(cfg.paths.results_dir)
    atomic_write_text(results / "tables.csv", table.to_csv(index=False, float_format="%.6g"))
    header = ("# gpmpc results\n\nGenerated by `gpmpc tabulate` from the evaluation logs in "
              f"`{results}/<experiment>/<controller>.mcap`. Rows with source `thesis` are reference values from "
              "Brandt (2021), Tables 6.5, 6.11, 6.13, 6.21 and D.4 (simulation; acados + HPIPM on a Ryzen 9 3900X) "
              "and Tables D.2 and 6.15 (the real UR10e in the lab), not measured here. Rows with source "
              "`gpmpc (emulated)` are our simulated emulation of those lab tests (PyBullet robot behind a velocity "
              "interface with internal gravity compensation, gravity-free prior, unmodelled tool adapter). "
              "RMSE_q: eq. 6.3 [rad]; RMSE_p: end-effector position, eq. 6.7 [m]; RMSE_o: eq. 6.8, Euler ZYX [deg]; "
              "RMSE_pred: one-step (i = 1) state "
              "prediction vs next measured state; times: prepare + feedback wall time per RTI step [ms].\n\n")
    atomic_write_text(results / "tables.md", header + to_markdown(table) + "\n")
    fig_paths = figures.make_all(cfg, logs, results / "figures")
    common.progress(f"[tabulate] wrote {results / 'tables.md'}, {results / 'tables.csv'} and {len(fig_paths)} figures")
    return {"table": table, "figures": fig_paths}
