"""End-effector pose reference of thesis §6.2.2: 3-D trefoil knot (6.6) with a fixed orientation r^Θ.

Position blended from the initial end-effector position by (5.18)/(5.23), orientation by SLERP (5.24).
Quaternions are scalar first [w, x, y, z] (see gpmpc.geometry.rotations).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.geometry.rotations import euler_zyx_to_quat, quat_normalize
from gpmpc.trajectories.blending import Blend, blend_from_config, blend_linear, blend_orientation, require


class PoseSample(NamedTuple):
    """Pose reference samples: position (T, 3) [m], unit quaternion (T, 4) [w, x, y, z], velocity (T, 3) [m/s]."""

    position: np.ndarray
    quaternion: np.ndarray
    velocity: np.ndarray


@dataclass(frozen=True, eq=False)
class Trefoil3D:
    """3-D trefoil knot (6.6): a [sin wt + 2 sin 2wt, cos wt - 2 cos 2wt, -3 sin 3wt] + centre.

    ``a``: amplitude [m] (thesis 0.1); ``omega``: angular frequency w [rad/s] (0.25); ``centre``: x_bar (3,) [m].
    """

    a: float
    omega: float
    centre: np.ndarray

    def __post_init__(self) -> None:
        c = np.asarray(self.centre, float)
        if c.shape != (3,):
            raise ConfigError("trajectory.centre", f"expected 3 values, got shape {c.shape}", "e.g. [0.2, 0.7, 1.3]")
        object.__setattr__(self, "centre", c)

    def position(self, t: np.ndarray) -> np.ndarray:
        """r^p(t) (T, 3) [m] at times t (T,) [s], (6.6)."""
        w = self.omega * np.atleast_1d(np.asarray(t, float))
        p = np.stack([np.sin(w) + 2 * np.sin(2 * w), np.cos(w) - 2 * np.cos(2 * w), -3 * np.sin(3 * w)], -1)
        return self.a * p + self.centre

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """d r^p / dt (T, 3) [m/s]."""
        w, om = self.omega * np.atleast_1d(np.asarray(t, float)), self.omega
        v = np.stack([np.cos(w) + 4 * np.cos(2 * w), -np.sin(w) + 4 * np.sin(2 * w), -9 * np.cos(3 * w)], -1)
        return self.a * om * v


@dataclass(frozen=True, eq=False)
class PoseReference:
    """Desired pose r^e(t) = [r^p(t), r^o]: trefoil position and fixed unit quaternion ``orientation`` (4,).

    ``blend``: position/orientation blending from the initial pose (thesis Table 6.12: T_b = 10 s), None for none.
    """

    curve: Trefoil3D
    orientation: np.ndarray
    blend: Blend | None = None

    def __post_init__(self) -> None:
        q = np.asarray(self.orientation, float)
        if q.shape != (4,):
            raise ConfigError("trajectory.orientation", f"expected a quaternion (4,), got {q.shape}", "[w, x, y, z]")
        object.__setattr__(self, "orientation", quat_normalize(q))

    def target(self, t: np.ndarray) -> PoseSample:
        """Unblended reference r^e(t) at times t (T,) [s]."""
        t = np.atleast_1d(np.asarray(t, float))
        quat = np.broadcast_to(self.orientation, (t.shape[0], 4)).copy()
        return PoseSample(self.curve.position(t), quat, self.curve.velocity(t))

    def sample(self, t: np.ndarray, p0: np.ndarray, quat0: np.ndarray) -> PoseSample:
        """Blended reference from the initial pose p0 (3,) [m], quat0 (4,) at times t (T,) [s].

        Position (5.18), velocity (5.23), quaternion by shortest-path SLERP (5.24) (keeps quat0's sign, so after T_b
        the quaternion may be -orientation, the same rotation). Without blend this is :meth:`target`.
        """
        ref = self.target(t)
        if self.blend is None:
            return ref
        t = np.atleast_1d(np.asarray(t, float))
        p0 = np.asarray(p0, float)
        if p0.shape != (3,):
            raise ConfigError("p0", f"expected shape (3,), got {p0.shape}", "initial end-effector position [m]")
        pos, vel = blend_linear(t, p0, ref.position, ref.velocity, self.blend)
        quat = blend_orientation(t, quat_normalize(np.asarray(quat0, float)), self.orientation, self.blend)
        return PoseSample(pos, quat, vel)

    @classmethod
    def from_config(cls, cfg: Any) -> PoseReference:
        """From a ``kind: trefoil3d`` group (conf/trajectory/trefoil3d.yaml).

        Keys: a [m], omega [rad/s], centre (3,) [m], orientation_euler_zyx_deg [phi, theta, psi] [deg], blending.
        """
        field = "trajectory"
        if cfg.get("kind") != "trefoil3d":
            raise ConfigError(f"{field}.kind", f"expected 'trefoil3d', got '{cfg.get('kind')}'",
                              "use conf/trajectory/trefoil3d.yaml or set kind: trefoil3d")
        curve = Trefoil3D(float(require(cfg, "a", field)), float(require(cfg, "omega", field)),
                          np.asarray(require(cfg, "centre", field), float))
        euler = np.deg2rad(np.asarray(require(cfg, "orientation_euler_zyx_deg", field), float))
        if euler.shape != (3,):
            raise ConfigError(f"{field}.orientation_euler_zyx_deg", f"expected 3 angles, got {euler.shape}",
                              "give [roll, pitch, yaw] in degrees")
        return cls(curve, euler_zyx_to_quat(euler), blend_from_config(cfg.get("blending"), f"{field}.blending"))
