"""End-effector pose references: the 3-D trefoil knot (6.6) of thesis §6.2.2 with a fixed orientation r^Θ, and the
spatial Lissajous curve (D.1) of Appendix D.2 (position only: the orientation reference holds the initial one).

Position blended from the initial end-effector position by (5.18)/(5.23), orientation by SLERP (5.24).
Quaternions are scalar first [w, x, y, z] (see gpmpc.geometry.rotations).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, NamedTuple, Protocol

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
class Lissajous3D:
    """Spatial Lissajous curve (D.1): a [sin wt, sin(n wt + phi), sin(m wt + psi)] + centre.

    ``a`` [m] (thesis 0.1), ``omega`` w [rad/s] (0.1), frequency ratios ``n`` (1) and ``m`` (1/2), phases ``phi``
    (pi/2) and ``psi`` (pi) [rad]; ``centre`` (3,) [m] or None: the initial end-effector position (the thesis does
    not state the centre; None puts the curve around where the arm starts, §D.2.1).
    """

    a: float
    omega: float
    n: float
    m: float
    phi: float
    psi: float
    centre: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.centre is not None:
            c = np.asarray(self.centre, float)
            if c.shape != (3,):
                raise ConfigError(
                    "trajectory.centre",
                    f"expected 3 values or null, got shape {c.shape}",
                    "e.g. [0.7, -1.1, 1.0], or null for the initial end-effector position",
                )
            object.__setattr__(self, "centre", c)

    def _centre(self) -> np.ndarray:
        if self.centre is None:
            raise ConfigError(
                "trajectory.centre",
                "null centre needs the initial end-effector position",
                "sample through PoseReference.sample(t, p0, quat0)",
            )
        return self.centre

    def position(self, t: np.ndarray) -> np.ndarray:
        """r^p(t) (T, 3) [m] (D.1)."""
        w = self.omega * np.atleast_1d(np.asarray(t, float))
        p = np.stack([np.sin(w), np.sin(self.n * w + self.phi), np.sin(self.m * w + self.psi)], -1)
        return self.a * p + self._centre()

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """d r^p / dt (T, 3) [m/s]."""
        w, om = self.omega * np.atleast_1d(np.asarray(t, float)), self.omega
        v = np.stack([np.cos(w), self.n * np.cos(self.n * w + self.phi), self.m * np.cos(self.m * w + self.psi)], -1)
        return self.a * om * v


class PositionCurve(Protocol):
    """A position reference: r^p(t) and its time derivative, (T, 3) each."""

    def position(self, t: np.ndarray) -> np.ndarray: ...

    def velocity(self, t: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True, eq=False)
class PoseReference:
    """Desired pose r^e(t) = [r^p(t), r^o]: a position curve and a fixed unit quaternion ``orientation`` (4,).

    ``orientation`` None holds the initial end-effector orientation (position-only references, D.1).
    ``blend``: position/orientation blending from the initial pose (thesis Table 6.12: T_b = 10 s), None for none.
    """

    curve: PositionCurve
    orientation: np.ndarray | None
    blend: Blend | None = None

    def __post_init__(self) -> None:
        if self.orientation is None:
            return
        q = np.asarray(self.orientation, float)
        if q.shape != (4,):
            raise ConfigError("trajectory.orientation", f"expected a quaternion (4,), got {q.shape}", "[w, x, y, z]")
        object.__setattr__(self, "orientation", quat_normalize(q))

    def anchored(self, p0: np.ndarray, quat0: np.ndarray) -> PoseReference:
        """This reference with a null curve centre / orientation replaced by the initial pose p0 (3,), quat0 (4,)."""
        curve = self.curve
        if getattr(curve, "centre", 0) is None:
            curve = replace(curve, centre=np.asarray(p0, float))
        orientation = quat_normalize(np.asarray(quat0, float)) if self.orientation is None else self.orientation
        return replace(self, curve=curve, orientation=orientation)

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
        p0 = np.asarray(p0, float)
        if p0.shape != (3,):
            raise ConfigError("p0", f"expected shape (3,), got {p0.shape}", "initial end-effector position [m]")
        if self.orientation is None or getattr(self.curve, "centre", 0) is None:
            return self.anchored(p0, quat0).sample(t, p0, quat0)
        ref = self.target(t)
        if self.blend is None:
            return ref
        t = np.atleast_1d(np.asarray(t, float))
        pos, vel = blend_linear(t, p0, ref.position, ref.velocity, self.blend)
        quat = blend_orientation(t, quat_normalize(np.asarray(quat0, float)), self.orientation, self.blend)
        return PoseSample(pos, quat, vel)

    @classmethod
    def from_config(cls, cfg: Any) -> PoseReference:
        """From a ``kind: trefoil3d`` (conf/trajectory/trefoil3d.yaml) or ``kind: lissajous3d``
        (conf/trajectory/lissajous3d.yaml) group.

        Keys: trefoil3d: a [m], omega [rad/s], centre (3,) [m]; lissajous3d: a, omega, n, m, phi, psi [rad], centre
        (3,) or null; both: orientation_euler_zyx_deg [phi, theta, psi] [deg] or null (hold the initial one), blending.
        """
        field = "trajectory"
        kind = cfg.get("kind")
        if kind not in POSE_KINDS:
            raise ConfigError(
                f"{field}.kind",
                f"expected one of {POSE_KINDS}, got '{kind}'",
                "use conf/trajectory/trefoil3d.yaml or lissajous3d.yaml",
            )
        num = {
            k: float(require(cfg, k, field))
            for k in (("a", "omega") if kind == "trefoil3d" else ("a", "omega", "n", "m", "phi", "psi"))
        }
        if kind == "trefoil3d":
            curve: PositionCurve = Trefoil3D(**num, centre=np.asarray(require(cfg, "centre", field), float))
        else:
            centre = cfg.get("centre")
            curve = Lissajous3D(**num, centre=None if centre is None else np.asarray(list(centre), float))
        orientation = None
        if cfg.get("orientation_euler_zyx_deg") is not None:
            euler = np.deg2rad(np.asarray(list(cfg.get("orientation_euler_zyx_deg")), float))
            if euler.shape != (3,):
                raise ConfigError(
                    f"{field}.orientation_euler_zyx_deg",
                    f"expected 3 angles, got {euler.shape}",
                    "give [roll, pitch, yaw] in degrees, or null to hold the initial orientation",
                )
            orientation = euler_zyx_to_quat(euler)
        return cls(curve, orientation, blend_from_config(cfg.get("blending"), f"{field}.blending"))


#: trajectory kinds that are end-effector pose references
POSE_KINDS = ("trefoil3d", "lissajous3d")
