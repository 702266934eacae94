"""results/tables.md: our rows beside the thesis' per thesis table, ratio columns, a generated Conclusions line per
table (does the ordering of the controllers match the thesis?) and the Deviations section read from the configs."""

from __future__ import annotations

import json
from collections.abc import Mapping
from typing import Any

import numpy as np
import pandas as pd
from omegaconf import DictConfig, OmegaConf

from gpmpc.errors import ConfigError
from gpmpc.resources import known_experiment
from gpmpc.stages.variants import NOT_IDENTITY

#: metric -> (its ours / thesis ratio column, its name in the text)
RATIOS = {
    "rmse_q": ("rmse_q_ratio", "RMSE_q"),
    "rmse_p": ("rmse_p_ratio", "RMSE_p"),
    "rmse_o_deg": ("rmse_o_ratio", "RMSE_o"),
    "rmse_pred": ("rmse_pred_ratio", "RMSE_pred"),
    "t_solver_mean_ms": ("t_solver_mean_ratio", "t_solver mean"),
}
UNITS = {"rmse_q": "rad", "rmse_p": "m", "rmse_o_deg": "deg", "rmse_pred": "", "t_solver_mean_ms": "ms"}
THESIS = "thesis"


def with_ratios(table: pd.DataFrame) -> pd.DataFrame:
    """``table`` with the ours / thesis ratio of every metric in :data:`RATIOS` on our rows (NaN where the thesis
    gives no value, and on the thesis rows)."""
    out = table.copy()
    ref = table[table.source == THESIS].set_index(["experiment", "controller"])
    for metric, (col, _) in RATIOS.items():
        theirs = [
            ref[metric].get((e, c), np.nan) if (e, c) in ref.index else np.nan
            for e, c in zip(table.experiment, table.controller, strict=True)
        ]
        ratio = table[metric].to_numpy(float) / np.asarray(theirs, float)
        out[col] = np.where(table.source.to_numpy() == THESIS, np.nan, ratio)
    return out


def fmt(v: Any) -> str:
    if isinstance(v, str):
        return v
    if v is None or (isinstance(v, float) and not np.isfinite(v)):
        return ""
    return f"{v:.4g}" if abs(v) >= 1e-2 or v == 0 else f"{v:.3e}"


def to_markdown(df: pd.DataFrame) -> str:
    lines = ["| " + " | ".join(df.columns) + " |", "|" + "---|" * len(df.columns)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in df.itertuples(index=False)]
    return "\n".join(lines)


#: Two values of one metric within this relative distance count as tied (the order between them is not a finding).
TIE_RTOL = 0.01


def _ordering(rows: pd.DataFrame, metric: str) -> list[tuple[str, float]] | None:
    """Controllers of ``rows`` sorted by ``metric`` (None when a value is missing)."""
    vals = rows[["controller", metric]].to_numpy()
    if len(vals) < 2 or not np.all(np.isfinite(vals[:, 1].astype(float))):
        return None
    return sorted(((str(c), float(v)) for c, v in vals), key=lambda cv: cv[1])


def _relation(a: float, b: float, rtol: float) -> str:
    if abs(a - b) <= rtol * max(abs(a), abs(b)):
        return "≈"
    return "<" if a < b else ">"


def _chain(order: list[tuple[str, float]], rtol: float) -> str:
    text = f"{order[0][0]} {fmt(order[0][1])}"
    for (_, v0), (c, v) in zip(order, order[1:], strict=False):
        text += f" {_relation(v0, v, rtol)} {c} {fmt(v)}"
    return text


def ordering_verdicts(
    table: pd.DataFrame, experiment: str, metrics: list[str], rtol: float = TIE_RTOL
) -> list[tuple[str, str, str]]:
    """(metric, verdict, text) for every metric whose ordering both the thesis and we can give on ``experiment``.

    Verdict per pair of controllers, both sides strictly ordered (values more than ``rtol`` apart) and in the same
    order: ✔ when every pair agrees; ✗ when some pair is ordered the opposite way; ≈ when none is opposite but some
    pair is tied on one side (the comparison cannot tell)."""
    rows = table[table.experiment == experiment]
    ours = rows[rows.source != THESIS]
    theirs = rows[rows.source == THESIS]
    out = []
    for metric in metrics:
        common = sorted(set(ours.controller) & set(theirs.controller))
        a = _ordering(ours[ours.controller.isin(common)], metric)
        b = _ordering(theirs[theirs.controller.isin(common)], metric)
        if a is None or b is None:
            continue
        va, vb = dict(a), dict(b)
        rel = [
            (_relation(va[x], va[y], rtol), _relation(vb[x], vb[y], rtol))
            for i, x in enumerate(common)
            for y in common[i + 1 :]
        ]
        if any("≈" not in (r, s) and r != s for r, s in rel):
            verdict = "✗"
        elif any("≈" in (r, s) and r != s for r, s in rel):
            verdict = "≈"
        else:
            verdict = "✔"
        out.append((metric, verdict, f"ours {_chain(a, rtol)}; thesis {_chain(b, rtol)}"))
    return out


