"""A real UR robot (or URSim) as a velocity-commanded back end over RTDE, via the ``ur_rtde`` package (thesis §6.3).

``URRTDEInterface`` has the back-end interface of the closed loop (``command_kind = "velocity"``): ``reset`` moves
the robot to q0 with ``moveJ``; ``step(qd)`` sends ``speedJ(qd, acceleration, time)`` and waits until the end of
the control period; ``measure`` reads ``getActualQ`` / ``getActualQd``. The RTDE objects are passed in (tests use a
fake), or created by :meth:`URRTDEInterface.from_config`, which imports ``ur_rtde`` lazily.

Timing: the control period (15 ms) is not a multiple of the RTDE period (2 ms at 500 Hz), so ``step`` does not use
``waitPeriod`` (which waits one RTDE period) but sleeps until a deadline that advances by ``control_period`` per step
(a late step starts the next period at once, counted in ``overruns``).

TCP poses: RTDE reports/takes [x, y, z, rx, ry, rz] with a rotation vector; :func:`tcp_pose_to_pq` and
:func:`pq_to_tcp_pose` map it to/from [p, unit quaternion [w, x, y, z]] (A.3, A.4).
"""

from __future__ import annotations

import logging
import socket
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from gpmpc.errors import ConfigError, GpmpcError, NonFiniteDataError
from gpmpc.geometry.rotations import quat_to_rotvec, rotvec_to_quat
from gpmpc.sim.base import Measurement

log = logging.getLogger(__name__)
RTDE_PORT = 30004  # UR controller's RTDE TCP port


