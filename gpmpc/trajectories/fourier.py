"""Fourier-series joint trajectory of thesis §6.2.1, eqs. (6.4)-(6.5), with joint blending (5.18), (5.23).

q(t) = q0 + sum_{l=1}^{L} a_l sin(l w_f t) + b_l cos(l w_f t) - b_l          (6.4), so q(0) = q0
qd(t) = sum_l a_l l w_f cos(l w_f t) - b_l l w_f sin(l w_f t)                (6.5)
qdd(t) = -sum_l (l w_f)^2 (a_l sin(l w_f t) + b_l cos(l w_f t))              (derivative of 6.5)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.trajectories.blending import Blend, blend_from_config, blend_linear, require


@dataclass(frozen=True, eq=False)
class FourierTrajectory:
    """Joint trajectory (6.4). Shapes: q0 (nq,) [rad]; a, b (nq, L) [rad], row = joint, column l = 1..L (Table 6.9).

    ``omega_f``: fundamental angular frequency w_f [rad/s] (thesis: 0.05 pi). ``blend``: joint blending over T_b from
    rest at q0 (thesis: T_b = 5 s), or None for the raw series.
    """

    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    omega_f: float
    blend: Blend | None = None

    def __post_init__(self) -> None:
        q0, a, b = (np.atleast_1d(np.asarray(v, float)) for v in (self.q0, self.a, self.b))
        a, b = np.atleast_2d(a), np.atleast_2d(b)
        if q0.ndim != 1 or a.shape != b.shape or a.shape[0] != q0.shape[0]:
            raise ConfigError(
                "trajectory.a/b/q0",
                f"shapes q0 {q0.shape}, a {a.shape}, b {b.shape} do not match",
                "give a and b as one row of L coefficients per joint, q0 with one value per joint",
            )
        if not np.all(np.isfinite(np.concatenate([q0, a.ravel(), b.ravel()]))):
            raise ConfigError("trajectory.a/b/q0", "non-finite coefficient", "check the coefficient table")
        if not self.omega_f > 0:
            raise ConfigError("trajectory.omega_f", f"must be > 0 rad/s, got {self.omega_f}", "thesis: 0.05 pi")
        object.__setattr__(self, "q0", q0)
        object.__setattr__(self, "a", a)
        object.__setattr__(self, "b", b)
        object.__setattr__(self, "omega_f", float(self.omega_f))

    @property
    def nq(self) -> int:
        return int(self.q0.shape[0])

    @property
    def n_harmonics(self) -> int:
        """L of (6.4)."""
        return int(self.a.shape[1])

    def _phase(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w = self.omega_f * np.arange(1, self.n_harmonics + 1)  # l w_f, (L,)
        return w, np.asarray(t, float)[:, None] * w  # (L,), (T, L)

    def position(self, t: np.ndarray) -> np.ndarray:
        """q(t) (T, nq) [rad] of (6.4) at times t (T,) [s]."""
        _, ph = self._phase(t)
        return self.q0 + np.sin(ph) @ self.a.T + (np.cos(ph) - 1.0) @ self.b.T

    def velocity(self, t: np.ndarray) -> np.ndarray:
        """qd(t) (T, nq) [rad/s] of (6.5)."""
        w, ph = self._phase(t)
        return (w * np.cos(ph)) @ self.a.T - (w * np.sin(ph)) @ self.b.T

    def acceleration(self, t: np.ndarray) -> np.ndarray:
        """qdd(t) (T, nq) [rad/s^2], time derivative of (6.5)."""
        w, ph = self._phase(t)
        return -(w * w * np.sin(ph)) @ self.a.T - (w * w * np.cos(ph)) @ self.b.T

    def joint_state_reference(self, t: np.ndarray, q_start: np.ndarray | None = None) -> np.ndarray:
        """State reference r^x = [q, qd] (T, 2 nq) at times t (T,) [s].

        Blended (5.18) for q and (5.23) for qd from rest at ``q_start`` (default q0) over T_b; after T_b (or with
        ``blend`` None) it is the raw series (6.4)-(6.5).
        """
        t = np.atleast_1d(np.asarray(t, float))
        q, qd = self.position(t), self.velocity(t)
        if self.blend is not None:
            start = self.q0 if q_start is None else np.asarray(q_start, float)
            if start.shape != (self.nq,):
                raise ConfigError("q_start", f"expected shape ({self.nq},), got {start.shape}", "one angle per joint")
            q, qd = blend_linear(t, start, q, qd, self.blend)
        return np.concatenate([q, qd], axis=-1)

    @classmethod
    def from_config(cls, cfg: Any, q0: np.ndarray | None = None) -> FourierTrajectory:
        """From a ``kind: fourier`` group (conf/trajectory/ur10e_fourier.yaml).

        Keys: omega_f [rad/s], n_harmonics (L, checked against a/b), a, b (nq x L) [rad], q0_deg [deg], blending.
        ``q0`` [rad] (e.g. the experiment's initial state) overrides ``q0_deg``.
        """
        field = "trajectory"
        if cfg.get("kind") != "fourier":
            raise ConfigError(
                f"{field}.kind",
                f"expected 'fourier', got '{cfg.get('kind')}'",
                "use conf/trajectory/ur10e_fourier.yaml or set kind: fourier",
            )
        a = np.asarray(require(cfg, "a", field), float)
        b = np.asarray(require(cfg, "b", field), float)
        L = cfg.get("n_harmonics")
        if L is not None and (a.ndim != 2 or a.shape[1] != int(L)):
            raise ConfigError(
                f"{field}.n_harmonics",
                f"L = {L} but a has shape {a.shape}",
                "give L coefficients per joint or fix n_harmonics",
            )
        q0_rad = np.deg2rad(np.asarray(require(cfg, "q0_deg", field), float)) if q0 is None else q0
        return cls(
            q0_rad,
            a,
            b,
            float(require(cfg, "omega_f", field)),
            blend_from_config(cfg.get("blending"), f"{field}.blending"),
        )
