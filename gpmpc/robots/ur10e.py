"""UR10e 6-DOF arm of thesis §6.2: true model (simulated) and prior model (controllers) from committed URDFs.

The true model is data/robots/ur10e.urdf plus the viscous friction F_v of §6.2; the prior model is
data/robots/ur10e_prior.urdf (last link's mass and inertia of Table 6.8, about doubled) without friction.
Limits: Table 6.7 (q, qd, tau) and Table 6.10 (qdd). Same shape as :class:`gpmpc.robots.planar2.Planar2Arm`.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.robots.config_fields import joint_vector, resolve_urdf
from gpmpc.robots.limits import JointLimits
from gpmpc.robots.rigid_body import RigidBodyModel
from gpmpc.robots.world_frame import WorldFrameKinematics

URDF_PRODUCER = "python tools/write_ur10e_urdf.py <ur10e_parameters.yaml> --out data/robots"


def _urdf(cfg: Any, key: str) -> Path:
    return resolve_urdf(cfg, key, URDF_PRODUCER, "data/robots/ur10e.urdf")


@dataclass(frozen=True)
class UR10eArm:
    """The robot as an experiment sees it: true model (simulated), prior model (controllers), limits, torque bounds.

    Attributes:
        name: robot name from the config.
        true_model: URDF true model with viscous friction F_v [N m s/rad].
        prior_model: URDF prior model (Table 6.8), no friction; gravity ``robot.prior_gravity`` (default
            ``robot.gravity``; 0 for the lab robot, whose controller compensates gravity, §6.3).
        limits: symmetric joint limits q [rad], qd [rad/s], qdd [rad/s^2].
        tau_max: (6,) symmetric torque bounds [N m] (Table 6.7).
        kinematics: the prior tool kinematics in the world frame of the task-space references (base_in_world).
    """

    name: str
    true_model: RigidBodyModel
    prior_model: RigidBodyModel
    limits: JointLimits
    tau_max: np.ndarray
    kinematics: WorldFrameKinematics | None = None

    @property
    def nq(self) -> int:
        return self.true_model.nq

    @classmethod
    def from_config(cls, cfg: Any) -> UR10eArm:
        """Build from a ``robot`` config node (conf/robot/ur10e.yaml)."""
        tool = str(cfg.get("tool_frame", "tool0"))
        gravity = float(cfg.get("gravity", 9.81))
        prior_gravity = cfg.get("prior_gravity")  # §6.3: g = 0 in the prior when the robot compensates gravity
        prior_gravity = gravity if prior_gravity is None else float(prior_gravity)
        if not (np.isfinite(prior_gravity) and prior_gravity >= 0):
            raise ConfigError(
                "robot.prior_gravity",
                f"must be a finite magnitude >= 0, got {prior_gravity}",
                "use 0 (the robot compensates gravity), or null for robot.gravity",
            )
        prune = float(cfg.get("sx_prune_tol", 0.0))
        true_urdf, prior_urdf = _urdf(cfg, "urdf_true"), _urdf(cfg, "urdf_prior")
        prior = RigidBodyModel(prior_urdf, tool_frame=tool, gravity=prior_gravity, sx_prune_tol=prune)
        n = prior.nq
        fv = joint_vector(cfg.get("viscous_friction"), "robot.viscous_friction", n, positive=False)
        true = RigidBodyModel(true_urdf, tool_frame=tool, gravity=gravity, viscous_friction=fv, sx_prune_tol=prune)
        if true.joint_names != prior.joint_names:
            raise ConfigError(
                "robot.urdf_prior",
                f"joints {prior.joint_names} differ from the true model's {true.joint_names}",
                "both URDFs must describe the same kinematic chain",
            )
        lim = cfg.get("limits")
        if lim is None:
            raise ConfigError("robot.limits", "missing", "give q_max, qd_max and qdd_max, one value per joint")
        limits = JointLimits.symmetric(lim.get("q_max"), lim.get("qd_max"), lim.get("qdd_max"))
        if limits.nq != n:
            raise ConfigError("robot.limits", f"{limits.nq} joints, the URDF has {n}", "give one value per joint")
        base = cfg.get("base_in_world") or {}
        kin = WorldFrameKinematics(prior, base.get("position", [0.0, 0.0, 0.0]), base.get("rpy_deg", [0.0, 0.0, 0.0]))
        return cls(
            name=str(cfg.get("name", "ur10e")),
            true_model=true,
            prior_model=prior,
            limits=limits,
            tau_max=joint_vector(cfg.get("tau_max"), "robot.tau_max", n, positive=True),
            kinematics=kin,
        )
