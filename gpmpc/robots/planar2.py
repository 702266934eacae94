"""2-DOF planar arm of thesis Appendix C: kinematics (C.1-C.3) and dynamics (C.4-C.8).

Symbols: q (2,) joint angles [rad], qd (2,) joint velocities [rad/s], qdd (2,) accelerations [rad/s^2],
tau (2,) joint torques [N m]; l_i link length [m], m_i link mass [kg], I_i link inertia about z [kg m^2];
the centre of mass of each link lies at half its length (Appendix C). Gravity acts along -y.

The scalar formulas are written once and evaluated either with numpy (simulation, torque computation)
or with CasADi SX symbols (OCPs), chosen by the ``lib`` argument.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from types import ModuleType
from typing import Any

import casadi as ca
import numpy as np

from gpmpc.errors import ConfigError, GpmpcError
from gpmpc.robots.limits import JointLimits


class WorkspaceError(GpmpcError):
    """A task-space point is outside the reachable annulus of the arm."""

    def __init__(self, point: Sequence[float], r_min: float, r_max: float) -> None:
        self.point = tuple(float(p) for p in point)
        super().__init__(
            f"end-effector point {self.point} is unreachable (|r| must lie in [{r_min:.3f}, {r_max:.3f}] m)",
            "move the trajectory centre or shrink its amplitude (trajectory.centre / trajectory.a)",
        )


@dataclass(frozen=True)
class Planar2Params:
    """Physical parameters of one model of the arm (true or prior, Table 6.2/6.3)."""

    link_length: tuple[float, float]
    mass: tuple[float, float]
    inertia: tuple[float, float]
    viscous_friction: tuple[float, float] = (0.0, 0.0)
    gravity: float = 9.81

    @classmethod
    def from_config(cls, cfg: Any, field: str) -> Planar2Params:
        vals = {}
        for key in ("link_length", "mass", "inertia", "viscous_friction"):
            raw = cfg.get(key, [0.0, 0.0]) if key == "viscous_friction" else cfg.get(key)
            if raw is None:
                raise ConfigError(f"{field}.{key}", "missing", "give two values, one per link")
            v = tuple(float(x) for x in raw)
            if len(v) != 2:
                raise ConfigError(f"{field}.{key}", f"expected 2 values, got {len(v)}", "give one value per link")
            strictly_positive = key in ("link_length", "mass")
            if min(v) < 0 or (strictly_positive and min(v) == 0):
                kind = "positive" if strictly_positive else "non-negative"
                raise ConfigError(f"{field}.{key}", f"values must be {kind}, got {list(v)}")
            vals[key] = v
        return cls(**vals, gravity=float(cfg.get("gravity", 9.81)))


def _trig(lib: ModuleType):
    return (ca.cos, ca.sin) if lib is ca else (np.cos, np.sin)


class Planar2Model:
    """Kinematics and rigid-body dynamics of the planar arm for one parameter set."""

    nq = 2

    def __init__(self, params: Planar2Params) -> None:
        self.p = params

    # ---- kinematics -------------------------------------------------------------------------
    def forward_kinematics(self, q: np.ndarray) -> np.ndarray:
        """End-effector position r (..., 2) for q (..., 2) (eq. C.1)."""
        q = np.asarray(q, dtype=float)
        l1, l2 = self.p.link_length
        q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
        return np.stack([l1 * np.cos(q1) + l2 * np.cos(q12), l1 * np.sin(q1) + l2 * np.sin(q12)], axis=-1)

    def inverse_kinematics(self, r: np.ndarray, elbow: int = 1) -> np.ndarray:
        """Joint angles (..., 2) reaching r (..., 2) (eq. C.2); ``elbow`` = +1 gives q2 >= 0, -1 gives q2 <= 0."""
        r = np.asarray(r, dtype=float)
        l1, l2 = self.p.link_length
        d2 = np.sum(r**2, axis=-1)
        c2 = (d2 - l1**2 - l2**2) / (2 * l1 * l2)
        bad = np.abs(c2) > 1.0 + 1e-12
        if np.any(bad):
            idx = np.argwhere(np.atleast_1d(bad))[0]
            point = np.atleast_2d(r)[idx[0]] if r.ndim > 1 else r
            raise WorkspaceError(point, abs(l1 - l2), l1 + l2)
        q2 = elbow * np.arccos(np.clip(c2, -1.0, 1.0))
        dist = np.sqrt(d2)
        c_beta = np.clip((d2 + l1**2 - l2**2) / (2 * l1 * dist), -1.0, 1.0)
        q1 = np.arctan2(r[..., 1], r[..., 0]) - elbow * np.arccos(c_beta)
        return np.stack([q1, q2], axis=-1)

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Analytic Jacobian dr/dq (..., 2, 2) (eq. C.3)."""
        q = np.asarray(q, dtype=float)
        l1, l2 = self.p.link_length
        q1, q12 = q[..., 0], q[..., 0] + q[..., 1]
        s1, c1, s12, c12 = np.sin(q1), np.cos(q1), np.sin(q12), np.cos(q12)
        row0 = np.stack([-l1 * s1 - l2 * s12, -l2 * s12], axis=-1)
        row1 = np.stack([l1 * c1 + l2 * c12, l2 * c12], axis=-1)
        return np.stack([row0, row1], axis=-2)

    # ---- dynamics (scalar formulas, numpy or CasADi) ---------------------------------------
    def _terms(self, q1, q2, qd1, qd2, lib: ModuleType = np):
        cos, sin = _trig(lib)
        (l1, l2), (m1, m2), (i1, i2) = self.p.link_length, self.p.mass, self.p.inertia
        g = self.p.gravity
        c2, s2 = cos(q2), sin(q2)
        # eq. C.6
        m11 = i1 + i2 + m1 * (l1 / 2) ** 2 + m2 * (l1**2 + (l2 / 2) ** 2 + l1 * l2 * c2)
        m12 = i2 + m2 * (l2 / 2) ** 2 + m2 * l1 * (l2 / 2) * c2
        m22 = i2 + m2 * (l2 / 2) ** 2
        # eq. C.7 times qd
        h = 0.5 * m2 * l1 * l2 * s2
        cqd1 = h * (-2 * qd2 * qd1 - qd2 * qd2)
        cqd2 = h * qd1 * qd1
        # eq. C.8
        g1 = (m1 * l1 / 2 + m2 * l1) * g * cos(q1) + m2 * (l2 / 2) * g * cos(q1 + q2)
        g2 = m2 * (l2 / 2) * g * cos(q1 + q2)
        fv1, fv2 = self.p.viscous_friction
        return (m11, m12, m22), (cqd1 + g1 + fv1 * qd1, cqd2 + g2 + fv2 * qd2)

    def mass_matrix(self, q: np.ndarray) -> np.ndarray:
        (m11, m12, m22), _ = self._terms(q[0], q[1], 0.0, 0.0)
        return np.array([[m11, m12], [m12, m22]])

    def bias(self, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """C(q, qd) qd + g(q) + F_v qd (N m)."""
        _, (n1, n2) = self._terms(q[0], q[1], qd[0], qd[1])
        return np.array([n1, n2])

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """tau = M(q) qdd + C(q, qd) qd + g(q) + F_v qd (eqs. C.4, 5.1)."""
        (m11, m12, m22), (n1, n2) = self._terms(q[0], q[1], qd[0], qd[1])
        return np.array([m11 * qdd[0] + m12 * qdd[1] + n1, m12 * qdd[0] + m22 * qdd[1] + n2])

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """qdd = M(q)^{-1} (tau - C qd - g - F_v qd) with the closed-form 2x2 inverse."""
        (m11, m12, m22), (n1, n2) = self._terms(q[0], q[1], qd[0], qd[1])
        b1, b2 = tau[0] - n1, tau[1] - n2
        det = m11 * m22 - m12 * m12
        return np.array([(m22 * b1 - m12 * b2) / det, (m11 * b2 - m12 * b1) / det])

    def energy(self, q: np.ndarray, qd: np.ndarray) -> float:
        """Kinetic plus potential energy [J] (potential zero at y = 0)."""
        (l1, l2), (m1, m2) = self.p.link_length, self.p.mass
        g = self.p.gravity
        kinetic = 0.5 * qd @ self.mass_matrix(q) @ qd
        s1, s12 = math.sin(q[0]), math.sin(q[0] + q[1])
        potential = m1 * g * (l1 / 2) * s1 + m2 * g * (l1 * s1 + (l2 / 2) * s12)
        return float(kinetic + potential)

    def casadi_forward_dynamics(self, name: str = "fd") -> ca.Function:
        """CasADi SX function (x (4,1), tau (2,1)) -> xdot (4,1) of the continuous dynamics."""
        x, tau = ca.SX.sym("x", 4), ca.SX.sym("tau", 2)
        (m11, m12, m22), (n1, n2) = self._terms(x[0], x[1], x[2], x[3], lib=ca)
        b1, b2 = tau[0] - n1, tau[1] - n2
        det = m11 * m22 - m12 * m12
        qdd = ca.vertcat((m22 * b1 - m12 * b2) / det, (m11 * b2 - m12 * b1) / det)
        return ca.Function(name, [x, tau], [ca.vertcat(x[2], x[3], qdd)], ["x", "tau"], ["xdot"])


@dataclass(frozen=True)
class Planar2Arm:
    """The robot as an experiment sees it: true model (simulated), prior model (controllers), limits."""

    name: str
    true_model: Planar2Model
    prior_model: Planar2Model
    limits: JointLimits
    ik_elbow: int = 1

    @classmethod
    def from_config(cls, cfg: Any) -> Planar2Arm:
        elbow = int(cfg.get("ik_elbow", 1))
        if elbow not in (-1, 1):
            raise ConfigError("robot.ik_elbow", f"must be +1 or -1, got {elbow}")
        lim = cfg.limits
        return cls(
            name=str(cfg.name),
            true_model=Planar2Model(Planar2Params.from_config(cfg.true_model, "robot.true_model")),
            prior_model=Planar2Model(Planar2Params.from_config(cfg.prior_model, "robot.prior_model")),
            limits=JointLimits.symmetric(lim.q_max, lim.qd_max, lim.qdd_max),
            ik_elbow=elbow,
        )
