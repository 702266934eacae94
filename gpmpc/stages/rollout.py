"""`gpmpc collect` and `gpmpc evaluate`: one closed-loop run of the configured controller, logged to MCAP."""

from __future__ import annotations

import errno
import math
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from hydra.utils import get_object, instantiate
from omegaconf import DictConfig

from gpmpc.closed_loop import T_BASE, T_REFERENCE, T_TRUE, run_closed_loop
from gpmpc.errors import ConfigError, MissingInputError, RunFailedError
from gpmpc.gp import load_gp
from gpmpc.logs.foxglove import FoxgloveRecorder
from gpmpc.logs.frames import robot_frames
from gpmpc.logs.writer import LogWriter
from gpmpc.stages import common
from gpmpc.stages.initial_state import checked_initial_state
from gpmpc.stages.provenance import check_gp_artifact
from gpmpc.stages.variants import check_collect_controller


def build_controller(cfg: DictConfig, robot: Any) -> tuple[Any, Any]:
    """Instantiate ``cfg.controller.mpc`` (``_target_``); GP-based controllers also get the trained GP.

    Returns (controller, gp model or None). A ConfigError of the controller names the experiment and controller."""
    try:
        return _build_controller(cfg, robot)
    except ConfigError as exc:
        where = f"experiment {cfg.experiment.name}, controller {cfg.controller.get('name')}"
        raise ConfigError(exc.field, f"{exc.problem} ({where})", exc.fix) from None


def _build_controller(cfg: DictConfig, robot: Any) -> tuple[Any, Any]:
    if "mpc" not in cfg.controller or "_target_" not in cfg.controller.mpc:
        raise ConfigError("controller.mpc._target_", "missing", "see conf/controller/*.yaml")
    ts, period = cfg.controller.mpc.get("ts"), cfg.sim.get("control_period")
    if isinstance(ts, int | float) and isinstance(period, int | float) and not math.isclose(ts, period, rel_tol=1e-9):
        raise ConfigError(  # RTI shifts the plan by one stage per control period (Algorithm 2)
            "controller.mpc.ts",
            f"{ts} s differs from sim.control_period = {period} s: the plan is shifted by one stage per period",
            "leave ts at ${sim.control_period} (set the period with sim.control_period)",
        )
    # _partial_: objects (limits, CasADi functions) are passed to the constructor as they are, not via OmegaConf
    target = str(cfg.controller.mpc._target_)
    try:  # a name under gpmpc. (gpmpc/stages/code_targets.py) that does not import is a config error, not a crash
        get_object(target)
    except (ImportError, AttributeError, ValueError) as exc:
        raise ConfigError(
            "controller.mpc._target_", f"cannot import '{target}': {exc}", "keep the _target_ of conf/controller/"
        ) from None
    make = instantiate(cfg.controller.mpc, _partial_=True)
    model_kwargs = {"limits": robot.limits, "field_prefix": "controller.mpc"}
    if cfg.controller.get("needs_model", False):  # plans with the prior dynamics object (NMPC)
        model_kwargs["prior_model"] = robot.prior_model
    if cfg.controller.mpc.get("task_space") is not None:  # pose-error cost (5.11-5.15): prior kinematics
        if getattr(robot, "kinematics", None) is None:
            raise ConfigError(
                "controller.mpc.task_space",
                f"robot {cfg.robot.name} has no tool-pose kinematics, so it cannot track a pose",
                "use a joint-space experiment (tuning.task_space=null) or a robot with a tool frame (ur10e, space3)",
            )
        model_kwargs["kinematics"] = robot.kinematics
    if not cfg.controller.get("needs_gp", False):
        return make(**model_kwargs), None
    source = str(cfg.experiment.get("gp_source", cfg.experiment.name))
    path = common.gp_source_path(cfg)
    nq = robot.limits.nq
    command = f"gpmpc collect experiment={source} && gpmpc train experiment={source} gp={cfg.gp.method}"
    fixed = cfg.experiment.get("gp_variant")  # a fixed GP (experiment.gp_variant): made by the source's own run
    if fixed is None:
        command = common.producer(cfg, "train", f"gpmpc train experiment={source} gp={cfg.gp.method}")
    elif fixed:
        command += f" paths.variant={fixed}"
    if not path.exists():
        raise MissingInputError(path, producer=command)
    gp = load_gp(path, expect_input_dim=3 * nq, expect_output_dim=nq)
    check_gp_artifact(cfg, gp, path, command)  # trained for this experiment, method and variant
    support = gp.predictive_terms().centres.shape[1]  # points the prediction sums over (M, or N for exact)
    limit = int(cfg.controller.get("max_gp_support", 200))
    if support > limit:
        raise ConfigError(
            "controller.max_gp_support",
            f"the {gp.method} GP in {path} predicts from {support} points (limit {limit}); its CasADi "
            "expression inside the OCP would be too large to build and evaluate in real time",
            "train a sparse GP (gp=svgp, gp.num_inducing ~ 20) or raise controller.max_gp_support",
        )
    if cfg.controller.mpc.get("online") is not None:  # the online dictionary's kernel is the GP's (online_gp)
        model_kwargs["gp_hyperparameters"] = {
            "lengthscales": gp.lengthscales,
            "signal_var": gp.signal_variance,
            "noise_var": gp.noise_variance,
        }
    ctrl = make(**model_kwargs, gp=gp.to_casadi(), gp_noise_var=gp.noise_variance)
    return ctrl, gp


