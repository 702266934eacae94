"""Poses of every link frame of a robot, for the Foxglove topics of :mod:`gpmpc.logs.foxglove` (numpy).

Each robot is one tree of frames rooted at ``world`` (the frame of the task-space references; the inertial
frame of a floating base). URDF robots (UR10e, space manipulator) use their model's Pinocchio forward
kinematics: one frame per URDF link, named after it, whose parent is the link's parent in the URDF, plus
world -> root link (the fixed ``base_in_world`` placement, or the measured base pose of a floating base). The
planar arm, built in code, gets world -> link1 -> link2 -> ee in the x-y plane of its equations (C.1).
Quaternions are unit, scalar first [w, x, y, z].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from gpmpc.errors import ConfigError
from gpmpc.geometry.rotations import rotation_matrix_to_quat
from gpmpc.robots.planar2 import Planar2Arm
from gpmpc.robots.rigid_body import RigidBodyModel
from gpmpc.robots.space3 import SpaceArm
from gpmpc.robots.ur10e import UR10eArm

ROOT_FRAME = "world"
_IDENTITY = np.array([1.0, 0.0, 0.0, 0.0])


@dataclass(frozen=True)
class FrameTransform:
    """Pose of ``child`` in ``parent``: translation (3,) [m] and unit quaternion [w, x, y, z] (4,)."""

    parent: str
    child: str
    translation: np.ndarray
    quat: np.ndarray


def _quat_z(angle: float) -> np.ndarray:
    return np.array([np.cos(angle / 2), 0.0, 0.0, np.sin(angle / 2)])


class PlanarFrames:
    """Frames of the 2-link planar arm (Appendix C): joint axes along z, links along their x axes."""

    floating = False

    def __init__(self, arm: Planar2Arm) -> None:
        self.model = arm.true_model
        self.tool_frame = "ee"

    def transforms(self, q: np.ndarray, base_pose: np.ndarray | None = None) -> list[FrameTransform]:
        """world -> link1 -> link2 -> ee at joint angles q (2,) [rad]."""
        l1, l2 = self.model.p.link_length
        zero = np.zeros(3)
        return [
            FrameTransform(ROOT_FRAME, "link1", zero, _quat_z(q[0])),
            FrameTransform("link1", "link2", np.array([l1, 0.0, 0.0]), _quat_z(q[1])),
            FrameTransform("link2", self.tool_frame, np.array([l2, 0.0, 0.0]), _IDENTITY.copy()),
        ]

    def tool_pose(self, q: np.ndarray, base_pose: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Tool position (3,) [m] (eq. C.1, z = 0) and orientation (about z by q1 + q2) in the world frame."""
        return np.r_[self.model.forward_kinematics(q), 0.0], _quat_z(q[0] + q[1])


class UrdfFrames:
    """Frames of a URDF arm from Pinocchio: every link, parent -> child as in the URDF tree.

    model: the arm relative to its root link; kinematics: the robot's tool kinematics in the world frame
    (``forward_kinematics(q)``, or ``forward_kinematics(q, base_pose)`` when ``floating``); root_pose: the fixed
    placement (p (3,), quat (4,)) of the root link in the world (ignored when ``floating``).
    """

    def __init__(
        self,
        model: RigidBodyModel,
        kinematics: Any,
        floating: bool,
        root_pose: tuple[np.ndarray, np.ndarray] = (np.zeros(3), _IDENTITY),
    ) -> None:
        self.pin_model = model.model
        self._data = self.pin_model.createData()
        self.kinematics = kinematics
        self.floating = floating
        self.tool_frame = model.tool_frame
        self._root_pose = (np.asarray(root_pose[0], float), np.asarray(root_pose[1], float))
        frames = self.pin_model.frames
        bodies = [i for i, f in enumerate(frames) if f.type == pin.FrameType.BODY]
        self._edges = [(self._parent_body(i), i) for i in bodies]
        roots = [i for parent, i in self._edges if parent is None]
        if len(roots) != 1:
            raise ConfigError("robot", f"the URDF of {model.urdf_path} has {len(roots)} root links, need one")
        self.root_link = frames[roots[0]].name

    def _parent_body(self, frame: int) -> int | None:
        """The BODY frame (link) the link ``frame`` hangs from, or None for the root link."""
        frames = self.pin_model.frames
        j = frames[frame].parentFrame
        while j != 0 and frames[j].type != pin.FrameType.BODY:
            j = frames[j].parentFrame
        return None if j == 0 else j

    def _root(self, base_pose: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        if not self.floating:
            return self._root_pose
        if base_pose is None:
            raise ConfigError("base_pose", "a floating-base robot's frames need the base pose [p (3); quat (4)]")
        b = np.asarray(base_pose, dtype=float)
        return b[:3], b[3:7] / np.linalg.norm(b[3:7])

    def transforms(self, q: np.ndarray, base_pose: np.ndarray | None = None) -> list[FrameTransform]:
        """world -> root link, then one transform per other link (Pinocchio frame placements at q)."""
        pin.framesForwardKinematics(self.pin_model, self._data, np.asarray(q, dtype=float))
        oMf, frames = self._data.oMf, self.pin_model.frames
        p0, quat0 = self._root(base_pose)
        out = [FrameTransform(ROOT_FRAME, self.root_link, p0.copy(), quat0.copy())]
        for parent, child in self._edges:
            if parent is None:
                continue
            rel = oMf[parent].actInv(oMf[child])
            out.append(
                FrameTransform(
                    frames[parent].name,
                    frames[child].name,
                    rel.translation.copy(),
                    rotation_matrix_to_quat(rel.rotation),
                )
            )
        return out

    def tool_pose(self, q: np.ndarray, base_pose: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Tool position (3,) [m] and quaternion (4,) in the world frame, from the robot's own kinematics."""
        if self.floating:
            return self.kinematics.forward_kinematics(q, np.concatenate(self._root(base_pose)))
        return self.kinematics.forward_kinematics(q)


def robot_frames(robot: Any) -> PlanarFrames | UrdfFrames:
    """The frame tree of a robot built by :func:`gpmpc.stages.common.build_robot`."""
    if isinstance(robot, Planar2Arm):
        return PlanarFrames(robot)
    if isinstance(robot, UR10eArm):
        kin = robot.kinematics
        return UrdfFrames(robot.true_model, kin, floating=False, root_pose=(kin.position, kin.quat))
    if isinstance(robot, SpaceArm):
        return UrdfFrames(robot.true_model.arm, robot.kinematics, floating=True)
    raise ConfigError(
        "robot.name", f"no frame tree for robot type {type(robot).__name__}", "add one to gpmpc/logs/frames.py"
    )
