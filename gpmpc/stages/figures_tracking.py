"""Tracking figures of `gpmpc tabulate`: tracking error (Figs. 6.6/6.9/6.16/6.20, 6.26/6.29/6.32, 6.39/6.41/6.42,
…), the planar end-effector path (Figs. 6.5/6.8/6.15/6.19), the floating-base motion (Figs. 6.54–6.55, D.11–D.12) and
the 3-D tool path (Fig. D.9). Every figure is drawn from the evaluation logs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from gpmpc import closed_loop as ch
from gpmpc.logs.reader import LogData
from gpmpc.metrics import rmse_orientation_deg, rmse_tracking, wrap_deg
from gpmpc.stages import common
from gpmpc.stages.figures_common import orientation_tracked, plt, run_config, save, thesis_value, title


def _robot(log: LogData):
    return common.build_robot(OmegaConf.create(run_config(log)))


def _tracking_errors(log: LogData) -> tuple[np.ndarray, list[str], list[tuple[str, str, float, str]]]:
    """Per-channel tracking errors of a run, their axis labels and its RMSEs (metric, name, value in the table's
    unit, unit shown): joint angles [rad], or (task space) tool position [mm] and, where the run tracks orientation,
    Euler ZYX [deg]."""
    q = log.vector(ch.T_MEASURED, "q")
    if not log.has_field(ch.T_REFERENCE, "p"):
        r = log.vector(ch.T_REFERENCE, "q")
        names = [f"$q_{j + 1} - r^q_{j + 1}$ [rad]" for j in range(q.shape[1])]
        return q - r, names, [("rmse_q", "RMSE_q", rmse_tracking(q, r), "rad")]
    p, euler = common.logged_tool_pose(_robot(log), log)
    rp = log.vector(ch.T_REFERENCE, "p")
    err, names = [1e3 * (p - rp)], [f"$e_{a}$ [mm]" for a in "xyz"]
    rmses = [("rmse_p", "RMSE_p", rmse_tracking(p, rp), "mm")]
    if orientation_tracked(run_config(log)):
        re = common.quat_to_euler_deg(log.vector(ch.T_REFERENCE, "quat"))
        err.append(wrap_deg(euler - re))
        names += [f"$e_{{\\{a}}}$ [deg]" for a in ("phi", "theta", "psi")]
        rmses.append(("rmse_o_deg", "RMSE_o", rmse_orientation_deg(euler, re), "deg"))
    return np.hstack(err), names, rmses


def _rmse_label(ctrl: str, rmses: list[tuple[str, str, float, str]], exp: str, thesis: pd.DataFrame | None) -> str:
    parts = []
    for metric, name, value, unit in rmses:
        scale = 1e3 if unit == "mm" else 1.0  # the table's RMSE_p is in m
        theirs = thesis_value(thesis, exp, ctrl, metric)
        parts.append(
            f"{name} {scale * value:.3g} {unit}"
            + (f" (thesis {scale * theirs:.3g} {unit})" if theirs is not None else "")
        )
    return f"{ctrl}: " + ", ".join(parts)


def tracking_error(exp: str, runs: dict[str, LogData], out: Path, thesis: pd.DataFrame | None = None) -> Path:
    """Joint (Figs. 6.16, 6.26, ...) or pose (Figs. 6.39, 6.41, ...) tracking error of every controller run on
    ``exp``; the legend gives each run's RMSE beside the thesis' (orientation only where it is tracked)."""
    errors = {ctrl: _tracking_errors(log) for ctrl, log in runs.items()}
    n = len(next(iter(errors.values()))[1])
    fig, axes = plt.subplots(n, 1, sharex=True, figsize=(8, 1.7 * n + 1.2))
    axes = np.atleast_1d(axes)
    for ctrl, log in runs.items():
        t = log.topic(ch.T_MEASURED)["t"].to_numpy()
        err, names, rmses = errors[ctrl]
        for j, ax in enumerate(axes):
            ax.plot(t, err[:, j], lw=0.8, label=_rmse_label(ctrl, rmses, exp, thesis) if j == 0 else None)
            ax.set_ylabel(names[j], fontsize=8)
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(loc="upper right", fontsize=6)
    title(fig, f"Tracking error, {exp}", "tracking_error", exp, list(runs))
    return save(fig, out / f"tracking_error_{exp}.png")


def ee_path(exp: str, runs: dict[str, LogData], out: Path, thesis: pd.DataFrame | None = None) -> Path:
    """Figs. 6.5/6.15 (trefoil) and 6.8/6.19 (Lissajous): the planar arm's end-effector path in the xy-plane,
    desired and of every controller run."""
    fig, ax = plt.subplots(figsize=(5.5, 5))
    first = next(iter(runs.values()))
    t0 = first.topic(ch.T_MEASURED)["t"].to_numpy()
    ref = common.task_reference(OmegaConf.create(run_config(first)), t0)
    ax.plot(ref[:, 0], ref[:, 1], "r--", lw=1.2, label="desired")
    for ctrl, log in runs.items():
        p = _robot(log).prior_model.forward_kinematics(log.vector(ch.T_MEASURED, "q"))
        t = log.topic(ch.T_MEASURED)["t"].to_numpy()
        rmse = rmse_tracking(p, common.task_reference(OmegaConf.create(run_config(log)), t))
        theirs = thesis_value(thesis, exp, ctrl, "rmse_p")
        ax.plot(
            p[:, 0],
            p[:, 1],
            lw=0.9,
            label=f"{ctrl}: RMSE_p {1e3 * rmse:.3g} mm"
            + (f" (thesis {1e3 * theirs:.3g} mm)" if theirs is not None else ""),
        )
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)
    title(fig, f"End-effector path in the xy-plane, {exp}", "ee_path", exp, list(runs))
    return save(fig, out / f"ee_path_{exp}.png")


def base_motion(exp: str, runs: dict[str, LogData], out: Path) -> Path:
    """Figs. 6.54–6.55 / D.11–D.12: position, Euler ZYX attitude, linear and angular velocity of a floating base."""
    fig, axes = plt.subplots(2, 2, sharex=True, figsize=(10, 5.5))
    panels = [
        ("p", "position [m]"),
        ("quat", "attitude, Euler ZYX [deg]"),
        ("v", "linear velocity [m/s]"),
        ("w", "angular velocity [rad/s]"),
    ]
    for ax, (field, label) in zip(axes.ravel(), panels, strict=True):
        for i, (ctrl, log) in enumerate(runs.items()):
            t = log.topic(ch.T_BASE)["t"].to_numpy()
            y = log.vector(ch.T_BASE, field)
            y = common.quat_to_euler_deg(y) if field == "quat" else y
            axis = ("roll", "pitch", "yaw") if field == "quat" else ("x", "y", "z")
            for j, style in enumerate(("-", "--", ":")):
                ax.plot(t, y[:, j], style, color=f"C{i}", lw=0.8, label=f"{ctrl} {axis[j]}")
        ax.set_ylabel(label, fontsize=8)
        ax.legend(fontsize=6, ncol=len(runs))
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    title(fig, f"Floating base motion (inertial frame), {exp}", "base_motion", exp)
    return save(fig, out / f"base_motion_{exp}.png")


def tool_path(exp: str, runs: dict[str, LogData], out: Path, thesis: pd.DataFrame | None = None) -> Path:
    """Fig. D.9: reference and actual end-effector paths in Cartesian space (task-space runs)."""
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    first = next(iter(runs.values()))
    ref = first.vector(ch.T_REFERENCE, "p")
    ax.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1.0, label="reference")
    for ctrl, log in runs.items():
        p, _ = common.logged_tool_pose(_robot(log), log)
        rmse = rmse_tracking(p, log.vector(ch.T_REFERENCE, "p"))
        theirs = thesis_value(thesis, exp, ctrl, "rmse_p")
        ax.plot(
            p[:, 0],
            p[:, 1],
            p[:, 2],
            lw=0.8,
            label=f"{ctrl}: RMSE_p {1e3 * rmse:.3g} mm"
            + (f" (thesis {1e3 * theirs:.3g} mm)" if theirs is not None else ""),
        )
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=7)
    title(fig, f"End-effector path, {exp}", "tool_path", exp)
    return save(fig, out / f"tool_path_{exp}.png")
