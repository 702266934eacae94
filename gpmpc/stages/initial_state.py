"""The state a closed-loop run starts from: the experiment's q0 / qd0 (or a random reference's start), checked
against the robot's joint limits."""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from gpmpc.errors import ConfigError
from gpmpc.robots.limits import JointLimits

__all__ = ["checked_initial_state", "initial_state"]


def checked_initial_state(cfg: DictConfig, limits: JointLimits) -> tuple[np.ndarray, np.ndarray]:
    """:func:`initial_state`, refused outside the robot's joint limits (every QP would be infeasible from the first
    step and the run would end in QP failures)."""
    q0, qd0 = initial_state(cfg, limits.nq)
    for name, value, low, high, unit in (
        ("experiment.q0_deg", np.rad2deg(q0), np.rad2deg(limits.q_min), np.rad2deg(limits.q_max), "deg"),
        ("experiment.qd0", qd0, limits.qd_min, limits.qd_max, "rad/s"),
    ):
        outside = np.flatnonzero((value < low) | (value > high))
        if outside.size:
            j = int(outside[0])
            raise ConfigError(
                name,
                f"joint {j + 1} starts at {value[j]:.6g} {unit}, outside the robot's limits "
                f"[{low[j]:.6g}, {high[j]:.6g}] {unit}",
                "start inside the joint limits (robot.limits)",
            )
    return q0, qd0


def initial_state(cfg: DictConfig, nq: int) -> tuple[np.ndarray, np.ndarray]:
    """q0 [rad], qd0 [rad/s] of the run: the experiment's, or for a random reference family the drawn reference at
    t = 0, at rest."""
    from gpmpc.stages.random_reference import sampled_reference
    from gpmpc.trajectories.random import is_random

    if is_random(cfg.trajectory):
        q0 = sampled_reference(cfg)[1]
        if q0.shape != (nq,):
            raise ConfigError("experiment.q0_deg", f"expected {nq} values for q0_deg", "give one value per joint")
        return q0, np.zeros(nq)
    q0 = np.deg2rad(np.asarray(list(cfg.experiment.q0_deg), float))
    qd0 = np.asarray(list(cfg.experiment.get("qd0", [0.0] * nq)), float)
    if q0.shape != (nq,) or qd0.shape != (nq,):
        raise ConfigError("experiment.q0_deg", f"expected {nq} values for q0_deg and qd0", "give one value per joint")
    return q0, qd0
