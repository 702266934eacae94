"""Planar end-effector curves of thesis §6.1.1 and their mapping to joint space (C.2, C.3)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from gpmpc.errors import ConfigError, NumericalError
from gpmpc.robots.planar2 import Planar2Model
from gpmpc.trajectories.blending import Blend, blend_from_config, blend_linear


class PlanarCurve(Protocol):
    def position(self, t: np.ndarray) -> np.ndarray:
        """(T, 2) end-effector position [m] at times t (T,) [s]."""

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """(T, 2) end-effector velocity [m/s]."""


@dataclass(frozen=True)
class TrefoilKnot:
    """Planar trefoil knot, eq. (6.1): a [sin wt + 2 sin 2wt, cos wt - 2 cos 2wt] + centre."""

    a: float
    omega: float
    centre: tuple[float, float]

    def position(self, t: np.ndarray) -> np.ndarray:
        w = self.omega * np.asarray(t, float)
        return self.a * np.stack([np.sin(w) + 2 * np.sin(2 * w), np.cos(w) - 2 * np.cos(2 * w)], -1) + self.centre

    def velocity(self, t: np.ndarray) -> np.ndarray:
        w, om = self.omega * np.asarray(t, float), self.omega
        return self.a * om * np.stack([np.cos(w) + 4 * np.cos(2 * w), -np.sin(w) + 4 * np.sin(2 * w)], -1)


@dataclass(frozen=True)
class Lissajous:
    """Lissajous curve, eq. (6.2): [a cos(wt + phi), b sin(n wt)] + centre."""

    a: float
    b: float
    omega: float
    phi: float
    n: float
    centre: tuple[float, float]

    def position(self, t: np.ndarray) -> np.ndarray:
        w = self.omega * np.asarray(t, float)
        return np.stack([self.a * np.cos(w + self.phi), self.b * np.sin(self.n * w)], -1) + self.centre

    def velocity(self, t: np.ndarray) -> np.ndarray:
        w, om = self.omega * np.asarray(t, float), self.omega
        return np.stack([-self.a * om * np.sin(w + self.phi), self.b * self.n * om * np.cos(self.n * w)], -1)


@dataclass(frozen=True)
class BlendedCurve:
    """A curve blended (5.18)/(5.23) from its own start point curve(0), so that it starts there at rest (with the
    exponential shape (5.21), whose rate is zero at t = 0). ``blend``: the time blend over T_b."""

    curve: PlanarCurve
    blend: Blend

    def _blended(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        t = np.atleast_1d(np.asarray(t, float))
        start = self.curve.position(np.zeros(1))[0]
        return blend_linear(t, start, self.curve.position(t), self.curve.velocity(t), self.blend)

    def position(self, t: np.ndarray) -> np.ndarray:
        return self._blended(t)[0]

    def velocity(self, t: np.ndarray) -> np.ndarray:
        return self._blended(t)[1]


def curve_from_config(cfg: Any) -> PlanarCurve:
    """Build the curve named by ``trajectory.name`` from its config group, blended from its start point when the
    group has a ``blending`` entry (the random references of gpmpc.trajectories.random; the thesis' curves have
    none)."""
    curve = _raw_curve(cfg)
    blend = blend_from_config(cfg.get("blending"), "trajectory.blending")
    return curve if blend is None else BlendedCurve(curve, blend)


def _raw_curve(cfg: Any) -> PlanarCurve:
    name = cfg.get("name")
    try:
        if name == "trefoil":
            return TrefoilKnot(float(cfg.a), float(cfg.omega), _centre(cfg))
        if name == "lissajous":
            return Lissajous(float(cfg.a), float(cfg.b), float(cfg.omega), float(cfg.phi), float(cfg.n), _centre(cfg))
    except (AttributeError, KeyError) as exc:
        raise ConfigError(f"trajectory.{exc}", "missing parameter", f"see conf/trajectory/{name}.yaml") from exc
    raise ConfigError("trajectory.name", f"unknown planar curve '{name}'", "use 'trefoil' or 'lissajous'")


def _centre(cfg: Any) -> tuple[float, float]:
    c = tuple(float(v) for v in cfg.centre)
    if len(c) != 2:
        raise ConfigError("trajectory.centre", f"expected 2 values, got {len(c)}")
    return c  # type: ignore[return-value]


def joint_reference(curve: PlanarCurve, model: Planar2Model, t: np.ndarray, elbow: int = 1) -> np.ndarray:
    """State reference r^x = [r^q, r^qd] (T, 4): IK (C.2) for angles, inverse Jacobian (C.3, 2.24) for rates."""
    q = model.inverse_kinematics(curve.position(t), elbow=elbow)
    J = model.jacobian(q)
    det = np.linalg.det(J)
    if np.any(np.abs(det) < 1e-9):
        k = int(np.argmin(np.abs(det)))
        raise NumericalError(
            "reference Jacobian",
            f"singular configuration at t={float(t[k]):.3f} s",
            "keep the trajectory away from the workspace boundary (fully stretched/folded arm)",
        )
    qd = np.linalg.solve(J, curve.velocity(t)[..., None])[..., 0]
    return np.concatenate([q, qd], axis=-1)
