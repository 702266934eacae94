"""Pieces every stage shares: paths keyed by config, robot/simulator/reference construction, run metadata."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

import gpmpc
from gpmpc.errors import ConfigError
from gpmpc.resources import known_experiment
from gpmpc.robots.planar2 import Planar2Arm
from gpmpc.sim.erk4 import ERK4Simulator
from gpmpc.stages.initial_state import checked_initial_state
from gpmpc.trajectories.planar import curve_from_config, joint_reference


def _ur10e(cfg: DictConfig) -> Any:
    from gpmpc.robots.ur10e import UR10eArm  # pinocchio is imported only when a UR10e is used

    return UR10eArm.from_config(cfg)


def _space3(cfg: DictConfig) -> Any:
    from gpmpc.robots.space3 import SpaceArm

    return SpaceArm.from_config(cfg)


ROBOTS = {"planar2": Planar2Arm.from_config, "ur10e": _ur10e, "space3": _space3}
SIMULATORS = ("erk4", "pybullet", "pybullet_velocity", "ur_rtde")


# ---- paths (deterministic, keyed by experiment / method / controller / variant) ------------------
def path_variant(cfg: DictConfig, stage: str = "evaluate") -> str:
    """The suffix of ``stage``'s file stems: ``paths.variant`` when set, else derived from how the config differs
    from the experiment's defaults ("" for none; :mod:`gpmpc.stages.variants`). The same difference keys the outputs
    of another experiment a stage reads (e.g. the GP of ``experiment.gp_source``), as a chain run with the same
    overrides writes them."""
    from gpmpc.stages.variants import stage_variant

    return stage_variant(cfg, stage)


def collect_log_path(cfg: DictConfig, experiment: str | None = None) -> Path:
    exp = experiment or cfg.experiment.name
    return Path(cfg.paths.data_dir) / exp / f"collect{path_variant(cfg, 'collect')}.mcap"


def gp_artifact_path(cfg: DictConfig, experiment: str | None = None) -> Path:
    exp = experiment or cfg.experiment.name
    return Path(cfg.paths.data_dir) / exp / f"gp_{cfg.gp.method}{path_variant(cfg, 'train')}.npz"


def gp_source_path(cfg: DictConfig) -> Path:
    """The GP artifact controller=gp_mpc loads: that of ``experiment.gp_source`` at this run's train variant, or at
    ``experiment.gp_variant`` when set (e.g. "" for the GP of the source's default run, used by every seed of a
    study: its runs are keyed by ``paths.variant`` but share one GP)."""
    source = known_experiment(cfg.experiment.get("gp_source", cfg.experiment.name), "experiment.gp_source")
    fixed = cfg.experiment.get("gp_variant")
    if fixed is None:
        return gp_artifact_path(cfg, source)
    from gpmpc.stages.variants import checked_suffix

    return Path(cfg.paths.data_dir) / source / f"gp_{cfg.gp.method}{checked_suffix(fixed, 'experiment.gp_variant')}.npz"


def gp_training_log_path(cfg: DictConfig, experiment: str | None = None) -> Path:
    exp = experiment or cfg.experiment.name
    return Path(cfg.paths.data_dir) / exp / f"gp_{cfg.gp.method}{path_variant(cfg, 'train')}_training.mcap"


def evaluation_log_path(cfg: DictConfig, experiment: str | None = None, controller: str | None = None) -> Path:
    exp = experiment or cfg.experiment.name
    stem = f"{controller or cfg.controller.name}{path_variant(cfg, 'evaluate')}"
    return Path(cfg.paths.results_dir) / exp / f"{stem}.mcap"


# ---- construction ----------------------------------------------------------------------------
def build_robot(cfg: DictConfig) -> Any:
    """The configured robot: true model (simulated), prior model (controllers), limits."""
    name = cfg.robot.get("name")
    if name not in ROBOTS:
        raise ConfigError("robot.name", f"unknown robot '{name}'", f"choose one of {sorted(ROBOTS)}")
    return ROBOTS[name](cfg.robot)


def build_simulator(cfg: DictConfig, robot: Any) -> Any:
    """The configured simulator of the robot's TRUE model (sim.name: erk4 | pybullet | pybullet_velocity), or the
    real robot (sim.name: ur_rtde)."""
    s = cfg.sim
    name = s.get("name")
    common = {
        "dt": float(s.dt),
        "control_period": float(s.control_period),
        "velocity_noise_std": float(s.velocity_noise_std),
        "seed": int(cfg.seed),
    }
    if name == "erk4":
        return ERK4Simulator(robot.true_model, **common)
    if name == "ur_rtde":
        from gpmpc.sim.ur_rtde_ import URRTDEInterface

        return URRTDEInterface.from_config(s, nq=robot.limits.nq)
    if name == "pybullet_velocity":
        from gpmpc.sim.pybullet_velocity import build_from_config

        return build_from_config(s, robot, common)
    if name == "pybullet":
        from gpmpc.sim.pybullet_ import PyBulletSimulator

        urdf = getattr(robot.true_model, "urdf_path", None)
        if urdf is None:
            raise ConfigError("sim.name", f"robot '{robot.name}' has no URDF for PyBullet", "use sim=erk4")
        floating = getattr(robot, "base_initial_pose", None) is not None  # free-floating base (§6.4)
        base = (
            {
                "fixed_base": False,
                "base_position": robot.base_position,
                "base_rpy_deg": robot.base_rpy_deg,
                "base_twist": robot.true_model.base_twist,
            }
            if floating
            else {}
        )
        return PyBulletSimulator(
            urdf,
            **common,
            viscous_friction=robot.true_model.viscous_friction,
            gravity=float(robot.true_model.gravity),
            joint_names=robot.true_model.joint_names,
            **base,
        )
    raise ConfigError("sim.name", f"unknown simulator '{name}'", f"choose one of {list(SIMULATORS)}")


def n_steps(cfg: DictConfig, stage: str = "evaluate") -> int:
    """Closed-loop steps of a run: experiment.duration / t_s, or experiment.collect_duration for `collect`."""
    field = "experiment.duration"
    if stage == "collect" and cfg.experiment.get("collect_duration") is not None:
        field = "experiment.collect_duration"
    duration, ts = float(OmegaConf.select(cfg, field)), float(cfg.sim.control_period)
    if not (np.isfinite(duration) and duration > 0):
        raise ConfigError(field, f"must be a positive duration [s], got {duration}")
    if not (np.isfinite(ts) and ts > 0):
        raise ConfigError("sim.control_period", f"must be a positive sampling time [s], got {ts}")
    steps = int(round(duration / ts))
    if steps < 1:
        raise ConfigError(
            field,
            f"{duration} s is shorter than one control period (sim.control_period = {ts} s): "
            "the run would have no step",
            f"give at least {ts} s",
        )
    return steps


def horizon(cfg: DictConfig) -> int:
    return int(cfg.controller.mpc.horizon)


def trajectory_kind(cfg: DictConfig) -> str:
    """planar (task-space curve mapped to joints by IK), fourier (joint space) or trefoil3d (pose, task space)."""
    return str(trajectory_config(cfg).get("kind", "planar"))


def trajectory_config(cfg: DictConfig) -> Any:
    """The trajectory config the reference builders take: ``cfg.trajectory``, or for a random family (``kind:
    random``, gpmpc/trajectories/random.py) the ordinary config its ``seed`` draws."""
    from gpmpc.stages.random_reference import sampled_reference
    from gpmpc.trajectories.random import is_random

    if not is_random(cfg.trajectory):
        return cfg.trajectory
    return OmegaConf.create(sampled_reference(cfg)[0])


def state_reference(cfg: DictConfig, robot: Any, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Times (steps+1,) and the joint-space state reference (steps+1, 2 nq) sampled at t_s."""
    t = np.arange(steps + 1) * float(cfg.sim.control_period)
    kind = trajectory_kind(cfg)
    if kind == "planar":
        curve = curve_from_config(trajectory_config(cfg))
        return t, joint_reference(curve, robot.prior_model, t, elbow=robot.ik_elbow)
    if kind == "fourier":
        from gpmpc.trajectories.fourier import FourierTrajectory

        q0, _ = checked_initial_state(cfg, robot.limits)
        return t, FourierTrajectory.from_config(trajectory_config(cfg), q0=q0).joint_state_reference(t)
    raise ConfigError(
        "trajectory.kind",
        f"'{kind}' is not a joint-space reference",
        "joint-space controllers need trajectory kind planar or fourier",
    )


