"""Closed-loop simulation of a feedback-linearised MPC on a simulated robot, logged to MCAP.

Per sampling instant k (t_k = k t_s), following the RTI split of Algorithm 2:
prepare(r_k..r_{k+N}) -> measure x_k -> feedback(x_k) -> tau_k = prior inverse dynamics (5.1) -> simulate.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from gpmpc.control.base import Controller
from gpmpc.logs.writer import LogWriter
from gpmpc.sim.base import Simulator

# Channel names, shared by the stages that read them.
T_MEASURED = "/state/measured"
T_TRUE = "/state/true"
T_REFERENCE = "/reference"
T_U = "/control/u"
T_U_MPC = "/control/u_mpc"
T_TAU = "/control/tau"
T_PRED = "/prediction/one_step"
T_GP = "/gp/prediction"
T_SOLVER = "/solver/stats"
T_MARGIN = "/solver/margins"



@dataclass
class ClosedLoopSummary:
    steps: int
    failures: int
    t_total_ms: np.ndarray  # (steps,) prepare + feedback wall time per step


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
    """
    nq = q0.shape[0]
    N = controller.horizon
    ts = sim.control_period
    need = steps + N + 1
    if reference.shape[0] < need:
        reference = np.vstack([reference, np.repeat(reference[-1:], need - reference.shape[0], axis=0)])
    torque_input = getattr(controller, "input_kind", "acceleration") == "torque"
    ref_msg = _pose_message if getattr(controller, "reference_kind", "joint") == "pose" else _joint_message(nq)
    sim.reset(q0, qd0)
    controller.reset(np.concatenate([q0, qd0]))
    times = np.zeros(steps)
    failures = 0
    for k in range(steps):
        t = k * ts
        controller.prepare(reference[k : k + N + 1])
        meas = sim.measure()
        x = meas.x
        res = controller.feedback(x)
        u = res.u if excitation is None else res.u + excitation(k)
        # torque-input controllers (NMPC (5.6)) command tau directly; /control/u then logs the torque
        tau = u if torque_input else prior_inverse_dynamics(meas.q, meas.qd, u)
        times[k] = res.t_prep_ms + res.t_feedback_ms
        failures += int(res.failed)
        if writer is not None:
            true_x = sim.true_state
            writer.write(T_MEASURED, t, {"k": k, "q": meas.q, "qd": meas.qd})
            writer.write(T_TRUE, t, {"q": true_x[:nq], "qd": true_x[nq:]})
            writer.write(T_REFERENCE, t, ref_msg(reference[k]))
            writer.write(T_U, t, {"u": u})
            if excitation is not None:
                writer.write(T_U_MPC, t, {"u": res.u})
            writer.write(T_TAU, t, {"tau": tau})
            writer.write(T_PRED, t, {"x": res.x_plan[1]})
            writer.write(T_SOLVER, t, {
                "t_prep_ms": res.t_prep_ms, "t_feedback_ms": res.t_feedback_ms,
                "t_total_ms": res.t_prep_ms + res.t_feedback_ms, "qp_iter": int(res.qp_iter),
                "status": str(res.status), "failed": bool(res.failed),
            })
            if res.margins is not None:
                writer.write(T_MARGIN, t, {"q": res.margins[1, :nq], "qd": res.margins[1, nq:]})
            if gp_eval is not None:
                mean, var = gp_eval(x, u)
                writer.write(T_GP, t, {"mean": mean, "var": var})
        sim.step(tau)
        if progress is not None:
            progress(k + 1, steps)
    if writer is not None:
        meas = sim.measure()
        true_x = sim.true_state
        t = steps * ts
        writer.write(T_MEASURED, t, {"k": steps, "q": meas.q, "qd": meas.qd})
        writer.write(T_TRUE, t, {"q": true_x[:nq], "qd": true_x[nq:]})
        writer.write(T_REFERENCE, t, ref_msg(reference[steps]))
    return ClosedLoopSummary(steps=steps, failures=failures, t_total_ms=times)


def _joint_message(nq: int) -> Callable[[np.ndarray], dict]:
    return lambda row: {"q": row[:nq], "qd": row[nq:]}


def _pose_message(row: np.ndarray) -> dict:
    return {"p": row[:3], "quat": row[3:7]}
