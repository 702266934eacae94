"""What the figures of `gpmpc tabulate` share: saving, the thesis figure each one reproduces, the thesis' values.

The thesis' numbers come from the reference table `gpmpc tabulate` reads (``tabulate.reference_table``,
data/reference/thesis_tables.csv): one copy, passed to every figure as ``thesis``.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from gpmpc.atomic import atomic_path  # noqa: E402

#: Thesis figures per figure kind and experiment: {controller: figure} or one figure for the experiment's figure
#: (Brandt 2021, Ch. 6 and App. D; the lab experiments' figures are of the real UR10e, ours are emulated).
THESIS_FIGURES: dict[str, dict[str, Any]] = {
    "tracking_error": {
        "planar2_train": {"linear_mpc": "6.6", "gp_mpc": "6.16"},
        "planar2_test": {"linear_mpc": "6.9", "gp_mpc": "6.20"},
        "ur10e_joint": {"linear_mpc": "6.26", "gp_mpc": "6.29", "nmpc": "6.32"},
        "ur10e_task": {"linear_mpc": "6.39", "gp_mpc": "6.41", "nmpc": "6.42"},
        "ur10e_lab_joint": {"linear_mpc": "D.3", "gp_mpc": "D.4", "nmpc": "D.5"},
        "ur10e_lab_task": {"linear_mpc": "6.47", "gp_mpc": "6.49", "nmpc": "6.50"},
        "space_joint": {"linear_mpc": "6.56", "gp_mpc": "6.58", "nmpc": "6.59"},
        "space_task": {"linear_mpc": "D.13", "gp_mpc": "D.15", "nmpc": "D.16"},
    },
    "solver_time": {
        "planar2_train": {"linear_mpc": "6.7", "gp_mpc": "6.18"},
        "ur10e_joint": {"linear_mpc": "6.27", "gp_mpc": "6.30", "nmpc": "6.33"},
    },
    "ee_path": {
        "planar2_train": {"linear_mpc": "6.5", "gp_mpc": "6.15"},
        "planar2_test": {"linear_mpc": "6.8", "gp_mpc": "6.19"},
    },
    "gp_disturbance": {
        "planar2_train": "6.17",
        "ur10e_joint": "6.28",
        "ur10e_task": "6.40",
        "ur10e_lab_task": "6.48",
        "space_joint": "6.57",
        "space_task": "D.14",
    },
    "gp_test_posterior": {"planar2_test": "6.13 (test-set RMSE 0.0221 and 0.0223 for joints 1, 2 there)"},
    "gp_training": {"planar2_train": "6.11"},
    "gp_hyperparameters": {"planar2_train": "6.12"},
    "base_motion": {"space_joint": "6.54–6.55", "space_task": "D.11–D.12"},
    "tool_path": {"space_task": "D.9"},
}
#: The thesis figure a kind reproduces on experiments the thesis shows no such figure for.
KIND_FIGURE = {
    "tracking_error": "6.16",
    "solver_time": "6.18",
    "ee_path": "6.15",
    "gp_disturbance": "6.17",
    "gp_test_posterior": "6.13",
    "gp_training": "6.11",
    "gp_hyperparameters": "6.12",
    "base_motion": "6.54–6.55",
    "tool_path": "D.9",
}


def thesis_figure(kind: str, exp: str, controllers: list[str] | None = None) -> str:
    """'cf. thesis Fig. …' for a figure of ``kind`` on ``exp`` (per controller where the thesis has one each)."""
    entry = THESIS_FIGURES[kind].get(exp)
    if entry is None:
        return f"cf. thesis Fig. {KIND_FIGURE[kind]} (the thesis shows it for another experiment)"
    if isinstance(entry, Mapping):
        shown = [f"{entry[c]} ({c})" for c in (controllers or list(entry)) if c in entry]
        if not shown:
            return f"cf. thesis Fig. {KIND_FIGURE[kind]} (the thesis shows it for another experiment)"
        return "cf. thesis Fig. " + ", ".join(shown)
    return f"cf. thesis Fig. {entry}"


def thesis_value(thesis: pd.DataFrame | None, exp: str, ctrl: str, metric: str) -> float | None:
    """The thesis' value of ``metric`` for (exp, ctrl) from the reference table, None where it gives none."""
    if thesis is None or metric not in thesis.columns:
        return None
    rows = thesis[(thesis["experiment"] == exp) & (thesis["controller"] == ctrl)]
    if rows.empty:
        return None
    v = float(pd.to_numeric(rows[metric], errors="coerce").iloc[0])
    return v if np.isfinite(v) else None


def title(fig: plt.Figure, text: str, kind: str, exp: str, controllers: list[str] | None = None) -> None:
    """Figure title: what it shows, and (second line) the thesis figure it reproduces."""
    fig.suptitle(f"{text}\n{thesis_figure(kind, exp, controllers)}", fontsize=10)


def save(fig: plt.Figure, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def run_config(log: Any) -> dict[str, Any]:
    """The resolved config a log's run recorded."""
    return log.meta_json("run", "config")


def orientation_tracked(run_cfg: Mapping[str, Any]) -> bool:
    """False when the run's task-space cost weights orientation with 0 (position-only references, Table D.4):
    its orientation error is not a tracked quantity."""
    w = ((run_cfg.get("controller") or {}).get("mpc") or {}).get("task_space") or {}
    weights = w.get("pose_weight") if isinstance(w, Mapping) else None
    return weights is None or any(float(v) > 0 for v in list(weights)[3:])
