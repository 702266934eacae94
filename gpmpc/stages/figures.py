"""Figures of `gpmpc tabulate` (:func:`make_all`), of `gpmpc train eval_on=...` (:func:`gp_heldout`, Fig. 6.13) and of
`gpmpc cv` (:func:`cv_inducing`, Fig. 6.14; :func:`cv_methods`, Fig. 6.31). Every figure is drawn from logs, names the
thesis figure it reproduces and shows the thesis' value where the thesis gives one; results/README.md maps each file
to its thesis figure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from gpmpc import closed_loop as ch
from gpmpc.logs.reader import LogData, lookup, read_log
from gpmpc.stages import common
from gpmpc.stages.figures_common import plt, run_config, thesis_figure
from gpmpc.stages.figures_common import save as _save
from gpmpc.stages.figures_solver import solver_time
from gpmpc.stages.figures_tracking import base_motion, ee_path, tool_path, tracking_error
from gpmpc.stages.figures_training import (
    D_UNIT,
    check_training_log,
    gp_disturbance,
    gp_test_posterior,
    hyperparameters,
    training_curve,
)
from gpmpc.stages.train import T_TRAINING

__all__ = [
    "base_motion",
    "cv_inducing",
    "cv_methods",
    "ee_path",
    "gp_disturbance",
    "gp_heldout",
    "gp_test_posterior",
    "hyperparameters",
    "make_all",
    "solver_time",
    "tool_path",
    "tracking_error",
    "training_curve",
]


def make_all(
    logs: dict[tuple[str, str], LogData], train_logs: dict[str, Path], out: Path, thesis: pd.DataFrame | None = None
) -> list[Path]:
    """Every figure of the tabulated runs ({(experiment, controller): log}). ``train_logs``: experiment -> the
    training log of the GP its GP-MPC used (drawn once per log, named by the experiment it was trained on, when it
    exists); ``thesis``: the reference table's rows (thesis values shown beside ours)."""
    paths: list[Path] = []
    for exp in dict.fromkeys(e for e, _ in logs):
        runs = {c: log for (e, c), log in logs.items() if e == exp}
        paths.append(tracking_error(exp, runs, out, thesis))
        paths.append(solver_time(exp, runs, out, thesis))
        first = OmegaConf.create(run_config(next(iter(runs.values()))))
        if first.robot.get("name") == "planar2" and common.trajectory_kind(first) == "planar":
            paths.append(ee_path(exp, runs, out, thesis))
        if all(ch.T_BASE in log.topics for log in runs.values()):  # floating base
            paths.append(base_motion(exp, runs, out))
            if all(log.has_field(ch.T_REFERENCE, "p") for log in runs.values()):
                paths.append(tool_path(exp, runs, out, thesis))
        for log in runs.values():
            if ch.T_GP in log.topics:
                paths.append(gp_disturbance(exp, log, out))
                source = str(lookup(run_config(log), "experiment", "gp_source") or exp)
                if source != exp:  # the GP predicts on a trajectory it was not trained on
                    paths.append(gp_test_posterior(exp, source, log, out))
    drawn: set[Path] = set()
    for train_log in train_logs.values():
        if train_log is None or not train_log.exists() or train_log in drawn:
            continue  # optional input; a corrupt one is an error like any other log
        drawn.add(train_log)
        log = read_log(train_log, require_topics=(T_TRAINING,))
        trained_on = check_training_log(log)
        paths.append(training_curve(trained_on, log, out))
        paths.append(hyperparameters(trained_on, log, out))
    return paths


