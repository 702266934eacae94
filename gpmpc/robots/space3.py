"""Free-floating space manipulator of thesis §6.4: satellite base + 3-DOF anthropomorphic arm (Tables 6.16-6.18).

The true model is data/robots/space3.urdf with the viscous friction F_v of Table 6.18; the prior model is the same
URDF without friction (the only model mismatch of §6.4). Both are zero-momentum reduced models
(:class:`~gpmpc.robots.free_floating.FreeFloatingModel`, eqs. 5.39-5.42). Same shape as
:class:`gpmpc.robots.ur10e.UR10eArm`; ``kinematics`` maps the tool pose to the inertial frame with the base pose
as a parameter (5.46).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.geometry.placement import placement_from_config
from gpmpc.geometry.rotations import (
    ca_quat_product,
    ca_quat_to_rotation_matrix,
    quat_normalize,
    quat_product,
    quat_to_rotation_matrix,
)
from gpmpc.robots.config_fields import joint_vector, resolve_urdf
from gpmpc.robots.free_floating import URDF_PRODUCER, FreeFloatingModel
from gpmpc.robots.limits import JointLimits

BASE_PARAMS = 7  # base pose parameter [p (3) [m]; quat (4) [w, x, y, z]]
BASE_INITIAL_EXAMPLE = "e.g. base_initial: {position: [0, 0, 1.0], rpy_deg: [90, 0, 0]}"


class FloatingBaseKinematics:
    """Tool pose in the inertial frame, T_e^I = T_b^I(p_b, Q_b) T_e^b(q) (5.46), base pose as a parameter.

    For task-space MPC the base pose is held constant over the horizon and passed as a stage parameter
    (``base_params`` = 7 values [p_b (3) [m]; Q_b (4) unit, w, x, y, z]). ``position``/``rpy_deg`` (Euler ZYX
    [roll, pitch, yaw] [deg]) give a default base pose (the initial one, Table 6.20), used when no pose is passed
    and by :meth:`casadi_forward_kinematics` (q only: the base frozen at the default pose).

    model: object with ``forward_kinematics(q)`` and ``casadi_forward_kinematics()`` in the BASE frame.
    """

    base_params = BASE_PARAMS

    def __init__(self, model: Any, position=(0.0, 0.0, 0.0), rpy_deg=(0.0, 0.0, 0.0)) -> None:
        t, quat = placement_from_config(position, rpy_deg, "robot.base_initial", BASE_INITIAL_EXAMPLE)
        self.model = model
        self.nq = model.nq
        self.default_base_pose = np.r_[t, quat]

    def _base(self, base_pose: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        b = self.default_base_pose if base_pose is None else np.asarray(base_pose, dtype=float).reshape(-1)
        if b.shape != (BASE_PARAMS,) or not np.all(np.isfinite(b)):
            raise ConfigError(
                "base_pose",
                f"need {BASE_PARAMS} finite values [p (3); quat (4)], got shape {b.shape}",
                "pass [x, y, z, w, qx, qy, qz] of the base in the inertial frame",
            )
        return b[:3], quat_normalize(b[3:])

    def forward_kinematics(self, q: np.ndarray, base_pose: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Tool position (3,) [m] and quaternion (4,) [w, x, y, z] in the inertial frame (5.46).

        base_pose: (7,) [p_b; Q_b] of the base in the inertial frame; None = the default (initial) pose.
        """
        pb, Qb = self._base(base_pose)
        p, quat = self.model.forward_kinematics(q)
        return pb + quat_to_rotation_matrix(Qb) @ np.asarray(p), quat_product(Qb, np.asarray(quat))

    def casadi_forward_kinematics_param(self, name: str = "fk_inertial") -> ca.Function:
        """CasADi SX function (q (nq,1), base (7,1) = [p_b; Q_b]) -> (p (3,1), quat (4,1)) inertial (5.46).

        Q_b must be a unit quaternion (it is not renormalised inside)."""
        fk = self.model.casadi_forward_kinematics()
        q, base = ca.SX.sym("q", self.nq), ca.SX.sym("base", BASE_PARAMS)
        p, quat = fk(q)
        Qb = base[3:]
        pw = base[:3] + ca.mtimes(ca_quat_to_rotation_matrix(Qb), p)
        return ca.Function(name, [q, base], [pw, ca_quat_product(Qb, quat)], ["q", "base"], ["p", "quat"])

    def casadi_forward_kinematics(self, name: str = "fk_inertial_default") -> ca.Function:
        """CasADi SX function q (nq,1) -> (p (3,1), quat (4,1)) inertial, base frozen at the default pose."""
        f = self.casadi_forward_kinematics_param()
        q = ca.SX.sym("q", self.nq)
        p, quat = f(q, ca.DM(self.default_base_pose))
        return ca.Function(name, [q], [p, quat], ["q"], ["p", "quat"])