# ---- pure telemetry / command mappings -------------------------------------------------------------------------
def tcp_pose_to_pq(pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """RTDE TCP pose [x, y, z, rx, ry, rz] (6,) [m, rad] -> position (3,) [m], unit quaternion [w, x, y, z] (4,)
    (rotation vector -> quaternion, A.3)."""
    pose = np.asarray(pose, dtype=float).reshape(-1)
    if pose.shape != (6,):
        raise GpmpcError(f"TCP pose has shape {pose.shape}, expected (6,) [x, y, z, rx, ry, rz]")
    return pose[:3].copy(), rotvec_to_quat(pose[3:])


def pq_to_tcp_pose(p: np.ndarray, quat: np.ndarray) -> np.ndarray:
    """Position (3,) [m] and unit quaternion [w, x, y, z] (4,) -> RTDE TCP pose [x, y, z, rx, ry, rz] (6,), the
    rotation vector of the shortest representative, |r| <= pi (A.4)."""
    p, quat = np.asarray(p, dtype=float).reshape(-1), np.asarray(quat, dtype=float).reshape(-1)
    if p.shape != (3,) or quat.shape != (4,):
        raise GpmpcError(f"need p (3,) and quat (4,), got {p.shape} and {quat.shape}")
    return np.concatenate([p, quat_to_rotvec(quat / np.linalg.norm(quat))])


def speedj_arguments(qd: np.ndarray, acceleration: float, time_s: float) -> tuple[list[float], float, float]:
    """Arguments of ``RTDEControlInterface.speedJ``: joint velocities (list of 6) [rad/s], the joint acceleration
    used to reach them [rad/s^2] and the function's blocking time [s] (0 = return at once)."""
    qd = np.asarray(qd, dtype=float).reshape(-1)
    bad = np.flatnonzero(~np.isfinite(qd))
    if bad.size:
        raise NonFiniteDataError("qd_command", int(bad[0]), "check the controller output")
    return [float(v) for v in qd], float(acceleration), float(time_s)


def _require_reachable(ip: str, port: int, timeout: float) -> None:
    try:
        with socket.create_connection((ip, port), timeout=timeout):
            pass
    except OSError as exc:
        raise ConfigError(
            "sim.robot_ip",
            f"cannot reach the robot at {ip}:{port} within {timeout} s ({exc})",
            "check the IP, the network, and that the robot (or URSim) is on, in remote control",
        ) from exc


class URRTDEInterface:
    """UR robot through RTDE. ``control`` / ``receive``: ``rtde_control.RTDEControlInterface`` /
    ``rtde_receive.RTDEReceiveInterface`` objects (or fakes with the same methods).

    Args:
        control_period: MPC sampling time t_s [s].
        nq: joints (6 for UR robots).
        speedj_acceleration: acceleration ``speedJ`` uses to reach each set-point [rad/s^2].
        speedj_time: ``speedJ``'s ``time`` argument [s] (0: return at once; the set-point holds until the next one).
        movej_speed / movej_acceleration: joint speed [rad/s] and acceleration [rad/s^2] of ``moveJ`` in ``reset``.
        clock / sleep: monotonic time [s] and sleep functions (injectable for tests).
    """

    command_kind = "velocity"

    def __init__(
        self,
        control: Any,
        receive: Any,
        *,
        control_period: float,
        nq: int = 6,
        speedj_acceleration: float = 1.5,
        speedj_time: float = 0.0,
        movej_speed: float = 0.3,
        movej_acceleration: float = 0.5,
        clock: Callable[[], float] = time.perf_counter,
        sleep: Callable[[float], None] = time.sleep,
    ) -> None:
        if not control_period > 0:
            raise ConfigError("sim.control_period", f"must be positive, got {control_period}")
        for field, v in (
            ("sim.speedj_acceleration", speedj_acceleration),
            ("sim.movej_speed", movej_speed),
            ("sim.movej_acceleration", movej_acceleration),
        ):
            if not (np.isfinite(v) and v > 0):
                raise ConfigError(field, f"must be positive, got {v}")
        if not (np.isfinite(speedj_time) and speedj_time >= 0):
            raise ConfigError("sim.speedj_time", f"must be >= 0, got {speedj_time}")
        self.control, self.receive = control, receive
        self.control_period, self.nq = float(control_period), int(nq)
        self.speedj_acceleration, self.speedj_time = float(speedj_acceleration), float(speedj_time)
        self.movej_speed, self.movej_acceleration = float(movej_speed), float(movej_acceleration)
        self._clock, self._sleep = clock, sleep
        self._deadline: float | None = None
        self.overruns = 0
        self.last_applied_torque = np.full(self.nq, np.nan)

    @classmethod
    def from_config(cls, s: Any, nq: int) -> URRTDEInterface:
        """Connect as configured by conf/sim/ur_rtde.yaml (``sim`` node); ConfigError when ``ur_rtde`` is missing
        or the robot cannot be reached."""
        try:
            import rtde_control
            import rtde_receive
        except ImportError as exc:
            raise ConfigError("sim.name", f"ur_rtde is not installed ({exc})", "pip install ur-rtde") from exc
        ip = str(s.get("robot_ip") or "")
        if not ip:
            raise ConfigError("sim.robot_ip", "missing", "give the robot's (or URSim's) IP address")
        _require_reachable(ip, RTDE_PORT, float(s.get("connect_timeout", 2.0)))
        freq = float(s.get("frequency", 500.0))
        try:
            control = rtde_control.RTDEControlInterface(ip, freq)
            receive = rtde_receive.RTDEReceiveInterface(ip, freq)
        except RuntimeError as exc:
            raise ConfigError(
                "sim.robot_ip",
                f"RTDE connection to {ip} failed: {exc}",
                "put the robot in remote control mode and check that no other RTDE client runs",
            ) from exc
        return cls(
            control,
            receive,
            control_period=float(s.control_period),
            nq=nq,
            speedj_acceleration=float(s.get("speedj_acceleration", 1.5)),
            speedj_time=float(s.get("speedj_time", 0.0)),
            movej_speed=float(s.get("movej_speed", 0.3)),
            movej_acceleration=float(s.get("movej_acceleration", 0.5)),
        )

    # -- back-end interface ------------------------------------------------------------------------------------
    def reset(self, q0: np.ndarray, qd0: np.ndarray) -> None:
        """Move to q0 (nq,) [rad] with a blocking ``moveJ``; the robot can only start at rest (qd0 = 0)."""
        q0 = np.asarray(q0, dtype=float).reshape(-1)
        if q0.shape != (self.nq,) or np.any(np.asarray(qd0, dtype=float) != 0):
            raise ConfigError("experiment.qd0", "the real robot starts at rest at q0 (nq,)", "set qd0 to zeros")
        if not self.control.moveJ([float(v) for v in q0], self.movej_speed, self.movej_acceleration):
            raise GpmpcError("moveJ to q0 was refused by the robot", "check q0 is reachable and the robot is enabled")
        self._deadline = self._clock() + self.control_period
        self.overruns = 0

    def step(self, qd_command: np.ndarray) -> None:
        """Send the velocity set-point ``qd_command`` (nq,) [rad/s] and wait until the control period ends."""
        if self._deadline is None:
            raise GpmpcError("URRTDEInterface.step before reset", "call reset(q0, qd0) first")
        args = speedj_arguments(qd_command, self.speedj_acceleration, self.speedj_time)
        if len(args[0]) != self.nq:
            raise GpmpcError(f"qd_command has {len(args[0])} entries, expected {self.nq}")
        self.control.speedJ(*args)
        now = self._clock()
        if now < self._deadline:
            self._sleep(self._deadline - now)
            self._deadline += self.control_period
        else:
            self.overruns += 1
            self._deadline = now + self.control_period
        moment = getattr(self.receive, "getTargetMoment", None)
        if moment is not None:
            self.last_applied_torque = np.asarray(moment(), dtype=float)

    def measure(self) -> Measurement:
        """Joint angles ``getActualQ`` (nq,) [rad] and velocities ``getActualQd`` (nq,) [rad/s]."""
        return Measurement(
            q=np.asarray(self.receive.getActualQ(), dtype=float), qd=np.asarray(self.receive.getActualQd(), dtype=float)
        )

    @property
    def true_state(self) -> np.ndarray:
        """The measured state (the real robot has no other ground truth), shape (2 nq,)."""
        return self.measure().x

    def tcp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Actual TCP position (3,) [m] and quaternion (4,) in the robot's base frame."""
        return tcp_pose_to_pq(self.receive.getActualTCPPose())

    def close(self) -> None:
        """Stop the motion and the control script, then disconnect (idempotent)."""
        if self.control is None:
            return
        try:
            self.control.speedStop()
            self.control.stopScript()
            self.control.disconnect()
            if hasattr(self.receive, "disconnect"):
                self.receive.disconnect()
        finally:
            self.control = None