def white_excitation(std: float, nu: int, seed: int, field: str) -> Callable[[int], np.ndarray] | None:
    """Seeded zero-mean white noise of std ``std`` on each input, or None when std == 0."""
    if std < 0:
        raise ConfigError(field, f"must be >= 0, got {std}")
    if std == 0:
        return None
    rng = np.random.default_rng([seed, 1])  # stream independent of the measurement noise
    return lambda _k: rng.normal(0.0, std, nu)


def rollout(
    cfg: DictConfig, out_path: Path, stage: str, excitation: Callable[[int], np.ndarray] | None = None
) -> dict[str, Any]:
    if out_path.is_dir():  # found before the run, not when its log is renamed into place
        raise IsADirectoryError(errno.EISDIR, "a folder stands where the run's log belongs", str(out_path))
    robot = common.build_robot(cfg)
    sim = common.build_simulator(cfg, robot)
    steps = common.n_steps(cfg, stage)
    N = common.horizon(cfg)
    q0, qd0 = checked_initial_state(cfg, robot.limits)
    ctrl, gp = build_controller(cfg, robot)
    ref = common.controller_reference(cfg, robot, ctrl, steps + N)
    gp_eval = getattr(ctrl, "gp_eval", None) if gp is not None else None
    label = f"[{stage} {cfg.experiment.name} {cfg.controller.name}]"
    common.announce_variant(cfg, stage, label)
    every = max(1, int(round(float(cfg.get("progress_every", 0.25)) * steps))) if cfg.get("progress_every") else 0

    clock = common.ProgressClock()

    def report(k: int, total: int) -> None:
        if every and (k % every == 0 or k == total):
            common.progress(f"{label} {clock.line(k, total, 'steps')}")

    # log_time on a real epoch: the run's start wall-clock time + simulation time (the reader returns the latter)
    with LogWriter(out_path, metadata=common.run_metadata(cfg, stage), time_offset_ns=time.time_ns()) as writer:
        foxglove = FoxgloveRecorder(
            writer, robot_frames(robot), state_topic=T_TRUE, reference_topic=T_REFERENCE, base_topic=T_BASE
        )
        foxglove.write_reference_path(
            ref[: steps + 1],
            getattr(ctrl, "reference_kind", "joint"),
            robot.limits.nq,
            getattr(robot, "base_initial_pose", None),
        )
        summary = run_closed_loop(
            sim=sim,
            controller=ctrl,
            prior_inverse_dynamics=robot.prior_model.inverse_dynamics,
            reference=ref,
            q0=q0,
            qd0=qd0,
            steps=steps,
            writer=writer,
            gp_eval=gp_eval,
            progress=report,
            excitation=excitation,
        )
        foxglove.finish()
        writer.add_metadata(
            "summary",
            {
                "steps": steps,
                "qp_failures": summary.failures,
                "qp_failure_share": summary.failure_share,
                "statuses": summary.statuses,
            },
        )
    med = float(np.median(summary.t_total_ms))
    share = summary.failure_share
    common.progress(
        f"{label} wrote {out_path} (median step {med:.3f} ms, {summary.failures} QP failures = "
        f"{100 * share:.1f} % of the steps)"
    )
    limit = float(cfg.get("max_qp_failure_share", 1.0))
    if share > limit:
        raise RunFailedError(out_path, share, steps, limit)
    return {"path": str(out_path), "steps": steps, "failures": summary.failures, "t_total_median_ms": med}


def run_collect(cfg: DictConfig) -> dict[str, Any]:
    check_collect_controller(cfg)
    nu = common.build_robot(cfg).limits.nq
    std = float(cfg.collect.excitation_std)
    return rollout(
        cfg, common.collect_log_path(cfg), "collect", white_excitation(std, nu, int(cfg.seed), "collect.excitation_std")
    )


def run_evaluate(cfg: DictConfig) -> dict[str, Any]:
    return rollout(cfg, common.evaluation_log_path(cfg), "evaluate")