def gp_heldout(
    train_exp: str,
    test_exp: str,
    method: str,
    t: np.ndarray,
    y: np.ndarray,
    mean: np.ndarray,
    std: np.ndarray,
    out: Path,
    variant: str = "",
) -> Path:
    """Fig. 6.13: GP predicted disturbance (mean ±2σ) vs the true one on another experiment's data.

    t (n,) [s]; y, mean, std (n, P) with std the predictive std of an observation (latent + noise).
    Writes ``gp_heldout_<method><variant>_<train>_on_<test>.png`` (variant: ``paths.variant``).
    """
    P = y.shape[1]
    fig, axes = plt.subplots(P, 1, sharex=True, figsize=(7, 2.2 * P))
    for j, ax in enumerate(np.atleast_1d(axes)):
        ax.plot(t, y[:, j], color="0.5", lw=0.8, label="true")
        ax.plot(t, mean[:, j], color="C0", lw=1.0, label="GP mean")
        ax.fill_between(t, mean[:, j] - 2 * std[:, j], mean[:, j] + 2 * std[:, j], color="C0", alpha=0.25, label="±2σ")
        rmse = float(np.sqrt(np.mean((mean[:, j] - y[:, j]) ** 2)))
        ax.set_ylabel(f"$d_{j + 1}$ [{D_UNIT}]")
        ax.set_title(f"output {j + 1}: RMSE {rmse:.4g} {D_UNIT}", fontsize=8)
    np.atleast_1d(axes)[-1].set_xlabel("t [s]")
    np.atleast_1d(axes)[0].legend(loc="upper right", fontsize=7)
    fig.suptitle(
        f"{method} GP trained on {train_exp}, evaluated on {test_exp}\n{thesis_figure('gp_test_posterior', test_exp)}",
        fontsize=10,
    )
    return _save(fig, out / f"gp_heldout_{method}{variant}_{train_exp}_on_{test_exp}.png")


def cv_inducing(exp: str, summary: pd.DataFrame, out: Path) -> Path:
    """Fig. 6.14: CV RMSE (mean ± std over folds) per output vs the number of inducing points M~, and the
    training time. ``summary``: DataFrame with columns num_inducing, output, rmse_mean, rmse_std, train_s_mean."""
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3))
    for name, grp in summary.groupby("output", sort=False):
        a1.errorbar(grp["num_inducing"], grp["rmse_mean"], yerr=grp["rmse_std"], marker="o", capsize=3, label=name)
    t = summary.drop_duplicates("num_inducing")
    a2.plot(t["num_inducing"], t["train_s_mean"], marker="o")
    a1.set_xlabel("inducing points M~ [-]")
    a1.set_ylabel(f"CV RMSE [{D_UNIT}]")
    a1.legend()
    a2.set_xlabel("inducing points M~ [-]")
    a2.set_ylabel("training time, all outputs [s]")
    fig.suptitle(
        f"{summary['method'].iloc[0]}: {int(summary['folds'].iloc[0])}-fold CV vs M~, {exp}\ncf. thesis Fig. 6.14",
        fontsize=10,
    )
    return _save(fig, out / f"cv_inducing_{exp}.png")


def cv_methods(exp: str, summary: pd.DataFrame, out: Path) -> Path:
    """Fig. 6.31: CV RMSE per output (bars with ± std) and mean training time per output for each method.
    ``summary``: DataFrame with columns method, output, rmse_mean, rmse_std, train_s_per_output."""
    methods = list(dict.fromkeys(summary["method"]))
    outputs = list(dict.fromkeys(summary["output"]))
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3))
    w = 0.8 / len(methods)
    for i, m in enumerate(methods):
        grp = summary[summary["method"] == m].set_index("output").loc[outputs]
        a1.bar(np.arange(len(outputs)) + i * w, grp["rmse_mean"], w, yerr=grp["rmse_std"], capsize=3, label=m)
    a1.set_xticks(np.arange(len(outputs)) + 0.4 - w / 2, outputs)
    a1.set_xlabel("output (disturbance of joint j)")
    a1.set_ylabel(f"CV RMSE [{D_UNIT}]")
    a1.legend()
    t = summary.drop_duplicates("method")
    a2.bar(t["method"], t["train_s_per_output"], color=[f"C{i}" for i in range(len(t))])
    a2.set_ylabel("mean training time per output [s]")
    fig.suptitle(f"{int(summary['folds'].iloc[0])}-fold CV method comparison, {exp}\ncf. thesis Fig. 6.31", fontsize=10)
    return _save(fig, out / f"cv_methods_{exp}.png")
