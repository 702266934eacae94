"""Velocity-commanded UR-style robot in PyBullet (thesis §6.3): the lab interface, emulated.

The UR controller offers no torque interface; the MPC sends a joint-velocity set-point (``speedJ``) once per
control period and the robot's own 500 Hz loop tracks it. This back end reproduces that structure on top of
:class:`gpmpc.sim.pybullet_.PyBulletSimulator` (same physics, same explicit viscous friction -F_v qd per physics
step, same measurement noise). At every loop tick (every ``loop_period``, counted by a global physics sub-step
counter, so control periods that are not multiples of the loop period work) the motor torque is

    tau = g_own(q) + M_own(q) (k_v e + k_i integral(e) dt),   e = qd_cmd - qd,   clipped to |tau| <= tau_max,

held until the next tick. g_own and M_own come from the robot's OWN model (the URDF without any payload: the real
controller does not know the adapter), so a payload on the simulated robot leaves a gravity error that only the
integral term removes. Scaling by M_own gives every joint the same loop dynamics s^2 + k_v s + k_i (with the true
inertia equal to M_own): bandwidth about k_v [rad/s], damping k_v / (2 sqrt(k_i)). The integral is frozen while the
torque saturates (conditional integration anti-windup).

Behind the interface a real UR adds (:mod:`gpmpc.sim.ur_effects`, each off at its neutral value): the RTDE latency
of the command (``command_latency``: qd_cmd reaches the loop that much after the sampling instant) and of the
measurement (``measurement_latency``: the state the controller reads is that old), speedJ's set-point ramp
(``speedj_acceleration``: qd_cmd in the error e is replaced by a target that moves towards it at that acceleration of
the leading axis) and Coulomb joint friction (``coulomb_friction``) besides the true model's viscous F_v.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from gpmpc.errors import ConfigError
from gpmpc.sim.base import Measurement
from gpmpc.sim.pybullet_ import PyBulletSimulator
from gpmpc.sim.ur_effects import SpeedjRamp, TickDelay, check_coulomb, coulomb_torque, delay_ticks


class OwnModel(Protocol):
    """The robot controller's internal model (e.g. :class:`gpmpc.robots.rigid_body.RigidBodyModel`)."""

    def mass_matrix(self, q: np.ndarray) -> np.ndarray: ...

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray: ...


def _gain(value: float | Sequence[float], nq: int, field: str, allow_zero: bool) -> np.ndarray:
    v = (
        np.broadcast_to(np.asarray(value, dtype=float), (nq,)).copy()
        if np.ndim(value) == 0
        else np.asarray(list(value), dtype=float)
    )
    ok = v.shape == (nq,) and np.all(np.isfinite(v)) and (np.all(v >= 0) if allow_zero else np.all(v > 0))
    if not ok:
        raise ConfigError(
            field,
            f"needs a scalar or {nq} finite {'>= 0' if allow_zero else '> 0'} values, got {np.asarray(value).tolist()}",
            "see conf/sim/pybullet_velocity.yaml",
        )
    return v