@dataclass(frozen=True)
class SpaceArm:
    """The space manipulator as an experiment sees it (same fields as :class:`~gpmpc.robots.ur10e.UR10eArm`).

    Attributes:
        name: robot name from the config.
        true_model: reduced free-floating model with viscous friction F_v [N m s/rad] (Table 6.18).
        prior_model: the same model without friction.
        limits: symmetric joint limits q [rad], qd [rad/s], qdd [rad/s^2] (Table 6.18).
        tau_max: (nq,) symmetric torque bounds [N m].
        kinematics: inertial tool kinematics with the base pose as a parameter (5.46); default = initial pose.
        base_initial_pose: (7,) initial base pose [p [m]; quat [w, x, y, z]] in the inertial frame (Table 6.20).
        base_position: (3,) initial base position [m]; base_rpy_deg: (3,) its Euler ZYX [roll, pitch, yaw] [deg]
            (the config values, for a simulator placing the base).
    """

    name: str
    true_model: FreeFloatingModel
    prior_model: FreeFloatingModel
    limits: JointLimits
    tau_max: np.ndarray
    kinematics: FloatingBaseKinematics
    base_initial_pose: np.ndarray
    base_position: np.ndarray
    base_rpy_deg: np.ndarray

    @property
    def nq(self) -> int:
        return self.true_model.nq

    @classmethod
    def from_config(cls, cfg: Any) -> SpaceArm:
        """Build from a ``robot`` config node (conf/robot/space3.yaml)."""
        urdf = resolve_urdf(cfg, "urdf", URDF_PRODUCER, "data/robots/space3.urdf")
        tool = str(cfg.get("tool_frame", "ee"))
        prune = float(cfg.get("sx_prune_tol", 0.0))
        prior = FreeFloatingModel(urdf, tool_frame=tool, sx_prune_tol=prune)
        n = prior.nq
        fv = joint_vector(cfg.get("viscous_friction"), "robot.viscous_friction", n, positive=False)
        true = FreeFloatingModel(urdf, tool_frame=tool, viscous_friction=fv, sx_prune_tol=prune)
        lim = cfg.get("limits")
        if lim is None:
            raise ConfigError("robot.limits", "missing", "give q_max, qd_max and qdd_max, one value per joint")
        q_max, qd_max, qdd_max = (
            joint_vector(lim.get(k), f"robot.limits.{k}", n, positive=True) for k in ("q_max", "qd_max", "qdd_max")
        )
        limits = JointLimits.symmetric(q_max, qd_max, qdd_max)
        base = cfg.get("base_initial") or {}
        position, rpy_deg = base.get("position", [0.0, 0.0, 0.0]), base.get("rpy_deg", [0.0, 0.0, 0.0])
        kin = FloatingBaseKinematics(prior, position, rpy_deg)
        return cls(
            name=str(cfg.get("name", "space3")),
            true_model=true,
            prior_model=prior,
            limits=limits,
            tau_max=joint_vector(cfg.get("tau_max"), "robot.tau_max", n, positive=True),
            kinematics=kin,
            base_initial_pose=kin.default_base_pose.copy(),
            base_position=np.asarray(list(position), dtype=float),
            base_rpy_deg=np.asarray(list(rpy_deg), dtype=float),
        )
