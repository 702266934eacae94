"""`gpmpc tabulate`: results/tables.{md,csv} and figures, computed from the evaluation logs only."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from gpmpc import closed_loop as ch
from gpmpc.atomic import atomic_write_text
from gpmpc.errors import ConfigError, LogError
from gpmpc.logs.reader import LogData, lookup, read_log
from gpmpc.metrics import rmse_orientation_deg, rmse_prediction, rmse_tracking, timing_stats
from gpmpc.resources import known_choice, known_experiment, shipped_path
from gpmpc.stages import common, figures, report
from gpmpc.stages.run_log_checks import check_evaluation_stage, check_run_log_layout, remake_fix
from gpmpc.stages.variants import expected_config, recorded_config_diff

COLUMNS = [
    "experiment",
    "controller",
    "source",
    "rmse_q",
    "rmse_p",
    "rmse_o_deg",
    "rmse_pred",
    "t_solver_mean_ms",
    "t_solver_median_ms",
    "t_solver_p99_ms",
    "t_prep_median_ms",
    "t_feedback_median_ms",
]


def metrics_from_log(log: LogData) -> dict[str, float]:
    """Table 6.5 / 6.11 / 6.13 metrics of one run, from the log and the run's own logged robot/trajectory config.

    Joint-space runs (/reference has q, qd): RMSE_q (6.3), and RMSE_p of the planar arm's end effector. Task-space
    runs (/reference has p, quat): RMSE_p (6.7) and RMSE_o (6.8, Euler ZYX, deg) of the tool frame; RMSE_o is left
    empty when the run's task-space cost weights orientation with 0 (position-only references, Table D.4).
    LogError (the log named) for a log off the layout of :func:`check_run_log_layout` (for the robot its config
    names) and for a logged config the metrics cannot be computed from."""
    run_cfg = OmegaConf.create(log.meta_json("run", "config"))
    try:
        robot = common.build_robot(run_cfg)
        check_run_log_layout(log, robot.limits.nq)
        return {**_tracking_metrics(log, run_cfg, robot), **_solver_metrics(log)}
    except (ConfigError, OmegaConfBaseException) as err:  # the config the log records, not this run's
        raise LogError(
            log.path,
            f"cannot compute its metrics from the run config it records (metadata 'run.config'): "
            f"{str(err).splitlines()[0]}",
            remake_fix(log, "evaluate"),
        ) from err


def _tracking_metrics(log: LogData, run_cfg: DictConfig, robot: Any) -> dict[str, float]:
    q = log.vector(ch.T_MEASURED, "q")
    x = np.hstack([q, log.vector(ch.T_MEASURED, "qd")])
    out = {"rmse_q": np.nan, "rmse_p": np.nan, "rmse_o_deg": np.nan}
    if log.has_field(ch.T_REFERENCE, "p"):  # task space
        p, euler = common.logged_tool_pose(robot, log)
        rp, rquat = log.vector(ch.T_REFERENCE, "p"), log.vector(ch.T_REFERENCE, "quat")
        out["rmse_p"] = rmse_tracking(p, rp)
        w = OmegaConf.select(run_cfg, "controller.mpc.task_space.pose_weight")
        if w is None or any(float(v) > 0 for v in list(w)[3:]):  # position-only tracking (D.1): no RMSE_o
            out["rmse_o_deg"] = rmse_orientation_deg(euler, common.quat_to_euler_deg(rquat))
    else:
        out["rmse_q"] = rmse_tracking(q, log.vector(ch.T_REFERENCE, "q"))
        if common.trajectory_kind(run_cfg) == "planar":
            t = log.topic(ch.T_MEASURED)["t"].to_numpy()
            out["rmse_p"] = rmse_tracking(robot.prior_model.forward_kinematics(q), common.task_reference(run_cfg, t))
    return {**out, "rmse_pred": rmse_prediction(log.vector(ch.T_PRED, "x"), x)}


def _solver_metrics(log: LogData) -> dict[str, float]:
    tot = timing_stats(log.scalar(ch.T_SOLVER, "t_total_ms"))
    return {
        "t_solver_mean_ms": tot["mean"],
        "t_solver_median_ms": tot["median"],
        "t_solver_p99_ms": tot["p99"],
        "t_prep_median_ms": float(np.median(log.scalar(ch.T_SOLVER, "t_prep_ms"))),
        "t_feedback_median_ms": float(np.median(log.scalar(ch.T_SOLVER, "t_feedback_ms"))),
    }


#: columns a reference table must have; the metric columns it has must be numbers (empty = not reported)
REFERENCE_KEYS = ("experiment", "controller", "source")


def reference_rows(setting: Any) -> pd.DataFrame:
    """The thesis' rows of ``tabulate.reference_table`` (a CSV; relative to the checkout, or the working directory
    where it is there): ConfigError naming the setting for a missing, unreadable or malformed file; null = none."""
    field = "tabulate.reference_table"
    if setting is None:
        return pd.DataFrame(columns=COLUMNS)
    path = Path(str(setting))
    if not path.is_absolute() and not path.exists():
        path = shipped_path(path)
    fix = f"point {field} at the thesis table (data/reference/thesis_tables.csv) or set {field}=null to leave it out"
    if not path.is_file():
        raise ConfigError(field, f"no file at {path}", fix)
    try:
        ref = pd.read_csv(path)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise ConfigError(field, f"{path} is no readable CSV table: {str(err).splitlines()[0]}", fix) from None
    missing = [c for c in REFERENCE_KEYS if c not in ref.columns]
    if missing:
        raise ConfigError(field, f"{path} has no column(s) {missing} (it has {list(ref.columns)})", fix)
    for col in (c for c in COLUMNS if c in ref.columns and c not in REFERENCE_KEYS):
        values = pd.to_numeric(ref[col], errors="coerce")
        bad = ref[col].notna() & values.isna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise ConfigError(field, f"{path}: column '{col}' on line {row + 2} holds {ref[col].iloc[row]!r}", fix)
        ref[col] = values
    return ref


def tabulation_plan(tcfg: DictConfig) -> dict[str, list[str]]:
    """experiment -> controllers from ``tabulate.experiments`` (a mapping, or a list with ``tabulate.controllers``)."""
    exps = tcfg.get("experiments")
    if isinstance(exps, DictConfig):
        plan = {str(e): [str(c) for c in cs] for e, cs in exps.items()}
    else:
        plan = {str(e): [str(c) for c in (tcfg.get("controllers") or [])] for e in (exps or [])}
    if not plan or not all(plan.values()):
        raise ConfigError(
            "tabulate.experiments",
            "nothing to tabulate",
            "map each experiment to its controllers, e.g. {planar2_test: [linear_mpc, gp_mpc]}",
        )
    for exp, controllers in plan.items():
        known_experiment(exp, "tabulate.experiments")
        for ctrl in controllers:
            known_choice("controller", ctrl, f"tabulate.experiments.{exp}")
    return plan


def qp_failure_share(log: LogData) -> float:
    """Share of the run's steps whose QP failed (the step kept the shifted previous plan)."""
    failed = log.scalar(ch.T_SOLVER, "failed", "boolean")
    return float(np.mean(failed)) if failed.size else float("nan")


