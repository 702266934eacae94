"""Closed-loop simulation of a feedback-linearised MPC on a simulated robot, logged to MCAP.

Per sampling instant k (t_k = k t_s), following the RTI split of Algorithm 2:
prepare(r_k..r_{k+N}) -> measure x_k -> feedback(x_k) -> tau_k = prior inverse dynamics (5.1) -> simulate.

Robot interfaces: a back end's ``command_kind`` (missing = "torque") says what ``step`` takes. "torque"
(PyBulletSimulator, ERK4Simulator) gets tau_k. "velocity" (a UR robot through RTDE ``speedJ``, or its emulation
PyBulletVelocitySimulator, thesis §6.3) gets the OCP's predicted next joint velocity qd_1* = x_plan[1][nq:] for
every controller; the torque the controller computed is then not applied. Such a back end reports the torque it
did apply (``last_applied_torque``, mean over the period), which is what /control/tau logs; /control/qd_command
logs the set-point and /control/tau {tau_computed} the controller's unapplied torque.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gpmpc.control.base import Controller
from gpmpc.errors import ConfigError, GpmpcError, NonFiniteDataError, NumericalError
from gpmpc.logs.writer import LogWriter
from gpmpc.loop_gc import DeferredCollection
from gpmpc.sim.base import Simulator

# Channel names, shared by the stages that read them.
T_MEASURED = "/state/measured"
T_TRUE = "/state/true"
T_REFERENCE = "/reference"
T_U = "/control/u"
T_U_MPC = "/control/u_mpc"
T_TAU = "/control/tau"
T_QD_COMMAND = "/control/qd_command"
T_BASE = "/base/state"
T_PRED = "/prediction/one_step"
T_GP = "/gp/prediction"
T_SOLVER = "/solver/stats"
T_MARGIN = "/solver/margins"


@dataclass
class ClosedLoopSummary:
    steps: int
    failures: int
    t_total_ms: np.ndarray  # (steps,) prepare + feedback wall time per step
    statuses: dict[str, int]  # QP status -> number of steps

    @property
    def failure_share(self) -> float:
        return self.failures / self.steps if self.steps else 0.0


def run_closed_loop(
    *,
    sim: Simulator,
    controller: Controller,
    prior_inverse_dynamics: Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray],
    reference: np.ndarray,
    q0: np.ndarray,
    qd0: np.ndarray,
    steps: int,
    writer: LogWriter | None,
    gp_eval: Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None,
    progress: Callable[[int, int], None] | None = None,
    excitation: Callable[[int], np.ndarray] | None = None,
) -> ClosedLoopSummary:
    """Run ``steps`` control periods. ``reference`` is (steps + N + 1, nx); rows past its end repeat the last.

    ``gp_eval(x, u) -> (mean, var)`` (optional) is evaluated outside the timed phases and logged.
    ``excitation(k) -> (nu,)`` (optional) is added to the controller's input before it is applied (and logged as
    /control/u), to excite the system while collecting identification data; /control/u_mpc keeps the MPC's own input.
    A controller with ``reference_kind == "pose"`` (task space) takes reference rows [p (3), quaternion (4)] of the
    end effector, logged as /reference {p, quat}; otherwise rows are [q, qd], logged as /reference {q, qd}.
    A controller with ``input_kind == "torque"`` (NMPC) is applied without the inverse dynamics: its u, and so
    /control/u and /control/u_mpc, is then the joint torque [N m] (equal to /control/tau).
    With a velocity back end (``sim.command_kind == "velocity"``) the command is qd_1* = x_plan[1][nq:] (§6.3),
    plus t_s times the excitation (its effect on qd_1 in the double integrator (5.3)); excitation then needs an
    acceleration-input controller.
    A floating-base simulator (``sim.fixed_base`` False, with ``base_state()``) logs /base/state {p, quat, v, w}
    (inertial frame) every step; a controller with ``base_params`` = 7 (task space on a floating base) gets the base
    pose measured at t_k appended to every reference row, held constant over the horizon (5.46).
    """
    nq = q0.shape[0]
    N = controller.horizon
    ts = sim.control_period
    need = steps + N + 1
    if reference.shape[0] < need:
        reference = np.vstack([reference, np.repeat(reference[-1:], need - reference.shape[0], axis=0)])
    torque_input = getattr(controller, "input_kind", "acceleration") == "torque"
    velocity_cmd = _command_kind(sim) == "velocity"
    if velocity_cmd and torque_input and excitation is not None:
        raise GpmpcError(
            "excitation with a velocity back end needs an acceleration-input controller",
            "collect with controller=linear_mpc or set collect.excitation_std=0",
        )
    ref_msg = _pose_message if getattr(controller, "reference_kind", "joint") == "pose" else _joint_message(nq)
    floating = not getattr(sim, "fixed_base", True) and hasattr(sim, "base_state")
    base_params = int(getattr(controller, "base_params", 0) or 0)
    if base_params and not floating:
        raise ConfigError(
            "sim.name",
            f"the controller needs the base pose ({base_params} stage parameters) but "
            f"{type(sim).__name__} has a fixed base",
            "simulate the floating-base robot in PyBullet",
        )
    sim.reset(q0, qd0)
    controller.reset(np.concatenate([q0, qd0]))
    times = np.zeros(steps)
    failures = 0
    statuses: dict[str, int] = {}
    with DeferredCollection() as collector:  # garbage collection outside prepare/feedback (gpmpc.loop_gc)
        for k in range(steps):
            t = k * ts
            base = sim.base_state() if floating else None
            rows = reference[k : k + N + 1]
            if base_params:  # (5.46): the current base pose, constant over the horizon
                rows = np.hstack([rows, np.tile(base.pose, (N + 1, 1))])
            controller.prepare(rows)
            meas = sim.measure()
            x = meas.x
            try:  # the controller refuses a non-finite state (RTI's x0 check): no second test per step here
                res = controller.feedback(x)
            except NonFiniteDataError as err:
                if np.isfinite(x).all():
                    raise
                raise NumericalError(  # the simulation diverged (e.g. a huge collect.excitation_std)
                    "the simulated robot",
                    f"its state became non-finite at step {k} (t = {t:g} s)",
                    "the applied inputs drove it unstable: lower collect.excitation_std, or check experiment.q0_deg / "
                    "qd0, the robot's limits and sim.*",
                ) from err
            u = res.u if excitation is None else res.u + excitation(k)
            # torque-input controllers (NMPC (5.6)) command tau directly; /control/u then logs the torque
            tau = u if torque_input else prior_inverse_dynamics(meas.q, meas.qd, u)
            # velocity interface (§6.3): send the predicted next joint velocity qd_1*; tau is computed, not applied
            qd_cmd = res.x_plan[1][nq:] + ts * (u - res.u) if velocity_cmd else None
            times[k] = res.t_prep_ms + res.t_feedback_ms
            failures += int(res.failed)
            statuses[str(res.status)] = statuses.get(str(res.status), 0) + 1
            if writer is not None:
                true_x = sim.true_state
                writer.write(T_MEASURED, t, {"k": k, "q": meas.q, "qd": meas.qd})
                writer.write(T_TRUE, t, {"q": true_x[:nq], "qd": true_x[nq:]})
                writer.write(T_REFERENCE, t, ref_msg(reference[k]))
                if base is not None:
                    writer.write(T_BASE, t, _base_message(base))
                writer.write(T_U, t, {"u": u})
                if excitation is not None:
                    writer.write(T_U_MPC, t, {"u": res.u})
                if not velocity_cmd:
                    writer.write(T_TAU, t, {"tau": tau})
                writer.write(T_PRED, t, {"x": res.x_plan[1]})
                writer.write(
                    T_SOLVER,
                    t,
                    {
                        "t_prep_ms": res.t_prep_ms,
                        "t_feedback_ms": res.t_feedback_ms,
                        "t_total_ms": res.t_prep_ms + res.t_feedback_ms,
                        "qp_iter": int(res.qp_iter),
                        "status": str(res.status),
                        "failed": bool(res.failed),
                    },
                )
                if res.margins is not None:
                    writer.write(T_MARGIN, t, {"q": res.margins[1, :nq], "qd": res.margins[1, nq:]})
                if gp_eval is not None:
                    mean, var = gp_eval(x, u)
                    writer.write(T_GP, t, {"mean": mean, "var": var})
            if velocity_cmd:
                sim.step(qd_cmd)
                if writer is not None:
                    writer.write(T_QD_COMMAND, t, {"qd": qd_cmd})
                    writer.write(T_TAU, t, {"tau": np.asarray(sim.last_applied_torque, float), "tau_computed": tau})
            else:
                sim.step(tau)
            if progress is not None:
                progress(k + 1, steps)
            collector.tick()  # after the simulation step: outside the timed phases
    if writer is not None:
        meas = sim.measure()
        true_x = sim.true_state
        t = steps * ts
        writer.write(T_MEASURED, t, {"k": steps, "q": meas.q, "qd": meas.qd})
        writer.write(T_TRUE, t, {"q": true_x[:nq], "qd": true_x[nq:]})
        writer.write(T_REFERENCE, t, ref_msg(reference[steps]))
        if floating:
            writer.write(T_BASE, t, _base_message(sim.base_state()))
    return ClosedLoopSummary(steps=steps, failures=failures, t_total_ms=times, statuses=statuses)


def _base_message(base) -> dict:
    return {"p": base.position, "quat": base.quat, "v": base.velocity, "w": base.angular_velocity}


def _command_kind(sim: Simulator) -> str:
    kind = getattr(sim, "command_kind", "torque")
    if kind not in ("torque", "velocity"):
        raise ConfigError(
            "sim.name",
            f"back end {type(sim).__name__} has command_kind '{kind}'",
            "a back end takes 'torque' or 'velocity' commands",
        )
    return kind


def _joint_message(nq: int) -> Callable[[np.ndarray], dict]:
    return lambda row: {"q": row[:nq], "qd": row[nq:]}


def _pose_message(row: np.ndarray) -> dict:
    return {"p": row[:3], "quat": row[3:7]}
