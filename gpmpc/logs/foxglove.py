"""Foxglove 3-D topics of a closed-loop log: the robot's frame tree, the tool pose, its reference and path.

Topics (Foxglove's JSON schemas, frame ids from :mod:`gpmpc.logs.frames`, root ``world``):

* ``/tf`` (``foxglove.FrameTransforms``): every link frame, parent -> child, each step.
* ``/ee_pose`` (``foxglove.PoseInFrame``): the tool pose from the forward kinematics of the true joint angles.
* ``/ee_reference`` (``foxglove.PoseInFrame``): the tool reference (a pose reference as it is; a joint reference
  through the forward kinematics).
* ``/reference_path`` (``foxglove.PosesInFrame``): the whole tool reference, once at t = 0.

:class:`FoxgloveRecorder` listens to a :class:`~gpmpc.logs.writer.LogWriter`: it takes the joint angles, the
reference and the base pose from the messages of one step and writes these topics at that step's time. Their
``timestamp`` fields are the MCAP log time (the writer's epoch offset plus the simulation time).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from gpmpc.logs.frames import ROOT_FRAME, FrameTransform, PlanarFrames, UrdfFrames
from gpmpc.logs.writer import LogWriter

T_TF = "/tf"
T_EE_POSE = "/ee_pose"
T_EE_REFERENCE = "/ee_reference"
T_REFERENCE_PATH = "/reference_path"
#: Most poses in /reference_path (longer references are thinned evenly, first and last row kept).
MAX_PATH_POSES = 2000
_NS = 1_000_000_000


# ---------------------------------------------------------------------- schemas (Foxglove's layout)
def _number(description: str) -> dict[str, Any]:
    return {"type": "number", "description": description}


def _time(description: str) -> dict[str, Any]:
    return {
        "type": "object",
        "title": "time",
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": _NS - 1},
        },
        "description": description,
    }


def _vector3(description: str) -> dict[str, Any]:
    return {
        "title": "foxglove.Vector3",
        "description": description,
        "type": "object",
        "properties": {axis: _number(f"{axis} coordinate [m]") for axis in "xyz"},
    }


def _quaternion(description: str) -> dict[str, Any]:
    return {
        "title": "foxglove.Quaternion",
        "description": description,
        "type": "object",
        "properties": {c: _number(f"{c} component of the unit quaternion [-]") for c in "xyzw"},
    }


def _pose(description: str) -> dict[str, Any]:
    return {
        "title": "foxglove.Pose",
        "description": description,
        "type": "object",
        "properties": {
            "position": _vector3("position of the frame origin [m]"),
            "orientation": _quaternion("orientation of the frame"),
        },
    }


def _frame_id() -> dict[str, Any]:
    return {"type": "string", "description": "frame the pose is expressed in"}


FRAME_TRANSFORM: dict[str, Any] = {
    "title": "foxglove.FrameTransform",
    "description": "pose of a child frame in its parent frame",
    "type": "object",
    "properties": {
        "timestamp": _time("time of the transform (MCAP log time)"),
        "parent_frame_id": {"type": "string", "description": "parent frame"},
        "child_frame_id": {"type": "string", "description": "child frame"},
        "translation": _vector3("child origin in the parent frame [m]"),
        "rotation": _quaternion("child orientation in the parent frame"),
    },
}
FRAME_TRANSFORMS: dict[str, Any] = {
    "title": "foxglove.FrameTransforms",
    "description": "link frames of the robot",
    "type": "object",
    "properties": {"transforms": {"type": "array", "items": FRAME_TRANSFORM, "description": "one per link"}},
}
POSE_IN_FRAME: dict[str, Any] = {
    "title": "foxglove.PoseInFrame",
    "description": "a tool pose",
    "type": "object",
    "properties": {
        "timestamp": _time("time of the pose (MCAP log time)"),
        "frame_id": _frame_id(),
        "pose": _pose("tool pose"),
    },
}
POSES_IN_FRAME: dict[str, Any] = {
    "title": "foxglove.PosesInFrame",
    "description": "a path of tool poses",
    "type": "object",
    "properties": {
        "timestamp": _time("time of the path (MCAP log time)"),
        "frame_id": _frame_id(),
        "poses": {"type": "array", "items": _pose("tool pose"), "description": "the tool reference"},
    },
}


# ---------------------------------------------------------------------- messages
def stamp(ns: int) -> dict[str, int]:
    """Foxglove time {sec, nsec} of a time in ns since the epoch."""
    return {"sec": ns // _NS, "nsec": ns % _NS}


def _xyz(v: np.ndarray) -> dict[str, float]:
    return {"x": float(v[0]), "y": float(v[1]), "z": float(v[2])}


def _xyzw(quat: np.ndarray) -> dict[str, float]:
    """Foxglove quaternion {x, y, z, w} of a scalar-first [w, x, y, z] one."""
    return {"x": float(quat[1]), "y": float(quat[2]), "z": float(quat[3]), "w": float(quat[0])}


def pose(p: np.ndarray, quat: np.ndarray) -> dict[str, Any]:
    """Foxglove Pose of a position (3,) [m] and a quaternion [w, x, y, z] (4,)."""
    return {"position": _xyz(p), "orientation": _xyzw(quat)}


def frame_transforms(ns: int, transforms: list[FrameTransform]) -> dict[str, Any]:
    """A ``foxglove.FrameTransforms`` message, every transform stamped ``ns``."""
    t = stamp(ns)
    return {
        "transforms": [
            {
                "timestamp": t,
                "parent_frame_id": tf.parent,
                "child_frame_id": tf.child,
                "translation": _xyz(tf.translation),
                "rotation": _xyzw(tf.quat),
            }
            for tf in transforms
        ]
    }


def pose_in_frame(ns: int, p: np.ndarray, quat: np.ndarray) -> dict[str, Any]:
    """A ``foxglove.PoseInFrame`` message in the root frame."""
    return {"timestamp": stamp(ns), "frame_id": ROOT_FRAME, "pose": pose(p, quat)}


def poses_in_frame(ns: int, poses: list[tuple[np.ndarray, np.ndarray]]) -> dict[str, Any]:
    """A ``foxglove.PosesInFrame`` message in the root frame."""
    return {"timestamp": stamp(ns), "frame_id": ROOT_FRAME, "poses": [pose(p, quat) for p, quat in poses]}


def path_rows(n: int, limit: int = MAX_PATH_POSES) -> np.ndarray:
    """Indices of at most ``limit`` rows of ``n``, evenly spread, first and last included."""
    if n <= limit:
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, limit)).astype(int))


# ---------------------------------------------------------------------- recorder
class FoxgloveRecorder:
    """Writes the Foxglove topics of a closed-loop run into ``writer`` from the run's own messages.

    Args:
        writer: the open log; the recorder listens to its :meth:`~LogWriter.write` calls.
        frames: the robot's frame tree (:func:`gpmpc.logs.frames.robot_frames`).
        state_topic: topic whose ``q`` [rad] are the joint angles drawn (the true state).
        reference_topic: topic of the reference rows, {q, qd} (joint) or {p, quat} (tool pose).
        base_topic: topic of the floating-base pose {p, quat} (inertial frame); unused for a fixed base.
    A step's topics are written when the first message of a later time arrives, and by :meth:`finish`.
    """

    def __init__(
        self,
        writer: LogWriter,
        frames: PlanarFrames | UrdfFrames,
        *,
        state_topic: str,
        reference_topic: str,
        base_topic: str,
    ) -> None:
        self.writer = writer
        self.frames = frames
        self._topics = {state_topic: "state", reference_topic: "reference", base_topic: "base"}
        self._t: float | None = None
        self._pending: dict[str, Mapping[str, Any]] = {}
        writer.add_listener(self._on_message)

    def _on_message(self, topic: str, t: float, msg: Mapping[str, Any]) -> None:
        if t != self._t:
            self._flush()
            self._t = t
        role = self._topics.get(topic)
        if role is not None:
            self._pending[role] = msg

    def finish(self) -> None:
        """Write the topics of the last step (call before the writer closes)."""
        self._flush()

    def _flush(self) -> None:
        pending, self._pending = self._pending, {}
        state = pending.get("state")
        base = self._base_pose(pending.get("base"))
        if state is None or self._t is None or (self.frames.floating and base is None):
            return
        ns = self.writer.stamp(self._t)
        q = np.asarray(state["q"], dtype=float)
        self.writer.write_foreign(
            T_TF,
            self._t,
            frame_transforms(ns, self.frames.transforms(q, base)),
            "foxglove.FrameTransforms",
            FRAME_TRANSFORMS,
        )
        self.writer.write_foreign(
            T_EE_POSE,
            self._t,
            pose_in_frame(ns, *self.frames.tool_pose(q, base)),
            "foxglove.PoseInFrame",
            POSE_IN_FRAME,
        )
        ref = pending.get("reference")
        if ref is not None:
            self.writer.write_foreign(
                T_EE_REFERENCE,
                self._t,
                pose_in_frame(ns, *self._reference_pose(ref, base)),
                "foxglove.PoseInFrame",
                POSE_IN_FRAME,
            )

    def _base_pose(self, msg: Mapping[str, Any] | None) -> np.ndarray | None:
        if msg is None or not self.frames.floating:
            return None
        return np.r_[np.asarray(msg["p"], dtype=float), np.asarray(msg["quat"], dtype=float)]

    def _reference_pose(self, msg: Mapping[str, Any], base: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        if "p" in msg:  # a tool-pose reference
            return np.asarray(msg["p"], dtype=float), np.asarray(msg["quat"], dtype=float)
        return self.frames.tool_pose(np.asarray(msg["q"], dtype=float), base)

    def write_reference_path(
        self, rows: np.ndarray, reference_kind: str, nq: int, base_pose: np.ndarray | None = None
    ) -> None:
        """Write /reference_path at t = 0 from reference rows (n, ·): [p, quat] (``reference_kind`` "pose") or
        [q, qd] (joint, through the forward kinematics, a floating base held at ``base_pose``)."""
        rows = np.asarray(rows, dtype=float)[path_rows(len(rows))]
        if reference_kind == "pose":
            poses = [(r[:3], r[3:7]) for r in rows]
        else:
            poses = [self.frames.tool_pose(r[:nq], base_pose) for r in rows]
        self.writer.write_foreign(
            T_REFERENCE_PATH,
            0.0,
            poses_in_frame(self.writer.stamp(0.0), poses),
            "foxglove.PosesInFrame",
            POSES_IN_FRAME,
        )