def gather_logs(cfg: DictConfig, plan: dict[str, list[str]]) -> tuple[dict, dict, list[dict[str, Any]]]:
    """Read every planned evaluation log at the path its expected config keys (:func:`~gpmpc.stages.variants.
    expected_config`: the experiment's defaults plus this run's content overrides) and check that the config it
    recorded is that one. Returns (logs, recorded configs, mismatches); a mismatch is a ConfigError unless
    ``tabulate.allow_config_mismatch`` (then the row is flagged)."""
    allow = bool(cfg.tabulate.get("allow_config_mismatch", False))
    logs, configs, mismatches = {}, {}, []
    for exp, controllers in plan.items():
        for ctrl in controllers:
            expected = expected_config(cfg, exp, ctrl)
            path = common.evaluation_log_path(expected)
            log = read_log(
                path,
                producer=f"gpmpc evaluate experiment={exp} controller={ctrl}",
                require_topics=(ch.T_MEASURED, ch.T_REFERENCE, ch.T_PRED, ch.T_SOLVER),
            )
            check_evaluation_stage(log)
            recorded = log.meta_json("run", "config")
            diff = recorded_config_diff(recorded, expected)
            if diff:
                shown = ", ".join(f"{k}: logged {v!r}" for k, v in list(diff.items())[:5])
                if not allow:
                    raise ConfigError(
                        "tabulate",
                        f"{path} was written with another config than {exp}/{ctrl} has "
                        f"now ({shown}{' ...' if len(diff) > 5 else ''})",
                        f"re-run `gpmpc evaluate experiment={exp} controller={ctrl}` with the overrides "
                        "given to tabulate, or tabulate.allow_config_mismatch=true to flag the row",
                    )
                mismatches.append({"experiment": exp, "controller": ctrl, "fields": sorted(diff)})
            logs[(exp, ctrl)] = log
            configs[(exp, ctrl)] = recorded
    return logs, configs, mismatches


