"""Pieces every stage shares: paths keyed by config, robot/simulator/reference construction, run metadata."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

import gpmpc
from gpmpc.errors import ConfigError
from gpmpc.robots.planar2 import Planar2Arm
from gpmpc.sim.erk4 import ERK4Simulator
from gpmpc.trajectories.planar import curve_from_config, joint_reference

ROBOTS = {"planar2": Planar2Arm.from_config}


# ---- paths (deterministic, keyed by experiment / method / controller / variant) ------------------
def _variant(cfg: DictConfig) -> str:
    return str(cfg.paths.get("variant", "") or "")


def collect_log_path(cfg: DictConfig, experiment: str | None = None) -> Path:
    return Path(cfg.paths.data_dir) / (experiment or cfg.experiment.name) / f"collect{_variant(cfg)}.mcap"


def gp_artifact_path(cfg: DictConfig, experiment: str | None = None) -> Path:
    return Path(cfg.paths.data_dir) / (experiment or cfg.experiment.name) / f"gp_{cfg.gp.method}{_variant(cfg)}.npz"


def gp_training_log_path(cfg: DictConfig, experiment: str | None = None) -> Path:
    exp = experiment or cfg.experiment.name
    return Path(cfg.paths.data_dir) / exp / f"gp_{cfg.gp.method}{_variant(cfg)}_training.mcap"


def evaluation_log_path(cfg: DictConfig, experiment: str | None = None, controller: str | None = None) -> Path:
    exp = experiment or cfg.experiment.name
    return Path(cfg.paths.results_dir) / exp / f"{controller or cfg.controller.name}{_variant(cfg)}.mcap"


# ---- construction ----------------------------------------------------------------------------
def build_robot(cfg: DictConfig) -> Planar2Arm:
    name = cfg.robot.get("name")
    if name not in ROBOTS:
        raise ConfigError("robot.name", f"unknown robot '{name}'", f"choose one of {sorted(ROBOTS)}")
    return ROBOTS[name](cfg.robot)


def build_simulator(cfg: DictConfig, robot: Planar2Arm) -> ERK4Simulator:
    s = cfg.sim
    if s.get("name") != "erk4":
        raise ConfigError("sim.name", f"unknown simulator '{s.get('name')}'", "use sim=erk4")
    return ERK4Simulator(robot.true_model, dt=float(s.dt), control_period=float(s.control_period),
                         velocity_noise_std=float(s.velocity_noise_std), seed=int(cfg.seed))


def n_steps(cfg: DictConfig) -> int:
    duration, ts = float(cfg.experiment.duration), float(cfg.sim.control_period)
    if duration <= 0:
        raise ConfigError("experiment.duration", f"must be positive, got {duration}")
    return int(round(duration / ts))


def horizon(cfg: DictConfig) -> int:
    return int(cfg.controller.mpc.horizon)


def state_reference(cfg: DictConfig, robot: Planar2Arm, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Times (steps+1,) and the joint-space state reference (steps+1, 2 nq) sampled at t_s."""
    t = np.arange(steps + 1) * float(cfg.sim.control_period)
    curve = curve_from_config(cfg.trajectory)
    return t, joint_reference(curve, robot.prior_model, t, elbow=robot.ik_elbow)


def task_reference(cfg: DictConfig, t: np.ndarray) -> np.ndarray:
    return curve_from_config(cfg.trajectory).position(t)


def initial_state(cfg: DictConfig, nq: int) -> tuple[np.ndarray, np.ndarray]:
    q0 = np.deg2rad(np.asarray(list(cfg.experiment.q0_deg), float))
    qd0 = np.asarray(list(cfg.experiment.get("qd0", [0.0] * nq)), float)
    if q0.shape != (nq,) or qd0.shape != (nq,):
        raise ConfigError("experiment.q0_deg", f"expected {nq} values for q0_deg and qd0", "give one value per joint")
    return q0, qd0


def git_commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() or "unknown"
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def run_metadata(cfg: DictConfig, stage: str) -> dict[str, dict[str, Any]]:
    """MCAP metadata record: resolved config, package version, git commit, seed (no wall-clock values)."""
    return {
        "run": {
            "stage": stage,
            "experiment": str(cfg.experiment.name),
            "config": OmegaConf.to_container(cfg, resolve=True),
            "gpmpc_version": gpmpc.__version__,
            "git_commit": git_commit(),
            "seed": int(cfg.seed),
        }
    }


def progress(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)