def controller_reference(cfg: DictConfig, robot: Any, ctrl: Any, steps: int) -> np.ndarray:
    """Rows r_0..r_steps the controller tracks: [q, qd] for joint-space controllers, [p, quaternion] of the tool
    frame for task-space ones (``ctrl.reference_kind == "pose"``)."""
    if getattr(ctrl, "reference_kind", "joint") == "pose":
        return pose_reference(cfg, robot, steps)
    return state_reference(cfg, robot, steps)[1]


def pose_reference(cfg: DictConfig, robot: Any, steps: int) -> np.ndarray:
    """Tool-frame pose reference (steps+1, 7) = [p (3) [m], unit quaternion (4) [w, x, y, z]] sampled at t_s,
    blended from the initial pose FK(q0) (5.18, SLERP 5.24)."""
    from gpmpc.trajectories.pose import POSE_KINDS, PoseReference

    kind = trajectory_kind(cfg)
    if kind not in POSE_KINDS:
        raise ConfigError(
            "trajectory.kind",
            f"'{kind}' is not a pose reference",
            f"task-space controllers need a pose trajectory (kind: one of {POSE_KINDS})",
        )
    t = np.arange(steps + 1) * float(cfg.sim.control_period)
    q0, _ = checked_initial_state(cfg, robot.limits)
    p0, quat0 = initial_tool_pose(robot, q0)
    pos, quat, _ = PoseReference.from_config(trajectory_config(cfg)).sample(t, np.asarray(p0), np.asarray(quat0))
    return np.hstack([pos, quat])