HEADER = (
    "# gpmpc results\n\nGenerated by `gpmpc tabulate` from the evaluation logs in "
    "`{results}/<experiment>/<controller>.mcap`, grouped per thesis table. Rows with source `thesis` are "
    "reference values from Brandt (2021), Tables 6.5, 6.11, 6.13, 6.21 and D.4 (simulation; acados + HPIPM on "
    "a Ryzen 9 3900X) and Tables D.2 and 6.15 (the real UR10e in the lab), not measured here. Rows with source "
    "`gpmpc (emulated)` are our simulated emulation of those lab tests (PyBullet robot behind a velocity "
    "interface with internal gravity compensation, gravity-free prior, unmodelled tool adapter; "
    "conf/sim/pybullet_velocity.yaml). RMSE_q: eq. 6.3 [rad]; RMSE_p: end-effector position, eq. 6.7 [m]; "
    "RMSE_o: eq. 6.8, Euler ZYX [deg]; RMSE_pred: one-step (i = 1) state prediction vs next measured state; "
    "times: prepare + feedback wall time per RTI step [ms]; `*_ratio`: ours / thesis; qp_failure_share: "
    "share of steps whose QP failed (the shifted plan was applied). Costs follow each tuning's "
    "`cost_convention` (the thesis experiments: acados, stage terms x t_s, terminal x 1).\n"
)


def run(cfg: DictConfig) -> dict[str, Any]:
    tcfg = cfg.tabulate
    plan = tabulation_plan(tcfg)
    logs, configs, mismatches = gather_logs(cfg, plan)
    emulated = {known_experiment(e, "tabulate.emulated") for e in (tcfg.get("emulated") or [])}
    flagged = {(m["experiment"], m["controller"]) for m in mismatches}
    rows = []
    for (exp, ctrl), log in logs.items():
        source = "gpmpc (emulated)" if exp in emulated else "gpmpc"
        if (exp, ctrl) in flagged:
            source += " (config differs)"
        rows.append(
            {
                "experiment": exp,
                "controller": ctrl,
                "source": source,
                **metrics_from_log(log),
                "qp_failure_share": qp_failure_share(log),
            }
        )
    ours = pd.DataFrame(rows, columns=[*COLUMNS, "qp_failure_share"])
    ref = reference_rows(tcfg.get("reference_table"))
    wanted = {(e, c) for e, cs in plan.items() for c in cs}
    ref = ref[[(e, c) in wanted for e, c in zip(ref["experiment"], ref["controller"], strict=True)]]
    table = pd.concat([ours, ref.reindex(columns=COLUMNS)], ignore_index=True)
    table = table.sort_values(["experiment", "controller", "source"], kind="stable", ignore_index=True)
    table = report.with_ratios(table)
    extra = ["qp_failure_share", *(col for col, _ in report.RATIOS.values())]
    table = table[[*COLUMNS, *extra]]
    results = Path(cfg.paths.results_dir)
    atomic_write_text(results / "tables.csv", table.to_csv(index=False, float_format="%.6g"))
    commits = sorted({str(log.metadata.get("run", {}).get("git_commit", "unknown")) for log in logs.values()})
    per_exp = {exp: configs[(exp, cs[0])] for exp, cs in plan.items()}
    header = HEADER.format(results=results) + _provenance(len(logs), commits)
    shown = [*COLUMNS[:7], "t_solver_mean_ms", "t_solver_median_ms", "t_solver_p99_ms", *extra]
    md = report.render(table, report.table_groups(tcfg, list(plan)), report.collect_deviations(per_exp), header, shown)
    atomic_write_text(results / "tables.md", md)
    train_logs = {exp: _training_log(cfg, exp, configs[(exp, "gp_mpc")]) for exp, cs in plan.items() if "gp_mpc" in cs}
    fig_paths = figures.make_all(logs, train_logs, results / "figures", thesis=ref)
    common.progress(
        f"[tabulate] wrote {results / 'tables.md'}, {results / 'tables.csv'} and {len(fig_paths)} figures"
        + (f"; {len(mismatches)} rows flagged: config differs" if mismatches else "")
    )
    return {"table": table, "figures": fig_paths, "mismatches": mismatches}


def _provenance(n_logs: int, commits: list[str]) -> str:
    """The line that says which code wrote the tabulated runs (one commit: one regeneration)."""
    if len(commits) == 1:
        return f"\nAll {n_logs} runs were written by the code at commit `{commits[0]}`.\n"
    shown = ", ".join(f"`{c}`" for c in commits)
    return f"\nThe {n_logs} runs come from {len(commits)} code versions: {shown}.\n"


def _training_log(cfg: DictConfig, exp: str, recorded: dict[str, Any]) -> Path:
    """The training log of the GP the GP-MPC run of ``exp`` used: the gp_source and GP method its log recorded
    (e.g. VFE on ur10e_joint), the train variant of its expected config."""
    expected = expected_config(cfg, exp, "gp_mpc")
    source = str(lookup(recorded, "experiment", "gp_source") or expected.experiment.get("gp_source", exp))
    path = common.gp_training_log_path(expected, source)
    method, default = str(lookup(recorded, "gp", "method") or expected.gp.method), str(expected.gp.method)
    return path if method == default else path.with_name(path.name.replace(f"gp_{default}", f"gp_{method}", 1))
