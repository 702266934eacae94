"""`gpmpc aggregate`: one tidy table of many runs, from a sweep folder or a glob of logs.

Every run's metrics come from its MCAP log through the code `gpmpc tabulate` uses
(:func:`gpmpc.stages.tabulate.metrics_from_log`); a run's swept settings become columns: the overrides of its job
(a sweep folder's ``index.jsonl``, gpmpc/stages/sweep_index.py) or, for a glob of logs, the settings its log records
as differing from the experiment's defaults (``config_diff``). Writes ``<out>/runs.csv`` and ``runs.parquet`` (one
row per run), ``summary.csv`` (median, mean, std, min, max and count of every metric per group of
``aggregate.by``) and ``failed.csv``: every job that failed, did not finish or left no readable log. Nothing is
dropped silently: a failed job is a row of failed.csv and is counted in the progress line.
"""

from __future__ import annotations

import glob as globlib
from pathlib import Path
from typing import Any

import pandas as pd
import yaml
from omegaconf import DictConfig, ListConfig

from gpmpc import closed_loop as ch
from gpmpc.atomic import atomic_path, atomic_write_text, output_group
from gpmpc.errors import ConfigError, GpmpcError
from gpmpc.logs.reader import lookup, read_log
from gpmpc.stages import common
from gpmpc.stages.config_check import refuse_repeats
from gpmpc.stages.sweep_index import read_index
from gpmpc.stages.tabulate import metrics_from_log, qp_failure_share
from gpmpc.stages.variants import NOT_IDENTITY

METRICS = [
    "rmse_q",
    "rmse_p",
    "rmse_o_deg",
    "rmse_pred",
    "t_solver_mean_ms",
    "t_solver_median_ms",
    "t_solver_p99_ms",
    "t_prep_median_ms",
    "t_feedback_median_ms",
    "qp_failure_share",
]
NEEDED = (ch.T_MEASURED, ch.T_REFERENCE, ch.T_PRED, ch.T_SOLVER)


def _value(text: str) -> Any:
    try:
        v = yaml.safe_load(text)
    except yaml.YAMLError:
        return text
    return v if isinstance(v, int | float | str | bool) or v is None else str(v)


def override_columns(overrides: list[str]) -> dict[str, Any]:
    """{key: value} of a job's overrides that describe the run (not where its files go)."""
    out = {}
    for o in overrides:
        key, _, val = str(o).partition("=")
        key = key.lstrip("+~")
        if key.split(".", 1)[0] in NOT_IDENTITY or key.split("/", 1)[0] == "hydra":
            continue
        out[key] = _value(val)
    return out


def log_row(path: Path) -> dict[str, Any]:
    """The row of one run: what it ran (experiment, controller, stage, variant), its metrics."""
    log = read_log(path, require_topics=NEEDED)
    run = log.metadata.get("run", {})
    cfg = log.meta_json("run", "config") if "config" in run else {}
    return {
        "experiment": run.get("experiment", ""),
        "controller": lookup(cfg, "controller", "name", default=""),
        "stage": run.get("stage", ""),
        "variant": run.get("variant", ""),
        "log": str(path),
        **metrics_from_log(log),
        "qp_failure_share": qp_failure_share(log),
    }


def _sweep_rows(sweep: Path) -> tuple[list[dict], list[dict]]:
    jobs = read_index(sweep)
    if not jobs:
        raise ConfigError(
            "aggregate.sweep",
            f"{sweep} has no {sweep / 'index.jsonl'}",
            "point it at a folder written by `gpmpc <stage> -m ...` (results/multirun/<name>)",
        )
    rows, failed = [], []
    for num, job in sorted(jobs.items()):
        swept = override_columns(job.get("overrides", []))
        base = {"job": num, "status": job.get("status"), "wall_s": job.get("wall_s"), **swept}
        output = job.get("output")
        if job.get("status") != "COMPLETED" or not output:
            failed.append({**base, "output": output, "error": job.get("error", "")})
            continue
        if not str(output).endswith(".mcap"):  # e.g. a trained GP: a job, not a closed-loop run
            rows.append({**base, "output": output})
            continue
        try:
            rows.append({**base, **log_row(Path(output))})
        except GpmpcError as err:
            failed.append({**base, "output": output, "status": "UNREADABLE", "error": str(err)})
    return rows, failed