def initial_tool_pose(robot: Any, q0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tool position (3,) and quaternion (4,) at q0 in the frame of the pose references (a floating base at its
    initial pose ``robot.base_initial_pose``, eq. 5.46)."""
    kin = robot.kinematics
    if getattr(kin, "base_params", 0):
        return kin.forward_kinematics(q0, robot.base_initial_pose)
    return kin.forward_kinematics(q0)


def quat_to_euler_deg(quat: np.ndarray) -> np.ndarray:
    """Unit quaternions (T, 4) [w, x, y, z] -> Euler ZYX angles (T, 3) [roll, pitch, yaw] in degrees (A.1)."""
    from gpmpc.geometry.rotations import quat_to_euler_zyx

    return np.rad2deg(quat_to_euler_zyx(np.asarray(quat, float)))


def logged_tool_pose(robot: Any, log: Any) -> tuple[np.ndarray, np.ndarray]:
    """Tool positions (T, 3) [m] and Euler ZYX angles (T, 3) [deg] at the measured joint angles of a run log (with
    the logged base pose /base/state of a floating base)."""
    from gpmpc import closed_loop as ch

    base = None
    if ch.T_BASE in log.topics:
        base = np.hstack([log.vector(ch.T_BASE, "p"), log.vector(ch.T_BASE, "quat")])
    return tool_pose_euler_deg(robot, log.vector(ch.T_MEASURED, "q"), base)


def tool_pose_euler_deg(
    robot: Any, q: np.ndarray, base_pose: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """World-frame tool positions (T, 3) [m] and Euler ZYX angles (T, 3) [deg] of joint angles q (T, nq) (prior
    kinematics = true kinematics: the models differ in inertia and friction only). A floating base needs its
    logged pose base_pose (T, 7) = [r_s, Q_s] at the same instants (5.46)."""
    q = np.asarray(q, float)
    if getattr(robot.kinematics, "base_params", 0):
        if base_pose is None or np.shape(base_pose)[0] != q.shape[0]:
            raise ConfigError(
                "robot.name",
                f"'{robot.name}' has a floating base: its tool pose needs the logged base pose at every sample",
                "evaluate with a simulator that logs /base/state",
            )
        poses = [robot.kinematics.forward_kinematics(qk, bk) for qk, bk in zip(q, np.asarray(base_pose), strict=True)]
    else:
        poses = [robot.kinematics.forward_kinematics(qk) for qk in q]
    p = np.array([pk for pk, _ in poses])
    return p, quat_to_euler_deg(np.array([ok for _, ok in poses]))


def task_reference(cfg: DictConfig, t: np.ndarray) -> np.ndarray:
    """End-effector position reference (len(t), 2) of a planar experiment."""
    return curve_from_config(trajectory_config(cfg)).position(t)


def git_commit() -> str:
    """The commit of the code that runs, "+dirty" when tracked files differ from it ("unknown" outside a clone)."""
    here = Path(__file__).resolve().parent
    try:
        head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, cwd=here)
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            cwd=here,
        )
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    commit = head.stdout.strip()
    if not commit or head.returncode != 0:
        return "unknown"
    return commit + ("+dirty" if dirty.returncode == 0 and dirty.stdout.strip() else "")


def run_metadata(cfg: DictConfig, stage: str) -> dict[str, dict[str, Any]]:
    """MCAP metadata record: resolved config, package version, git commit, seed, the output variant and the config
    leaves that differ from the experiment's defaults (no wall-clock values)."""
    from gpmpc.stages.variants import stage_diff

    key = {"collect": "collect", "train": "train"}.get(stage, "evaluate")
    return {
        "run": {
            "stage": stage,
            "experiment": str(cfg.experiment.name),
            "config": OmegaConf.to_container(cfg, resolve=True),
            "gpmpc_version": gpmpc.__version__,
            "git_commit": git_commit(),
            "seed": int(cfg.seed),
            "variant": path_variant(cfg, key),
            "config_diff": stage_diff(cfg, key),
        }
    }


def producer(cfg: DictConfig, stage: str, command: str) -> str:
    """``command`` (the stage command that writes an input) and the settings that key its variant, so that a
    missing-input fix names the run to make, e.g. "gpmpc train experiment=x gp=svgp + this run's overrides (variant
    _cfg0a1b2c3d: seed=1)"."""
    from gpmpc.stages.variants import explicit_variant, stage_diff

    if explicit_variant(cfg):
        return f"{command} paths.variant={explicit_variant(cfg)}"
    diff = stage_diff(cfg, stage)
    if not diff:
        return command
    shown = ", ".join(f"{k}={v}" for k, v in list(diff.items())[:6]) + (" ..." if len(diff) > 6 else "")
    return f"{command} + this run's overrides (variant {path_variant(cfg, stage)}: {shown})"


def announce_variant(cfg: DictConfig, stage: str, label: str) -> None:
    """Say on stderr why a run writes to a variant path (the leaves that differ from the experiment's defaults)."""
    from gpmpc.stages.variants import explicit_variant, stage_diff

    diff = stage_diff(cfg, stage)
    if diff and not explicit_variant(cfg):
        shown = ", ".join(f"{k}={v}" for k, v in list(diff.items())[:6]) + (" ..." if len(diff) > 6 else "")
        progress(
            f"{label} config differs from the experiment's defaults ({shown}): outputs keyed by variant "
            f"'{path_variant(cfg, stage)}' (set paths.variant to name it)"
        )


def progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _clock(seconds: float) -> str:
    seconds = max(0.0, seconds)
    return f"{int(seconds // 3600)}:{int(seconds % 3600 // 60):02d}:{int(seconds % 60):02d}"


class ProgressClock:
    """Elapsed time and ETA of a long loop, the ETA extrapolating the mean rate so far."""

    def __init__(self) -> None:
        self.start = time.perf_counter()

    def elapsed(self) -> float:
        return time.perf_counter() - self.start

    def line(self, done: int, total: int, unit: str) -> str:
        """``" 42% (420/1000 steps), elapsed 0:01:02, ETA 0:01:25"``."""
        elapsed = self.elapsed()
        eta = f"ETA {_clock(elapsed * (total - done) / done)}" if done > 0 else "ETA -"
        return f"{100 * done // max(total, 1):3d}% ({done}/{total} {unit}), elapsed {_clock(elapsed)}, {eta}"
