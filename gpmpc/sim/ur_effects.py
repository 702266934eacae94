"""What a real UR robot puts between a velocity command and the joint motion (thesis §6.3, §7.3), for the emulated
lab back end :class:`gpmpc.sim.pybullet_velocity.PyBulletVelocitySimulator`:

- :class:`TickDelay`: RTDE latency, a value (command or measurement) reaches the other side a whole number of physics
  ticks later;
- :class:`SpeedjRamp`: speedJ's set-point ramp, the loop's target velocity moves towards the command with the
  acceleration of the leading axis bounded (all joints arrive together, as URScript's speedj);
- :func:`coulomb_torque`: Coulomb joint friction, discretised so that it never reverses a joint's velocity within
  one explicit physics step.

Each is a small stateful piece with ``reset``; the simulator owns one of each and calls them per physics or loop tick.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Sequence

import numpy as np

from gpmpc.errors import ConfigError


def delay_ticks(delay: float, dt: float, field: str) -> int:
    """A latency [s] as a whole number of physics ticks of dt [s] (refused unless >= 0 and a multiple of dt)."""
    if not (np.isfinite(delay) and delay >= 0):
        raise ConfigError(field, f"must be a latency >= 0 [s], got {delay}", "e.g. 0.002 (one 500 Hz UR cycle)")
    ticks = delay / dt
    if abs(ticks - round(ticks)) > 1e-9:
        raise ConfigError(field, f"{delay} s is not a multiple of sim.dt={dt} s", "use a multiple of the physics step")
    return int(round(ticks))


class TickDelay:
    """A value delayed by ``ticks`` physics ticks: ``push(tick, v)`` at tick ``tick`` makes ``v`` the output from tick
    ``tick + ticks`` on (the value before the first push is the one given to ``reset``)."""

    def __init__(self, ticks: int) -> None:
        self.ticks = int(ticks)
        self._queue: deque[tuple[int, np.ndarray]] = deque()
        self._out = np.zeros(0)

    def reset(self, initial: np.ndarray) -> None:
        self._queue.clear()
        self._out = np.array(initial, dtype=float)

    def push(self, tick: int, value: np.ndarray) -> None:
        self._queue.append((tick + self.ticks, np.array(value, dtype=float)))

    def output(self, tick: int) -> np.ndarray:
        while self._queue and self._queue[0][0] <= tick:
            self._out = self._queue.popleft()[1]
        return self._out


class SpeedjRamp:
    """speedJ's target velocity: each loop tick of ``period`` [s] it moves towards the command by at most
    ``acceleration * period`` on the leading axis (the axis with the largest remaining change), the other axes in
    proportion, so that all arrive together. ``acceleration`` None: the target is the command (a step)."""

    def __init__(self, acceleration: float | None, period: float, nq: int) -> None:
        if acceleration is not None and not (np.isfinite(acceleration) and acceleration > 0):
            raise ConfigError(
                "sim.speedj_acceleration",
                f"must be > 0 [rad/s^2] or null, got {acceleration}",
                "e.g. 0.5 (ur_rtde's speedJ default)",
            )
        self.acceleration = None if acceleration is None else float(acceleration)
        self.period = float(period)
        self.target = np.zeros(nq)

    def reset(self, qd0: np.ndarray) -> None:
        self.target = np.array(qd0, dtype=float)

    def update(self, command: np.ndarray) -> np.ndarray:
        """Advance one loop tick towards ``command`` (nq,) [rad/s]; returns the new target."""
        if self.acceleration is None:
            self.target = np.array(command, dtype=float)
            return self.target
        change = command - self.target
        lead = float(np.max(np.abs(change)))
        limit = self.acceleration * self.period
        self.target = self.target + (change if lead <= limit else change * (limit / lead))
        return self.target


def coulomb_torque(qd: np.ndarray, coulomb: np.ndarray, inertia: np.ndarray, dt: float) -> np.ndarray:
    """Coulomb friction torque [N m] (nq,) of one explicit physics step of dt [s]: -sign(qd) F_c, but never more than
    the torque inertia |qd| / dt that stops the joint within the step (inertia: (nq,) effective joint inertias
    [kg m^2], the mass-matrix diagonal), so that a light joint is not driven back and forth through zero velocity
    (the explicit sign law is unstable there whenever F_c dt / inertia exceeds the velocity)."""
    return -np.sign(qd) * np.minimum(coulomb, inertia * np.abs(qd) / dt)


def check_coulomb(values: float | Sequence[float] | None, nq: int) -> np.ndarray:
    """The ``sim.coulomb_friction`` knob (scalar, (nq,) or null = none), validated."""
    f = (
        np.zeros(nq)
        if values is None
        else np.broadcast_to(np.asarray(values, dtype=float), (nq,)).copy()
        if np.ndim(values) == 0
        else np.asarray(list(values), dtype=float)
    )
    if f.shape != (nq,) or not np.all(np.isfinite(f)) or np.any(f < 0):
        raise ConfigError(
            "sim.coulomb_friction",
            f"needs a scalar or {nq} finite values >= 0 [N m], got {np.asarray(values).tolist()}",
            "e.g. [9.9, 9.9, 4.5, 1.7, 1.7, 1.7] (null = none)",
        )
    return f
