"""Figures of `gpmpc study`: per-system box plots of the per-reference RMSE ratio to the baseline (linear MPC), and
the empirical CDF of those ratios (one curve per system, controller and variant)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from gpmpc.stages.figures_common import plt, save


def _groups(runs: pd.DataFrame, baseline: str) -> list[tuple[str, str, str, np.ndarray]]:
    """(system, controller, variant, finite ratios) of every non-baseline group with at least one ratio."""
    out = []
    others = runs[(runs.controller != baseline) & np.isfinite(runs["rmse_ratio"].astype(float))]
    for (system, ctrl, variant), g in others.groupby(["system", "controller", "variant"], sort=False):
        out.append((str(system), str(ctrl), str(variant), g["rmse_ratio"].to_numpy(float)))
    return out


def ratio_box(runs: pd.DataFrame, baseline: str, path: Path) -> Path:
    """One panel per system: a box of the RMSE ratios per controller (and variant), the line ratio = 1."""
    groups = _groups(runs, baseline)
    systems = list(dict.fromkeys(g[0] for g in groups)) or ["(no paired runs)"]
    fig, axes = plt.subplots(1, len(systems), figsize=(3.2 * len(systems) + 1.0, 3.6), squeeze=False)
    for ax, system in zip(axes[0], systems, strict=True):
        mine = [g for g in groups if g[0] == system]
        if mine:
            ax.boxplot([g[3] for g in mine], showfliers=True)
            ax.set_xticks(range(1, len(mine) + 1), [f"{g[1]}\n{g[2]}" for g in mine], fontsize=8)
        ax.axhline(1.0, color="k", lw=0.8, ls="--")
        ax.set_yscale("log")
        ax.set_title(system, fontsize=10)
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel(f"RMSE / RMSE of {baseline} (same reference)")
    fig.suptitle("Generalisation study: tracking RMSE ratio on random held-out references (< 1: better)", fontsize=10)
    fig.tight_layout()
    return save(fig, path)


def ratio_cdf(runs: pd.DataFrame, baseline: str, path: Path) -> Path:
    """Empirical CDF of the RMSE ratios, one step curve per (system, controller, variant)."""
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for system, ctrl, variant, ratios in _groups(runs, baseline):
        x = np.sort(ratios)
        ax.step(x, np.arange(1, x.size + 1) / x.size, where="post", label=f"{system} {ctrl} ({variant})")
    ax.axvline(1.0, color="k", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set_xlabel(f"RMSE / RMSE of {baseline} on the same reference")
    ax.set_ylabel("share of references")
    ax.set_ylim(0.0, 1.02)
    ax.grid(True, which="both", alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, loc="lower right")
    ax.set_title("CDF of the per-reference RMSE ratio (left of 1: a win)", fontsize=10)
    fig.tight_layout()
    return save(fig, path)


def write_figures(runs: pd.DataFrame, baseline: str, out: Path) -> list[str]:
    """Both figures into ``out``; returns their paths."""
    return [
        str(ratio_box(runs, baseline, out / "study_ratio_box.png")),
        str(ratio_cdf(runs, baseline, out / "study_ratio_cdf.png")),
    ]