def _glob_rows(pattern: str) -> tuple[list[dict], list[dict]]:
    paths = sorted(Path(p) for p in globlib.glob(pattern, recursive=True))
    if not paths:
        raise ConfigError("aggregate.logs", f"no file matches {pattern!r}", "e.g. aggregate.logs='results/*/*.mcap'")
    rows, failed = [], []
    for path in paths:
        try:
            log = read_log(path, require_topics=NEEDED)
            run = log.metadata.get("run", {})
            swept = log.meta_json("run", "config_diff") if "config_diff" in run else {}
            rows.append({**{k: str(v) if isinstance(v, list | dict) else v for k, v in swept.items()}, **log_row(path)})
        except GpmpcError as err:
            failed.append({"log": str(path), "status": "UNREADABLE", "error": str(err)})
    if not rows:  # e.g. a glob that matches other files beside the logs: nothing to aggregate
        raise ConfigError(
            "aggregate.logs",
            f"none of the {len(paths)} files matching {pattern!r} is a readable run log (first: {failed[0]['error']})",
            "match the runs' .mcap logs, e.g. aggregate.logs='results/*/*.mcap'",
        )
    return rows, failed


def summary(runs: pd.DataFrame, by: list[str]) -> pd.DataFrame:
    """Median, mean, std, min, max and count of every metric per group of ``by``."""
    missing = [c for c in by if c not in runs.columns]
    if missing:
        raise ConfigError(
            "aggregate.by",
            f"no column {missing} in the runs (columns: {list(runs.columns)})",
            "group by an override or a run field, e.g. aggregate.by=[experiment,controller]",
        )
    metrics = [m for m in METRICS if m in runs.columns and runs[m].notna().any()]
    grouped = runs.groupby(by, dropna=False, sort=True)[metrics].agg(["median", "mean", "std", "min", "max", "count"])
    grouped.columns = [f"{m}_{stat}" for m, stat in grouped.columns]
    return grouped.reset_index()


def _group_columns(by: Any) -> list[str]:
    """aggregate.by as a list of distinct column names ([] for null)."""
    fix = "e.g. aggregate.by=[experiment,controller] ([] = no summary)"
    if by is None:
        return []
    if not isinstance(by, ListConfig | list):
        raise ConfigError("aggregate.by", f"must be a list of column names, got {by!r}", fix)
    names = [str(c) for c in by]
    refuse_repeats(names, "aggregate.by", fix)
    return names


def run(cfg: DictConfig) -> dict[str, Any]:
    a = cfg.aggregate
    if (a.get("sweep") is None) == (a.get("logs") is None):
        raise ConfigError(
            "aggregate.sweep",
            "give exactly one of aggregate.sweep (a sweep folder) and aggregate.logs (a glob of logs)",
            "e.g. aggregate.sweep=results/multirun/my_study",
        )
    by = _group_columns(a.get("by"))
    rows, failed = _sweep_rows(Path(str(a.sweep))) if a.get("sweep") is not None else _glob_rows(str(a.logs))
    runs = pd.DataFrame(rows)
    out = Path(str(a.out))
    table = summary(runs, by) if by and len(runs) else pd.DataFrame()
    failed_table = pd.DataFrame(failed) if failed else pd.DataFrame(columns=["job", "status", "output", "error"])
    with output_group():  # the four tables replace the previous ones together
        atomic_write_text(out / "runs.csv", runs.to_csv(index=False, float_format="%.6g"))
        with atomic_path(out / "runs.parquet") as tmp:
            runs.to_parquet(tmp, index=False)
        atomic_write_text(out / "summary.csv", table.to_csv(index=False, float_format="%.6g"))
        atomic_write_text(out / "failed.csv", failed_table.to_csv(index=False))
    common.progress(
        f"[aggregate] {len(runs)} runs, {len(failed)} failed or missing -> {out}/runs.csv, runs.parquet, "
        f"summary.csv, failed.csv" + ("".join(f"\n  failed: {f}" for f in failed[:10]) if failed else "")
    )
    return {"runs": runs, "summary": table, "failed": failed, "out": str(out)}