class PyBulletVelocitySimulator(PyBulletSimulator):
    """PyBullet robot driven by joint-velocity commands through an internal gravity-compensated PI velocity loop.

    Args (besides those of :class:`PyBulletSimulator`, which get the same meaning; ``urdf_path`` is the TRUE
    robot, possibly with a payload, see :func:`gpmpc.robots.payload.urdf_with_payload`):
        own_model: the robot controller's model, joints in the simulator's order (gravity torque g_own(q) =
            inverse_dynamics(q, 0, 0) [N m] and M_own(q) [kg m^2]); normally the true URDF WITHOUT the payload.
        tau_max: (nq,) motor torque limits [N m] (UR10e Table 6.7).
        loop_period: internal velocity-loop period [s] (UR: 2 ms = 500 Hz); a multiple of ``dt``.
        kv: proportional velocity gain(s) [1/s], scalar or (nq,); the loop bandwidth is about kv [rad/s].
        ki: integral gain(s) [1/s^2], scalar or (nq,); 0 gives a pure P loop (+ gravity compensation).
        command_latency, measurement_latency: RTDE latencies [s], multiples of ``dt`` (0 = none).
        speedj_acceleration: speedJ's ramp acceleration of the leading axis [rad/s^2] (None = the set-point steps).
        coulomb_friction: (nq,) Coulomb friction torques F_c [N m] (None = none), applied as -sign(qd) F_c per
            physics step, bounded by what stops the joint within the step (own-model inertia, see
            :func:`gpmpc.sim.ur_effects.coulomb_torque`).

    ``step(qd_command)`` holds the set-point qd_command (nq,) [rad/s] for one control period.
    After a step, ``last_applied_torque`` (nq,) is the mean motor torque over that period [N m] (without the
    friction -F_v qd, which is in ``last_damping_torque`` of the last physics step).
    """

    command_kind = "velocity"

    def __init__(
        self,
        urdf_path: str | Path,
        *,
        own_model: OwnModel,
        dt: float,
        control_period: float,
        velocity_noise_std: float,
        seed: int,
        viscous_friction: Sequence[float] | np.ndarray,
        gravity: float,
        tau_max: Sequence[float] | np.ndarray,
        loop_period: float = 0.002,
        kv: float | Sequence[float] = 300.0,
        ki: float | Sequence[float] = 22500.0,
        joint_names: Sequence[str] | None = None,
        command_latency: float = 0.0,
        measurement_latency: float = 0.0,
        speedj_acceleration: float | None = None,
        coulomb_friction: float | Sequence[float] | None = None,
    ) -> None:
        if not (np.isfinite(loop_period) and loop_period > 0):
            raise ConfigError("sim.loop_period", f"must be positive, got {loop_period}", "UR controllers: 0.002")
        ratio = loop_period / dt if dt > 0 else np.nan
        if not (np.isfinite(ratio) and abs(ratio - round(ratio)) < 1e-9 and round(ratio) >= 1):
            raise ConfigError(
                "sim.loop_period",
                f"{loop_period} s is not a multiple of sim.dt={dt} s",
                "choose dt dividing the loop period, e.g. dt=0.001 for loop_period=0.002",
            )
        super().__init__(
            urdf_path,
            dt=dt,
            control_period=control_period,
            velocity_noise_std=velocity_noise_std,
            seed=seed,
            viscous_friction=viscous_friction,
            gravity=gravity,
            fixed_base=True,
            joint_names=joint_names,
        )
        self.loop_period = float(loop_period)
        self.loop_substeps = int(round(ratio))
        self.kv = _gain(kv, self.nq, "sim.kv", allow_zero=False)
        self.ki = _gain(ki, self.nq, "sim.ki", allow_zero=True)
        self.tau_max = _gain(tau_max, self.nq, "robot.tau_max", allow_zero=False)
        self.own_model = own_model
        self._zero = np.zeros(self.nq)
        self.coulomb_friction = check_coulomb(coulomb_friction, self.nq)
        self._inertia = np.ones(self.nq)  # own-model mass-matrix diagonal, refreshed every loop tick [kg m^2]
        self._command = TickDelay(delay_ticks(command_latency, dt, "sim.command_latency"))
        self._measured = TickDelay(delay_ticks(measurement_latency, dt, "sim.measurement_latency"))
        self._ramp = SpeedjRamp(speedj_acceleration, self.loop_period, self.nq)
        self._reset_loop(np.zeros(2 * self.nq))

    def _reset_loop(self, x0: np.ndarray) -> None:
        self._tick = 0  # global physics sub-step counter (loop runs when tick % n == 0)
        self._integral = np.zeros(self.nq)  # integral of the velocity error [rad]
        self._tau_loop = np.zeros(self.nq)  # motor torque held since the last loop tick [N m]
        self.last_applied_torque = np.zeros(self.nq)
        self._command.reset(x0[self.nq :])  # the set-point in force before the first command: hold qd0
        self._measured.reset(x0)  # the state readable before latency has elapsed
        self._ramp.reset(x0[self.nq :])
        if np.any(self.coulomb_friction > 0):
            self._inertia = np.diag(self.own_model.mass_matrix(x0[: self.nq])).copy()

    def reset(self, q0: np.ndarray, qd0: np.ndarray) -> None:
        """Set q0, qd0 (nq,) and clear the loop state (integral, held torque, tick counter, latency queues)."""
        super().reset(q0, qd0)
        self._reset_loop(self.true_state)

    def _friction(self, qd: np.ndarray) -> np.ndarray:
        """Viscous -F_v qd plus the Coulomb friction of one physics step [N m]."""
        return super()._friction(qd) + coulomb_torque(qd, self.coulomb_friction, self._inertia, self.dt)

    def measure(self) -> Measurement:
        """The state ``measurement_latency`` old (noise-free), plus measurement noise."""
        if self._measured.ticks == 0:
            return super().measure()
        x = self._measured.output(self._tick)
        return self._noisy(x[: self.nq].copy(), x[self.nq :].copy())

    def loop_torque(self, q: np.ndarray, qd: np.ndarray, qd_command: np.ndarray) -> np.ndarray:
        """One loop tick: update the integral (frozen under saturation) and return the clipped motor torque (nq,)."""
        e = qd_command - qd
        integral = self._integral + e * self.loop_period
        M = self.own_model.mass_matrix(q)
        self._inertia = np.diag(M).copy()  # the joints' effective inertias, for the Coulomb friction bound
        g = self.own_model.inverse_dynamics(q, self._zero, self._zero)  # gravity of the OWN model (no payload)
        tau = g + M @ (self.kv * e + self.ki * integral)
        saturated = np.abs(tau) > self.tau_max
        if not np.any(saturated):
            self._integral = integral  # conditional integration: no wind-up while the motors saturate
        return np.clip(tau, -self.tau_max, self.tau_max)

    def step(self, qd_command: np.ndarray) -> None:
        """Advance one control period tracking the velocity set-point ``qd_command`` (nq,) [rad/s] (in force
        ``command_latency`` after this call's start, reached through speedJ's ramp)."""
        self._command.push(self._tick, self._vector(qd_command, "qd_command"))
        total = np.zeros(self.nq)
        for _ in range(self.substeps):
            if self._tick % self.loop_substeps == 0:
                q, qd = self._joint_states()
                target = self._ramp.update(self._command.output(self._tick))
                self._tau_loop = self.loop_torque(q, qd, target)
            self._physics_step(self._tau_loop)
            total += self._tau_loop
            self._tick += 1
            if self._measured.ticks:
                self._measured.push(self._tick, self.true_state)
        self.last_applied_torque = total / self.substeps