def conclusions(table: pd.DataFrame, experiments: list[str], metric: str, rtol: float = TIE_RTOL) -> str:
    """The generated Conclusions line of one thesis table: ✔ / ≈ / ✗ per experiment and ordering, with the numbers
    (values within ``rtol`` of each other are tied, ≈)."""
    parts = []
    for exp in experiments:
        for m, verdict, text in ordering_verdicts(table, exp, [metric, "rmse_pred"], rtol):
            parts.append(f"{exp}, ordering by {RATIOS[m][1]}: {verdict} ({text})")
    if not parts:
        return "**Conclusions:** no ordering to compare (fewer than two controllers with values on both sides)."
    return (
        f"**Conclusions** (✔ same order as the thesis, ✗ an opposite pair, ≈ a pair tied within "
        f"{100 * rtol:g} % on one side): " + "; ".join(parts) + "."
    )


def table_groups(tcfg: DictConfig, experiments: list[str]) -> list[dict[str, Any]]:
    """``tabulate.tables`` entries with the tabulated experiments they hold, then one group for experiments no
    entry lists."""
    groups, seen = [], set()
    for k, t in enumerate(tcfg.get("tables") or []):
        for key in ("id", "title", "experiments", "metric"):
            if t.get(key) is None:
                raise ConfigError(
                    f"tabulate.tables[{k}].{key}",
                    "missing",
                    "e.g. {id: '6.11', title: ..., experiments: [ur10e_joint], metric: rmse_q}",
                )
        if str(t.metric) not in RATIOS:
            raise ConfigError(
                f"tabulate.tables[{k}].metric", f"unknown metric {t.metric!r}", f"one of {sorted(RATIOS)}"
            )
        listed = [known_experiment(e, f"tabulate.tables[{k}].experiments") for e in t.experiments]
        exps = [e for e in listed if e in experiments]
        seen |= set(exps)
        if exps:
            groups.append({"id": str(t.id), "title": str(t.title), "experiments": exps, "metric": str(t.metric)})
    rest = [e for e in experiments if e not in seen]
    if rest:
        groups.append({"id": "", "title": "Other experiments", "experiments": rest, "metric": "rmse_q"})
    return groups


def collect_deviations(configs: Mapping[str, Mapping[str, Any]]) -> pd.DataFrame:
    """Every ``deviations`` entry of the run configs ({experiment: resolved config}): one row per (file, field,
    value) with the experiments it applies to, the value read from the config itself, the thesis value and the
    reason. An entry whose field the config does not have is a ConfigError."""
    rows: dict[tuple[str, str, str], dict[str, Any]] = {}
    for exp, cfg in configs.items():
        for node_path, entries in _deviation_lists(cfg, ""):
            for k, d in enumerate(entries):
                where = f"{node_path}.deviations[{k}]" if node_path else f"deviations[{k}]"
                missing = [key for key in ("field", "file", "thesis", "reason") if not d.get(key)]
                if missing:
                    raise ConfigError(where, f"missing {missing}", "give field, file, thesis and reason")
                value = OmegaConf.select(OmegaConf.create(dict(cfg)), str(d["field"]), default="<missing>")
                if isinstance(value, str) and value == "<missing>":
                    raise ConfigError(
                        f"{where}.field",
                        f"{d['field']!r} is not a field of {exp}'s config",
                        "name the dotted config path whose value deviates from the thesis",
                    )
                if OmegaConf.is_config(value):
                    value = OmegaConf.to_container(value, resolve=True)
                shown = json.dumps(value) if not isinstance(value, str) else value
                key = (str(d["file"]), str(d["field"]), shown)
                row = rows.setdefault(
                    key,
                    {
                        "experiments": [],
                        "file": key[0],
                        "field": key[1],
                        "value": shown,
                        "thesis": str(d["thesis"]),
                        "reason": str(d["reason"]),
                    },
                )
                if exp not in row["experiments"]:
                    row["experiments"].append(exp)
    out = pd.DataFrame(list(rows.values()), columns=["experiments", "file", "field", "value", "thesis", "reason"])
    out["experiments"] = [", ".join(e) for e in out["experiments"]]
    return out.sort_values(["file", "field"], kind="stable", ignore_index=True)


def _deviation_lists(node: Any, path: str):
    """(node path, entries) of every ``deviations`` list in the parts of a config that define a run (not in the
    settings of other stages, e.g. the GP methods `gpmpc cv` compares)."""
    if isinstance(node, Mapping):
        for k, v in node.items():
            if k == "deviations" and isinstance(v, list):
                yield path, v
            elif path or k not in NOT_IDENTITY:
                yield from _deviation_lists(v, f"{path}.{k}" if path else str(k))


def render(
    table: pd.DataFrame, groups: list[dict[str, Any]], deviations: pd.DataFrame, header: str, columns: list[str]
) -> str:
    """The whole tables.md: header, one section per thesis table (rows of both sources, ratio columns, failed-QP
    share, Conclusions), the Deviations section."""
    parts = [header]
    for g in groups:
        title = f"Table {g['id']}: {g['title']}" if g["id"] else g["title"]
        rows = table[table.experiment.isin(g["experiments"])]
        shown = [
            c
            for c in columns
            if c in rows.columns and (c in ("experiment", "controller", "source") or rows[c].notna().any())
        ]
        parts += [
            f"## {title}",
            "",
            to_markdown(rows[shown]),
            "",
            conclusions(table, g["experiments"], g["metric"]),
            "",
        ]
    parts += [
        "## Deviations from the thesis",
        "",
        "Every setting that differs from the thesis' printed value, generated from the configs of the runs "
        "above (`deviations` entries beside the value in the named file; the value is read from the run's "
        "config).",
        "",
    ]
    parts.append(to_markdown(deviations) if len(deviations) else "None.")
    return "\n".join(parts) + "\n"
