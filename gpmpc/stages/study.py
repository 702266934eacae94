"""`gpmpc study` (issue 21): how often GP-MPC beats linear MPC on random held-out references.

Every run of the study is an evaluation log ``<results>/<experiment>/<controller><suffix>.mcap`` written by `make
study` (one Hydra multirun over the systems' study experiments, the controllers and the reference seeds, keyed by
``paths.variant``). For each (system, controller, variant, seed) of ``study.*`` this stage reads the log and computes
with the code `gpmpc tabulate` uses (:func:`gpmpc.stages.tabulate.metrics_from_log`) the tracking RMSE (RMSE_q of a
joint-space reference, RMSE_p of a task-space one), RMSE_pred, the median RTI step time, the QP failure share and the
input chatter (RMS of the step-to-step change of the applied joint torque /control/tau). Per reference it divides
RMSE, RMSE_pred and chatter by those of the baseline (linear MPC) on the same reference; a ratio below 1 is a win.

Writes ``runs.csv`` (one row per expected run, ``status`` ok | missing | unreadable | mismatch: nothing is dropped
silently), ``missing.csv`` (the runs not ok, with the reason), ``summary.csv`` (one row per system, controller and
variant; ``n_runs`` = the runs used) and the figures ``study_ratio_box.png`` and ``study_ratio_cdf.png``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from gpmpc import closed_loop as ch
from gpmpc.atomic import atomic_write_text
from gpmpc.errors import ConfigError, GpmpcError
from gpmpc.logs.reader import LogData, read_log
from gpmpc.resources import experiment_names
from gpmpc.stages import common

NEEDED = (ch.T_MEASURED, ch.T_REFERENCE, ch.T_PRED, ch.T_SOLVER, ch.T_TAU)
KEYS = ["system", "controller", "variant"]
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


@dataclass(frozen=True)
class StudyPlan:
    """The runs a study reads: ``systems`` label -> experiment, ``controllers``, ``baseline`` (one of them),
    ``seeds``, ``variants`` label -> file-stem suffix pattern with ``{seed}``, ``baseline_variant`` (None: same),
    ``scope`` variant label -> (systems, controllers) it is run for (a label not in it: every one)."""

    systems: dict[str, str]
    controllers: list[str]
    baseline: str
    seeds: list[int]
    variants: dict[str, str]
    baseline_variant: str | None
    scope: dict[str, tuple[list[str], list[str]]] = field(default_factory=dict)

    def in_scope(self, label: str, system: str, controller: str) -> bool:
        systems, controllers = self.scope.get(label, (list(self.systems), self.controllers))
        return system in systems and controller in controllers

    def expected(self, results_dir: Path) -> list[dict[str, Any]]:
        """One record per expected run: its keys, seed and log path."""
        return [
            {
                "system": system,
                "experiment": exp,
                "controller": ctrl,
                "variant": label,
                "seed": seed,
                "log": str(results_dir / exp / f"{ctrl}{pattern.format(seed=seed)}.mcap"),
            }  # fmt: skip
            for system, exp in self.systems.items()
            for label, pattern in self.variants.items()
            for ctrl in self.controllers
            if self.in_scope(label, system, ctrl)
            for seed in self.seeds
        ]


def _mapping(s: DictConfig, key: str, example: str) -> dict[str, str]:
    node = s.get(key)
    if not isinstance(node, DictConfig) or not len(node):
        raise ConfigError(f"study.{key}", f"expected a non-empty mapping, got {node!r}", f"e.g. {example}")
    out = {}
    for k, v in node.items():
        if not isinstance(v, str) or not v:
            raise ConfigError(f"study.{key}.{k}", f"expected a non-empty string, got {v!r}", f"e.g. {example}")
        out[str(k)] = v
    return out


def plan_from_config(s: DictConfig) -> StudyPlan:
    """The study of ``cfg.study``; a malformed setting is a ConfigError naming its field."""
    systems = _mapping(s, "systems", "{planar2: study_planar2}")
    include = s.get("include")
    if include is not None:
        unknown = [str(i) for i in include if str(i) not in systems]
        if unknown or not len(include):
            raise ConfigError(
                "study.include",
                f"{unknown or 'an empty list'}: not labels of study.systems {sorted(systems)}",
                "null (every system) or e.g. study.include=[planar2]",
            )
        systems = {k: v for k, v in systems.items() if k in {str(i) for i in include}}
    known = experiment_names()
    for label, exp in systems.items():
        if exp not in known:
            raise ConfigError(
                f"study.systems.{label}", f"no experiment '{exp}' (conf/experiment/)", "e.g. study_planar2"
            )
    controllers = s.get("controllers")
    if not (OmegaConf.is_list(controllers) or isinstance(controllers, list)):
        raise ConfigError("study.controllers", f"expected a list, got {controllers!r}", "e.g. [linear_mpc, gp_mpc]")
    controllers = [str(c) for c in controllers]
    if not controllers or len(set(controllers)) != len(controllers):
        raise ConfigError(
            "study.controllers", f"expected distinct controllers, got {controllers}", "[linear_mpc, gp_mpc]"
        )
    baseline = str(s.get("baseline"))
    if baseline not in controllers:
        raise ConfigError("study.baseline", f"'{baseline}' is not one of study.controllers {controllers}", "linear_mpc")
    n, first = s.get("n_references"), s.get("first_seed")
    if not isinstance(n, int) or isinstance(n, bool) or n < 1:
        raise ConfigError("study.n_references", f"expected an integer >= 1, got {n!r}", "e.g. study.n_references=20")
    if not isinstance(first, int) or isinstance(first, bool) or first < 0:
        raise ConfigError("study.first_seed", f"expected an integer >= 0, got {first!r}", "e.g. 0")
    variants = _mapping(s, "variants", "{thesis: _r{seed}}")
    for label, pattern in variants.items():
        try:
            ok = pattern.format(seed=0) != pattern.format(seed=1)
        except (KeyError, IndexError, ValueError):
            ok = False
        if not ok:
            raise ConfigError(
                f"study.variants.{label}",
                f"the suffix pattern {pattern!r} must contain {{seed}} (and no other field)",
                "e.g. _r{seed}, the paths.variant the sweep gave (_r${trajectory.seed})",
            )
    bv = s.get("baseline_variant")
    if bv is not None and str(bv) not in variants:
        raise ConfigError("study.baseline_variant", f"'{bv}' is not a label of study.variants", "null or e.g. thesis")
    seeds = list(range(first, first + n))
    scope = _variant_scope(s, variants, systems, controllers)
    return StudyPlan(systems, controllers, baseline, seeds, variants, None if bv is None else str(bv), scope)


def _variant_scope(
    s: DictConfig, variants: dict[str, str], systems: dict[str, str], controllers: list[str]
) -> dict[str, tuple[list[str], list[str]]]:
    """study.variant_scope: variant label -> {systems: [...], controllers: [...]} (either key left out: all); the
    systems left out by study.include drop out."""
    node = s.get("variant_scope") or {}
    out = {}
    for label, entry in node.items():
        field_ = f"study.variant_scope.{label}"
        if str(label) not in variants:
            raise ConfigError(field_, f"'{label}' is not a label of study.variants", f"one of {sorted(variants)}")
        if not isinstance(entry, DictConfig) or set(entry.keys()) - {"systems", "controllers"}:
            raise ConfigError(
                field_,
                f"expected {{systems: [...], controllers: [...]}}, got {entry!r}",
                "e.g. {controllers: [gp_mpc]}",
            )
        sys_ = [str(x) for x in entry.get("systems", list(systems))]
        every = _mapping(s, "systems", "{planar2: study_planar2}")
        if [x for x in sys_ if x not in every]:
            raise ConfigError(
                f"{field_}.systems",
                f"{[x for x in sys_ if x not in every]} not labels of study.systems {sorted(every)}",
                "e.g. [ur10e_joint]",
            )
        ctrl = [str(x) for x in entry.get("controllers", controllers)]
        unknown = [x for x in ctrl if x not in controllers]
        if unknown:
            raise ConfigError(
                f"{field_}.controllers", f"{unknown} not in study.controllers {controllers}", "e.g. [gp_mpc]"
            )
        out[str(label)] = ([x for x in sys_ if x in systems], ctrl)
    return out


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
    """Why the log is not the expected run ("" when it is): experiment, controller, reference seed."""
    run = log.metadata.get("run", {}) or {}
    cfg = log.meta_json("run", "config") if "config" in run else {}
    have = {
        "experiment": run.get("experiment"),
        "controller": (cfg.get("controller") or {}).get("name"),
        "trajectory.seed": (cfg.get("trajectory") or {}).get("seed"),
    }
    want = {"experiment": record["experiment"], "controller": record["controller"], "trajectory.seed": record["seed"]}
    diff = [f"{k} {have[k]!r} (expected {want[k]!r})" for k in want if have[k] != want[k]]
    return "; ".join(diff)


def read_run(record: dict[str, Any]) -> dict[str, Any]:
    """The runs.csv row of one expected run: its metrics, or its status and error when it cannot be used."""
    path = Path(record["log"])
    if not path.exists():
        return {**record, "status": "missing", "error": "no log file (the run was not made or wrote nothing)"}
    try:
        log = read_log(path, require_topics=NEEDED)
        problem = _provenance_problem(log, record)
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


def run(cfg: DictConfig) -> dict[str, Any]:
    from gpmpc.stages.figures_study import write_figures

    plan = plan_from_config(cfg.study)
    out = Path(str(cfg.study.out))
    expected = plan.expected(Path(str(cfg.paths.results_dir)))
    clock = common.ProgressClock()
    rows = []
    for i, record in enumerate(expected, 1):
        rows.append(read_run(record))
        if i % 20 == 0 or i == len(expected):
            common.progress(f"[study] {clock.line(i, len(expected), 'logs')}")
    runs = add_ratios(pd.DataFrame(rows), plan.baseline, plan.baseline_variant)
    table = summarise(runs)
    missing = runs[runs.status != "ok"][["system", "experiment", "controller", "variant", "seed", "status", "error",
                                         "log"]]  # fmt: skip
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
