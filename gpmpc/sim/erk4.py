"""Fixed-step ERK4 (eq. 3.9) simulation of an analytic robot model."""

from __future__ import annotations

from typing import Protocol

import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.sim.base import Measurement


class ForwardDynamics(Protocol):
    nq: int

    def forward_dynamics(self, q: np.ndarray, qd: np.ndarray, tau: np.ndarray) -> np.ndarray: ...


def erk4_step(model: ForwardDynamics, x: np.ndarray, tau: np.ndarray, h: float) -> np.ndarray:
    """One classical Runge-Kutta step (eq. 3.9) of xdot = [qd, FD(q, qd, tau)] with constant tau."""
    n = model.nq

    def f(s: np.ndarray) -> np.ndarray:
        return np.concatenate([s[n:], model.forward_dynamics(s[:n], s[n:], tau)])

    k1 = h * f(x)
    k2 = h * f(x + 0.5 * k1)
    k3 = h * f(x + 0.5 * k2)
    k4 = h * f(x + k3)
    return x + (k1 + 2.0 * k2 + 2.0 * k3 + k4) / 6.0


class ERK4Simulator:
    """Integrates the true model at ``dt`` with the torque held over ``control_period``.

    Zero-mean Gaussian noise of std ``velocity_noise_std`` [rad/s] is added to measured joint velocities,
    drawn from a generator seeded by ``seed`` (thesis §6.1: dt = 1 ms, sigma = 2e-4 rad/s).
    """

    def __init__(
        self, model: ForwardDynamics, *, dt: float, control_period: float, velocity_noise_std: float, seed: int
    ) -> None:
        if dt <= 0:
            raise ConfigError("sim.dt", f"must be positive, got {dt}")
        if control_period <= 0:
            raise ConfigError("sim.control_period", f"must be positive, got {control_period}")
        ratio = control_period / dt
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(
                "sim.control_period",
                f"{control_period} s is not a multiple of sim.dt={dt} s",
                "choose dt dividing the control period, e.g. dt=0.001 for 0.01",
            )
        if velocity_noise_std < 0:
            raise ConfigError("sim.velocity_noise_std", f"must be >= 0, got {velocity_noise_std}")
        self.model = model
        self.dt = float(dt)
        self.control_period = float(control_period)
        self.substeps = int(round(ratio))
        self.velocity_noise_std = float(velocity_noise_std)
        self._rng = np.random.default_rng(seed)
        self._x = np.zeros(2 * model.nq)

    def reset(self, q0: np.ndarray, qd0: np.ndarray) -> None:
        self._x = np.concatenate([np.asarray(q0, float), np.asarray(qd0, float)])

    def step(self, tau: np.ndarray) -> None:
        tau = np.asarray(tau, dtype=float)
        x = self._x
        for _ in range(self.substeps):
            x = erk4_step(self.model, x, tau, self.dt)
        self._x = x

    def measure(self) -> Measurement:
        n = self.model.nq
        noise = self._rng.normal(0.0, self.velocity_noise_std, n) if self.velocity_noise_std > 0 else np.zeros(n)
        return Measurement(q=self._x[:n].copy(), qd=self._x[n:] + noise)

    @property
    def true_state(self) -> np.ndarray:
        return self._x.copy()
