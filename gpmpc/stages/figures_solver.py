"""Solver-time figure of `gpmpc tabulate` (Figs. 6.7/6.18, 6.27/6.30/6.33): the distribution of the RTI step time
per controller, with our median and 99th percentile and the thesis' mean (the only statistic it gives)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from gpmpc import closed_loop as ch
from gpmpc.logs.reader import LogData
from gpmpc.metrics import timing_stats
from gpmpc.stages.figures_common import plt, save, thesis_value, title


def solver_time(exp: str, runs: dict[str, LogData], out: Path, thesis: pd.DataFrame | None = None) -> Path:
    """Histograms (log count axis) of the preparation, feedback and total time per RTI step of every run on
    ``exp``, with vertical lines at our median and p99 of the total and at the thesis' mean total."""
    fig, axes = plt.subplots(len(runs), 1, figsize=(8, 2.4 * len(runs) + 0.8))
    for ax, (ctrl, log) in zip(np.atleast_1d(axes), runs.items(), strict=True):
        s = log.topic(ch.T_SOLVER)
        total = s["t_total_ms"].to_numpy(float)
        stats = timing_stats(total)
        theirs = thesis_value(thesis, exp, ctrl, "t_solver_mean_ms")
        hi = max(float(np.max(total)), theirs or 0.0)
        bins = np.geomspace(max(float(np.min(s[["t_prep_ms", "t_feedback_ms"]].to_numpy())), 1e-3), hi * 1.05, 60)
        for col, label in (
            ("t_prep_ms", "preparation $t_p$"),
            ("t_feedback_ms", "feedback $t_{fb}$"),
            ("t_total_ms", "total $t_p + t_{fb}$"),
        ):
            ax.hist(np.clip(s[col].to_numpy(float), bins[0], None), bins=bins, histtype="step", label=label)
        ax.axvline(stats["median"], color="k", ls="-", lw=1.0, label=f"median {stats['median']:.3g} ms")
        ax.axvline(stats["p99"], color="k", ls="--", lw=1.0, label=f"p99 {stats['p99']:.3g} ms")
        if theirs is not None:
            ax.axvline(theirs, color="r", ls=":", lw=1.5, label=f"thesis mean {theirs:.3g} ms")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_ylabel("RTI steps [count]")
        ax.set_xlabel("time per RTI step [ms]")
        ax.set_title(f"{ctrl} (ours: mean {stats['mean']:.3g} ms)", fontsize=9)
        ax.legend(loc="upper right", fontsize=7)
    title(fig, f"RTI computation time, {exp}", "solver_time", exp, list(runs))
    fig.tight_layout()
    return save(fig, out / f"solver_time_{exp}.png")
