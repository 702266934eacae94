"""PyBullet simulation of a URDF robot under direct joint-torque control (thesis §6.2, §6.4: dt = 5 ms).

Viscous joint friction is the model mismatch of §6.2 and is applied explicitly: at every physics sub-step
the commanded torque is reduced by ``F_v * qd`` with ``qd`` read at that sub-step (tau_applied = tau - F_v qd).
PyBullet's own damping (default velocity motors, link linear/angular damping, URDF joint damping) is switched
off so that this term is the only dissipation. PyBullet integrates with semi-implicit Euler at ``dt``.
"""

from __future__ import annotations

import ctypes
import logging
import os
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType

import numpy as np

from gpmpc.errors import ConfigError, GpmpcError, MissingInputError, NonFiniteDataError
from gpmpc.geometry.placement import placement_from_config
from gpmpc.geometry.rotations import quat_to_rotation_matrix
from gpmpc.sim.base import Measurement

log = logging.getLogger(__name__)


def _import_pybullet_quietly() -> ModuleType:
    """``import pybullet`` without its build-time banner, which its C code prints on import (to stderr); a failing
    import still raises its Python error after the streams are restored."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    try:
        with open(os.devnull, "w") as null:
            for fd in saved:
                os.dup2(null.fileno(), fd)
            import pybullet

            ctypes.CDLL(None).fflush(None)  # C's buffered streams out before they are restored
    finally:
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
    return pybullet


p = _import_pybullet_quietly()


@dataclass(frozen=True)
class BaseState:
    """Base pose and twist in the inertial frame: position (3,) [m], unit quaternion (4,) [w, x, y, z], linear
    velocity of the base frame origin (3,) [m/s] and angular velocity (3,) [rad/s], both in inertial axes."""

    position: np.ndarray
    quat: np.ndarray
    velocity: np.ndarray
    angular_velocity: np.ndarray

    @property
    def pose(self) -> np.ndarray:
        """[position (3); quaternion (4)] (7,), the stage parameter of eq. 5.46."""
        return np.concatenate([self.position, self.quat])

    def body_twist(self) -> np.ndarray:
        """[v; w] (6,) in the BASE frame (the coordinates of eq. 5.42)."""
        R = quat_to_rotation_matrix(self.quat)
        return np.concatenate([R.T @ self.velocity, R.T @ self.angular_velocity])


def _base_placement(position, rpy_deg, fixed_base: bool) -> tuple[list[float], list[float]] | None:
    """PyBullet (position, quaternion [x, y, z, w]) of the configured initial base pose, or None (URDF pose)."""
    if position is None and rpy_deg is None:
        return None
    pos, (w, x, y, z) = placement_from_config(
        position, rpy_deg, "robot.base_initial", "e.g. base_initial: {position: [0, 0, 1], rpy_deg: [90, 0, 0]}"
    )
    return pos.tolist(), [float(x), float(y), float(z), float(w)]


def _check_timing(dt: float, control_period: float) -> int:
    """Number of physics sub-steps per control period; raises ConfigError unless it is a positive integer."""
    if not dt > 0:
        raise ConfigError("sim.dt", f"must be positive, got {dt}", "the thesis uses dt=0.005 (§6.2)")
    if not control_period > 0:
        raise ConfigError("sim.control_period", f"must be positive, got {control_period}")
    ratio = control_period / dt
    if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
        raise ConfigError(
            "sim.control_period",
            f"{control_period} s is not a multiple of sim.dt={dt} s",
            "choose dt dividing the control period, e.g. dt=0.005 for 0.01 or 0.015",
        )
    return int(round(ratio))


class PyBulletSimulator:
    """A URDF robot in its own headless PyBullet world, driven by joint torques held over ``control_period``.

    Args:
        urdf_path: URDF file; inertias are taken from the file (``URDF_USE_INERTIA_FROM_FILE``).
        dt: physics step [s] (thesis §6.2: 0.005).
        control_period: torque hold time = MPC sampling time t_s [s]; a multiple of ``dt``.
        velocity_noise_std: std of zero-mean Gaussian noise on measured joint velocities [rad/s] (§6.1: 2e-4).
        seed: seed of the measurement-noise generator (the physics itself is deterministic).
        viscous_friction: F_v, shape (nq,) [N m s/rad], one per actuated revolute joint
            (§6.2, UR10e: [8, 6, 0.5, 0.005, 0.01, 0]).
        gravity: magnitude of gravity along -z [m/s^2]; 0 for the free-floating space manipulator (§6.4).
        fixed_base: weld the base to the world; False gives a free-floating base (its state is not in
            ``true_state``; ``reset`` restores the base to its load pose at rest).
        joint_names: revolute joints to actuate, in this order; None means all revolute joints in URDF order.
            Revolute joints left out are passive (free, motors off, no friction) and not in the state.
        base_position: free base only: initial base position p0 (3,) [m] in the inertial frame (§6.4: [0, 0, 1]);
            None keeps the URDF load pose.
        base_rpy_deg: free base only: initial base attitude Theta_0 as Euler ZYX [roll, pitch, yaw] (3,) [deg]
            (Table 6.20: [90, 0, 0]); None keeps the URDF load attitude.
        base_twist: free base only: callable (q, qd) -> base twist [v; w] (6,) in the BASE frame that gives zero
            total momentum (5.42); ``reset`` uses it so that a run starting with qd0 != 0 has zero momentum. None: the
            base starts at rest (zero momentum only when qd0 = 0).

    PyBullet clamps every joint speed to 100 rad/s (its built-in default, far above any manipulator limit; changing
    it through ``changeDynamics(maxJointVelocity=...)`` in pybullet 3.2.7 makes joints brake, so it is left alone).
    URDF velocity and effort limits are NOT enforced here; the controller's constraints are, as in the thesis.

    ``true_state`` / ``measure`` use joint coordinates only, shape (2 nq,) = [q (rad), qd (rad/s)].
    """

    def __init__(
        self,
        urdf_path: str | Path,
        *,
        dt: float,
        control_period: float,
        velocity_noise_std: float,
        seed: int,
        viscous_friction: Sequence[float] | np.ndarray,
        gravity: float,
        fixed_base: bool = True,
        joint_names: Sequence[str] | None = None,
        base_position: Sequence[float] | None = None,
        base_rpy_deg: Sequence[float] | None = None,
        base_twist: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
    ) -> None:
        self.substeps = _check_timing(dt, control_period)
        if not velocity_noise_std >= 0:
            raise ConfigError("sim.velocity_noise_std", f"must be >= 0, got {velocity_noise_std}")
        if not np.isfinite(gravity):
            raise ConfigError("sim.gravity", f"must be finite, got {gravity}", "use 9.81 on earth, 0 in space")
        path = Path(urdf_path)
        if not path.is_file():
            raise MissingInputError(path, "the robot description (data/robots/*.urdf)")
        self.dt = float(dt)
        self.control_period = float(control_period)
        self.velocity_noise_std = float(velocity_noise_std)
        self.gravity = float(gravity)
        self.fixed_base = bool(fixed_base)
        self._rng = np.random.default_rng(seed)
        self._base_twist_fn = base_twist
        placement = _base_placement(base_position, base_rpy_deg, self.fixed_base)
        self._client: int | None = p.connect(p.DIRECT)  # own headless server: no GUI, no shared global state
        try:
            self._setup(path, joint_names, viscous_friction)
            if placement is not None:
                self._base_pose = placement
                p.resetBasePositionAndOrientation(self._body, *placement, physicsClientId=self._client)
        except BaseException:
            self.close()
            raise

    # -- construction -------------------------------------------------------------------------------------------
    def _setup(self, path: Path, joint_names: Sequence[str] | None, viscous_friction) -> None:
        cid = self._client
        try:
            self._body = p.loadURDF(
                str(path), useFixedBase=self.fixed_base, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=cid
            )
        except p.error as exc:
            raise ConfigError(
                "sim.urdf_path", f"PyBullet cannot load {path}: {exc}", "check the URDF (and that its mesh files exist)"
            ) from exc
        revolute: dict[str, int] = {}
        for j in range(p.getNumJoints(self._body, physicsClientId=cid)):
            info = p.getJointInfo(self._body, j, physicsClientId=cid)
            if info[2] == p.JOINT_REVOLUTE:
                revolute[info[1].decode()] = j
        if joint_names is None:
            names = list(revolute)
        else:
            names = list(joint_names)
            unknown = [n for n in names if n not in revolute]
            if unknown:
                raise ConfigError(
                    "sim.joint_names", f"not revolute joints of {path.name}: {unknown}", f"choose from {list(revolute)}"
                )
            if len(set(names)) != len(names):
                raise ConfigError("sim.joint_names", f"contains duplicates: {names}")
        if not names:
            raise ConfigError("sim.urdf_path", f"{path.name} has no revolute joints", "use a manipulator URDF")
        self.joint_names: tuple[str, ...] = tuple(names)
        self._joints = [revolute[n] for n in names]
        self.nq = len(self._joints)
        f_v = np.asarray(viscous_friction, dtype=float)
        if f_v.shape != (self.nq,):
            raise ConfigError("sim.viscous_friction", f"shape {f_v.shape} != ({self.nq},) revolute joints {names}")
        if not np.all(np.isfinite(f_v)) or np.any(f_v < 0):
            raise ConfigError("sim.viscous_friction", f"must be finite and >= 0, got {f_v.tolist()}")
        self.viscous_friction = f_v
        # Joint damping and link damping off for every link (base = -1), so -F_v qd is the only dissipation.
        for link in range(-1, p.getNumJoints(self._body, physicsClientId=cid)):
            p.changeDynamics(
                self._body, link, linearDamping=0.0, angularDamping=0.0, jointDamping=0.0, physicsClientId=cid
            )
        # Default velocity motors (target 0) act as brakes; zero force disables them for all movable joints.
        movable = [
            j
            for j in range(p.getNumJoints(self._body, physicsClientId=cid))
            if p.getJointInfo(self._body, j, physicsClientId=cid)[2] != p.JOINT_FIXED
        ]
        p.setJointMotorControlArray(
            self._body, movable, p.VELOCITY_CONTROL, forces=[0.0] * len(movable), physicsClientId=cid
        )
        p.setTimeStep(self.dt, physicsClientId=cid)
        p.setGravity(0.0, 0.0, -self.gravity, physicsClientId=cid)
        self._base_pose = p.getBasePositionAndOrientation(self._body, physicsClientId=cid)
        self.last_damping_torque = np.zeros(self.nq)
        log.debug("PyBullet %s: joints %s, %d sub-steps of %g s", path.name, names, self.substeps, self.dt)

    # -- Simulator protocol -------------------------------------------------------------------------------------
    def reset(self, q0: np.ndarray, qd0: np.ndarray) -> None:
        """Set joint angles q0 (nq,) [rad] and velocities qd0 (nq,) [rad/s]; a free base is put back at rest."""
        q0, qd0 = self._vector(q0, "q0"), self._vector(qd0, "qd0")
        cid = self._require_client()
        if not self.fixed_base:
            p.resetBasePositionAndOrientation(self._body, *self._base_pose, physicsClientId=cid)
            p.resetBaseVelocity(self._body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=cid)
        for j, q, qd in zip(self._joints, q0, qd0, strict=True):
            p.resetJointState(self._body, j, targetValue=float(q), targetVelocity=float(qd), physicsClientId=cid)
        if not self.fixed_base and self._base_twist_fn is not None and np.any(qd0 != 0):
            twist = np.asarray(self._base_twist_fn(q0, qd0), dtype=float).reshape(6)  # zero momentum (5.42)
            R = np.asarray(p.getMatrixFromQuaternion(self._base_pose[1]), dtype=float).reshape(3, 3)
            p.resetBaseVelocity(self._body, (R @ twist[:3]).tolist(), (R @ twist[3:]).tolist(), physicsClientId=cid)
        self.last_damping_torque = np.zeros(self.nq)

    def step(self, tau: np.ndarray) -> None:
        """Advance one control period with joint torque ``tau`` (nq,) [N m] held; friction re-evaluated per dt."""
        tau = self._vector(tau, "tau")
        for _ in range(self.substeps):
            self._physics_step(tau)

    def _physics_step(self, tau: np.ndarray) -> None:
        """One physics step of ``dt`` with motor torque ``tau`` (nq,) [N m]; friction -F_v qd read at this step."""
        cid = self._require_client()
        qd = self._joint_states()[1]
        damping = self._friction(qd)  # explicit joint friction, tau_applied = tau + friction
        p.setJointMotorControlArray(
            self._body, self._joints, p.TORQUE_CONTROL, forces=(tau + damping).tolist(), physicsClientId=cid
        )
        p.stepSimulation(physicsClientId=cid)
        self.last_damping_torque = damping

    def _friction(self, qd: np.ndarray) -> np.ndarray:
        """Joint friction torque at velocity qd (nq,): the viscous -F_v qd of the true model [N m]."""
        return -self.viscous_friction * qd

    def measure(self) -> Measurement:
        """Noise-free q (nq,) and qd (nq,) plus N(0, velocity_noise_std^2) noise; the noise never feeds back."""
        return self._noisy(*self._joint_states())

    def _noisy(self, q: np.ndarray, qd: np.ndarray) -> Measurement:
        noise = (
            self._rng.normal(0.0, self.velocity_noise_std, self.nq)
            if self.velocity_noise_std > 0
            else np.zeros(self.nq)
        )
        return Measurement(q=q, qd=qd + noise)

    @property
    def true_state(self) -> np.ndarray:
        """Noise-free joint state [q, qd], shape (2 nq,)."""
        return np.concatenate(self._joint_states())

    def base_state(self) -> BaseState:
        """Pose and velocity of the base (noise-free; constant for a fixed base)."""
        cid = self._require_client()
        pos, quat_xyzw = p.getBasePositionAndOrientation(self._body, physicsClientId=cid)
        v, w = p.getBaseVelocity(self._body, physicsClientId=cid)
        x, y, z, qw = quat_xyzw
        return BaseState(
            position=np.asarray(pos, float),
            quat=np.array([qw, x, y, z]),
            velocity=np.asarray(v, float),
            angular_velocity=np.asarray(w, float),
        )

    # -- lifetime ----------------------------------------------------------------------------------------------
    def close(self) -> None:
        """Disconnect this instance's PyBullet client (idempotent)."""
        if self._client is not None:
            try:
                p.disconnect(physicsClientId=self._client)
            except Exception:  # already gone (e.g. at interpreter shutdown)
                log.debug("PyBullet client %s already disconnected", self._client)
            self._client = None

    def __enter__(self) -> PyBulletSimulator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __del__(self) -> None:
        if getattr(self, "_client", None) is not None:
            self.close()

    # -- helpers -----------------------------------------------------------------------------------------------
    def _require_client(self) -> int:
        if self._client is None:
            raise GpmpcError("PyBulletSimulator is closed", "create a new simulator")
        return self._client

    def _joint_states(self) -> tuple[np.ndarray, np.ndarray]:
        states = p.getJointStates(self._body, self._joints, physicsClientId=self._require_client())
        return np.array([s[0] for s in states]), np.array([s[1] for s in states])

    def _vector(self, v: np.ndarray, what: str) -> np.ndarray:
        v = np.asarray(v, dtype=float)
        if v.shape != (self.nq,):
            raise GpmpcError(
                f"{what} has shape {v.shape}, expected ({self.nq},) for joints {list(self.joint_names)}",
                "pass one value per actuated joint",
            )
        bad = np.flatnonzero(~np.isfinite(v))
        if bad.size:
            raise NonFiniteDataError(what, int(bad[0]), "check the controller output / initial state")
        return v