def build_from_config(s: Any, robot: Any, common: dict[str, Any]) -> PyBulletVelocitySimulator:
    """The back end of ``sim.name: pybullet_velocity`` (conf/sim/pybullet_velocity.yaml) for ``robot``: its true
    URDF plus the ``sim.adapter`` payload is simulated, its true model WITHOUT the payload is the own model."""
    from gpmpc.robots.payload import urdf_with_payload

    true = robot.true_model
    urdf = getattr(true, "urdf_path", None)
    tau_max = getattr(robot, "tau_max", None)
    if urdf is None or tau_max is None:
        raise ConfigError(
            "sim.name",
            f"robot '{robot.name}' has no URDF / tau_max for pybullet_velocity",
            "use a URDF robot with torque limits (robot=ur10e)",
        )
    adapter = s.get("adapter") or {}
    path = urdf_with_payload(
        urdf,
        mass=float(adapter.get("mass", 0.0)),
        offset=list(adapter.get("offset", [0.0, 0.0, 0.05])),
        parent_link=str(adapter.get("parent_link", "tool0")),
        radius=float(adapter.get("radius", 0.03)),
        cache_dir=adapter.get("cache_dir"),
    )
    kv, ki = s.get("kv", 300.0), s.get("ki", 22500.0)
    coulomb, ramp = s.get("coulomb_friction"), s.get("speedj_acceleration")
    return PyBulletVelocitySimulator(
        path,
        own_model=true,
        **common,
        viscous_friction=true.viscous_friction,
        gravity=float(true.gravity),
        tau_max=tau_max,
        loop_period=float(s.get("loop_period", 0.002)),
        kv=list(kv) if hasattr(kv, "__len__") else float(kv),
        ki=list(ki) if hasattr(ki, "__len__") else float(ki),
        joint_names=true.joint_names,
        command_latency=float(s.get("command_latency") or 0.0),  # null: none (conf/sim/pybullet_velocity.yaml)
        measurement_latency=float(s.get("measurement_latency") or 0.0),
        speedj_acceleration=None if ramp is None else float(ramp),
        coulomb_friction=list(coulomb) if hasattr(coulomb, "__len__") else coulomb,
    )
