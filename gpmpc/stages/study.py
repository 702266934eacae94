"""`gpmpc study` (issue 21): how often GP-MPC beats linear MPC on random held-out references.

Every run of the study is an evaluation log ``<results>/<experiment>/<controller><suffix>.mcap`` written by `make
study` (one Hydra multirun over the systems' study experiments, the controllers and the reference seeds, keyed by
``paths.variant``). For each (system, controller, variant, seed) of ``study.*`` this stage reads the log and computes
with the code `gpmpc tabulate` uses (:func:`gpmpc.stages.tabulate.metrics_from_log`) the tracking RMSE (RMSE_q of a
joint-space reference, RMSE_p of a task-space one), RMSE_pred, the median RTI step time, the QP failure share and the
input chatter (RMS of the step-to-step change of the applied joint torque /control/tau). Per reference it divides
RMSE, RMSE_pred and chatter by those of the baseline (linear MPC) on the same reference; a ratio below 1 is a win.

Writes ``runs.csv`` (one row per expected run, ``status`` ok | missing | unreadable | mismatch: nothing is dropped
silently), ``missing.csv`` (the runs not ok, with the reason and the ``gpmpc evaluate`` command that makes the run),
``summary.csv`` (one row per system, controller and variant; ``n_runs`` = the runs used) and the figures
``study_ratio_box.png`` and ``study_ratio_cdf.png``. A log is used only when the run it records (experiment,
controller, reference seed and output variant, i.e. file-stem suffix) is the one its file name stands for.

The outputs are replaced together or not at all (pipeline/study.py runs the stage in an
:func:`gpmpc.atomic.output_group`): a late error (a figure) leaves every earlier output as it was. With no usable run
at all (a fresh results folder) only ``missing.csv`` is written, at once and outside the group, and the stage fails
(exit 2) naming it; the earlier ``runs.csv``, ``summary.csv`` and figures are left untouched.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig

from gpmpc import closed_loop as ch
from gpmpc.atomic import atomic_write_text, outside_group
from gpmpc.errors import ConfigError, GpmpcError
from gpmpc.logs.reader import LogData, lookup, read_log
from gpmpc.stages import common
from gpmpc.stages.study_configs import ExpectedConfigs
from gpmpc.stages.study_plan import StudyPlan as StudyPlan  # re-exported: the plan is read there
from gpmpc.stages.study_plan import plan_from_config

NEEDED = (ch.T_MEASURED, ch.T_REFERENCE, ch.T_PRED, ch.T_SOLVER, ch.T_TAU)
KEYS = ["system", "controller", "variant"]
#: the per-run metrics (:func:`log_metrics`): columns of runs.csv also when no run is ok (NaN where not ok)
METRICS = ["metric", "rmse", "rmse_pred", "chatter", "qp_failure_share", "t_step_median_ms"]
MISSING_COLUMNS = ["system", "experiment", "controller", "variant", "seed", "status", "error", "log", "command"]
#: the overrides beside paths.variant that make a run of each variant of conf/study/default.yaml (Makefile)
VARIANT_OVERRIDES = {
    "thesis": "",
    "multi": "experiment.gp_variant=_multi",
    "online": "'controller.mpc.online={size: 20, stride: 1}'",
    "multi_online": "experiment.gp_variant=_multi 'controller.mpc.online={size: 20, stride: 1}'",
}
SUMMARY_COLUMNS = [
    *KEYS,
    "experiment",
    "metric",
    "n_runs",
    "n_missing",
    "n_paired",
    "rmse_median",
    "rmse_iqr",
    "rmse_ratio_to_linear_median",
    "rmse_ratio_to_linear_max",
    "win_rate_vs_linear",
    "rmse_pred_ratio_median",
    "chatter_ratio_median",
    "qp_failure_share",
    "t_step_median_ms",
]


# ---- one run ------------------------------------------------------------------------------------------------------
def chatter(tau: np.ndarray) -> float:
    """RMS of the step-to-step change of the applied input: sqrt(mean_k ||tau_{k+1} - tau_k||^2) over rows (T, nu)."""
    d = np.diff(np.asarray(tau, float), axis=0)
    return float(np.sqrt(np.mean(np.sum(d * d, axis=-1)))) if d.size else float("nan")


def log_metrics(log: LogData) -> dict[str, Any]:
    """RMSE (RMSE_q in joint space, RMSE_p in task space), RMSE_pred, chatter, QP failure share, median step time."""
    from gpmpc.stages.tabulate import metrics_from_log, qp_failure_share

    m = metrics_from_log(log)
    metric = "rmse_p" if log.has_field(ch.T_REFERENCE, "p") else "rmse_q"
    return {
        "metric": metric,
        "rmse": m[metric],
        "rmse_pred": m["rmse_pred"],
        "chatter": chatter(log.vector(ch.T_TAU, "tau")),
        "qp_failure_share": qp_failure_share(log),
        "t_step_median_ms": m["t_solver_median_ms"],
    }


def _provenance_problem(log: LogData, record: dict[str, Any]) -> str:
    """Why the log is not the expected run ("" when it is): experiment, controller, reference seed and the output
    variant (the file-stem suffix the run wrote to, `common.run_metadata`): a log copied onto another variant's
    file name is of another run."""
    run = log.metadata.get("run", {}) or {}
    cfg = log.meta_json("run", "config") if "config" in run else {}
    have = {
        "experiment": run.get("experiment"),
        "controller": lookup(cfg, "controller", "name"),
        "trajectory.seed": lookup(cfg, "trajectory", "seed"),
        "variant": run.get("variant"),
    }
    want = {
        "experiment": record["experiment"],
        "controller": record["controller"],
        "trajectory.seed": record["seed"],
        "variant": Path(record["log"]).stem[len(record["controller"]) :],  # the log is <controller><suffix>.mcap
    }
    diff = [f"{k} {have[k]!r} (expected {want[k]!r})" for k in want if have[k] != want[k]]
    return "; ".join(diff)


def read_run(record: dict[str, Any], configs: ExpectedConfigs | None = None) -> dict[str, Any]:
    """The runs.csv row of one expected run: its metrics, or its status and error when it cannot be used
    (``configs``: the expected configs of the variants whose recorded config is checked)."""
    path = Path(record["log"])
    if not path.exists():
        return {**record, "status": "missing", "error": "no log file (the run was not made or wrote nothing)"}
    try:
        log = read_log(path, require_topics=NEEDED)
        problem = _provenance_problem(log, record)
        if not problem and configs is not None:
            suffix = path.stem[len(record["controller"]) :]
            problem = configs.mismatch(record, suffix, log.meta_json("run", "config"))
        if problem:
            return {**record, "status": "mismatch", "error": f"the log is of another run: {problem}"}
        return {**record, "status": "ok", "error": "", **log_metrics(log)}
    except (GpmpcError, KeyError, ValueError) as err:  # a malformed log: listed, the study goes on
        return {**record, "status": "unreadable", "error": (str(err).splitlines() or [type(err).__name__])[0]}


# ---- ratios and summary ---------------------------------------------------------------------------------------------
def add_ratios(runs: pd.DataFrame, baseline: str, baseline_variant: str | None = None) -> pd.DataFrame:
    """runs with the per-reference ratios to the baseline controller on the same system and seed (and variant, or
    ``baseline_variant``): rmse_ratio, rmse_pred_ratio, chatter_ratio (NaN where either run is not ok)."""
    out = runs.copy()
    for col in ("rmse", "rmse_pred", "chatter"):
        if col not in out:
            out[col] = np.nan
    ok = out[out.status == "ok"]
    base = ok[ok.controller == baseline].copy()
    if baseline_variant is not None:
        base = base[base.variant == baseline_variant]
    on = ["system", "seed"] if baseline_variant is not None else ["system", "variant", "seed"]
    base = base[[*on, "rmse", "rmse_pred", "chatter"]].rename(columns=lambda c: c if c in on else f"{c}_base")
    out = out.merge(base, on=on, how="left")
    usable = out.status == "ok"
    for col in ("rmse", "rmse_pred", "chatter"):
        out[f"{col}_ratio"] = np.where(usable, out[col] / out[f"{col}_base"], np.nan)
    return out.drop(columns=[f"{c}_base" for c in ("rmse", "rmse_pred", "chatter")])


def _median(x: pd.Series) -> float:
    x = x.dropna()
    return float(np.median(x)) if len(x) else float("nan")


def summarise(runs: pd.DataFrame) -> pd.DataFrame:
    """One row per (system, controller, variant) of runs with ratios (:func:`add_ratios`); see SUMMARY_COLUMNS."""
    rows = []
    for (system, ctrl, variant), g in runs.groupby(KEYS, sort=False):
        ok = g[g.status == "ok"]
        rmse = ok["rmse"].dropna().to_numpy(float)
        ratio = g["rmse_ratio"].dropna().to_numpy(float)
        q75, q25 = np.percentile(rmse, [75, 25]) if rmse.size else (np.nan, np.nan)
        rows.append(
            {
                "system": system,
                "controller": ctrl,
                "variant": variant,
                "experiment": g["experiment"].iloc[0],
                "metric": ok["metric"].iloc[0] if len(ok) and "metric" in ok else "",
                "n_runs": len(ok),
                "n_missing": len(g) - len(ok),
                "n_paired": ratio.size,
                "rmse_median": _median(ok["rmse"]),
                "rmse_iqr": float(q75 - q25),
                "rmse_ratio_to_linear_median": _median(g["rmse_ratio"]),
                "rmse_ratio_to_linear_max": float(ratio.max()) if ratio.size else float("nan"),
                "win_rate_vs_linear": float(np.mean(ratio < 1.0)) if ratio.size else float("nan"),
                "rmse_pred_ratio_median": _median(g["rmse_pred_ratio"]),
                "chatter_ratio_median": _median(g["chatter_ratio"]),
                "qp_failure_share": float(ok["qp_failure_share"].mean()) if len(ok) else float("nan"),
                "t_step_median_ms": _median(ok["t_step_median_ms"]),
            }
        )
    return pd.DataFrame(rows, columns=SUMMARY_COLUMNS)


def make_command(record: dict[str, Any]) -> str:
    """The `gpmpc evaluate` command that makes the run of ``record`` (its log's file name)."""
    suffix = Path(record["log"]).stem[len(record["controller"]) :]
    extra = VARIANT_OVERRIDES.get(record["variant"], f"(plus the overrides that make variant '{record['variant']}')")
    return (
        f"gpmpc evaluate experiment={record['experiment']} controller={record['controller']} "
        f"trajectory.seed={record['seed']} paths.variant={suffix}" + (f" {extra}" if extra else "")
    )


def _write_now(path: Path, text: str) -> None:
    """Write ``path`` at once, also inside an :func:`gpmpc.atomic.output_group` (whose error would discard it)."""
    with outside_group():
        atomic_write_text(path, text)


def _no_runs(runs: pd.DataFrame, missing: pd.DataFrame, results_dir: str, out: Path) -> GpmpcError:
    """Write missing.csv and return the error that no expected run is usable."""
    _write_now(out / "missing.csv", missing.to_csv(index=False))
    counts = ", ".join(f"{n} {status}" for status, n in runs.status.value_counts().items())
    return GpmpcError(
        f"no usable study runs: none of the {len(runs)} expected evaluation logs under {results_dir} is ok ({counts}); "
        f"{out}/missing.csv lists them with the command that makes each",
        "run `make study` (the GP variants: `make study-variants`) or the `gpmpc evaluate` commands of missing.csv "
        f"first, then `gpmpc study` again (the earlier runs.csv, summary.csv and figures in {out} are left as they "
        "were)",
    )


def run(cfg: DictConfig) -> dict[str, Any]:
    from gpmpc.stages.figures_study import write_figures

    plan = plan_from_config(cfg.study)
    out = Path(str(cfg.study.out))
    expected = plan.expected(Path(str(cfg.paths.results_dir)))
    if not expected:
        raise ConfigError(
            "study.variant_scope",
            f"no run left to read: every variant's scope leaves out the systems {sorted(plan.systems)}",
            "widen study.include or study.variant_scope",
        )
    configs = ExpectedConfigs(cfg, plan.config_checked)
    clock = common.ProgressClock()
    rows = []
    for i, record in enumerate(expected, 1):
        rows.append(read_run(record, configs))
        if i % 20 == 0 or i == len(expected):
            common.progress(f"[study] {clock.line(i, len(expected), 'logs')}")
    frame = pd.DataFrame(rows)
    frame = frame.reindex(columns=[*frame.columns, *(c for c in METRICS if c not in frame)])
    runs = add_ratios(frame, plan.baseline, plan.baseline_variant)
    missing = runs[runs.status != "ok"].copy()
    missing["command"] = [make_command(r) for r in missing.to_dict("records")]
    missing = missing[MISSING_COLUMNS]
    if not (runs.status == "ok").any():
        raise _no_runs(runs, missing, str(cfg.paths.results_dir), out)
    table = summarise(runs)
    atomic_write_text(out / "runs.csv", runs.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(out / "summary.csv", table.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(out / "missing.csv", missing.to_csv(index=False))
    figures = write_figures(runs, plan.baseline, out)
    shown = "".join(f"\n  {r.status}: {r.log} ({r.error})" for r in missing.head(10).itertuples())
    more = f"\n  ... and {len(missing) - 10} more (missing.csv)" if len(missing) > 10 else ""
    common.progress(
        f"[study] {int((runs.status == 'ok').sum())} of {len(runs)} runs used, {len(missing)} missing or unusable -> "
        f"{out}/runs.csv, summary.csv, missing.csv, {', '.join(Path(f).name for f in figures)}{shown}{more}"
    )
    return {"runs": runs, "summary": table, "missing": missing, "figures": figures, "out": str(out)}
