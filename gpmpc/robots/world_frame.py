"""Tool-frame kinematics expressed in a world frame in which the robot base is placed (T_world_base)."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from gpmpc.geometry.placement import placement_from_config
from gpmpc.geometry.rotations import ca_quat_product, quat_product, quat_to_rotation_matrix


class WorldFrameKinematics:
    """h^e(q) in the world frame: p_w = t + R p_b(q), quat_w = quat_base (x) quat_b(q) (2.20 composed with the
    fixed base placement).

    model: object with ``forward_kinematics(q) -> (p, quat)`` and ``casadi_forward_kinematics()`` in its base frame;
    position: base origin in the world [m]; rpy_deg: base orientation as Euler ZYX [roll, pitch, yaw] [deg].
    """

    def __init__(self, model: Any, position, rpy_deg) -> None:
        example = "e.g. base_in_world: {position: [0, 0, 1.0], rpy_deg: [0, 0, 180]}"
        self.position, self.quat = placement_from_config(position, rpy_deg, "robot.base_in_world", example)
        self.model = model
        self.nq = model.nq
        self.R = quat_to_rotation_matrix(self.quat)

    def forward_kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tool position (3,) [m] and unit quaternion (4,) [w, x, y, z] in the world frame."""
        p, quat = self.model.forward_kinematics(q)
        return self.position + self.R @ np.asarray(p), quat_product(self.quat, np.asarray(quat))

    def casadi_forward_kinematics(self, name: str = "fk_world") -> ca.Function:
        """CasADi SX function q (nq,1) -> (p (3,1), quat (4,1)) in the world frame."""
        fk = self.model.casadi_forward_kinematics()
        q = ca.SX.sym("q", self.nq)
        p, quat = fk(q)
        pw = ca.DM(self.position) + ca.mtimes(ca.DM(self.R), p)
        return ca.Function(name, [q], [pw, ca_quat_product(ca.DM(self.quat), quat)], ["q"], ["p", "quat"])
