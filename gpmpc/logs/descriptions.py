"""Descriptions (meaning and unit) of the fields of the pipeline's own log topics, shown by Foxglove.

:class:`gpmpc.logs.writer.LogWriter` puts them into each topic's JSON schema. A field name may be a
shell-style pattern (``lengthscales_out*``); an exact name wins over a pattern. Quaternions are unit,
scalar first [w, x, y, z]; "world" is the frame of the task-space references (the inertial frame of a
floating base).
"""

from __future__ import annotations

from collections.abc import Mapping
from fnmatch import fnmatchcase

Descriptions = Mapping[str, Mapping[str, str]]

_Q = "joint positions [rad]"
_QD = "joint velocities [rad/s]"
_ACC = "[rad/s^2]"
_GP_OUT = f"GP residual output d = B_d^+ (x_k+1 - f(x_k, u_k)), one value per joint {_ACC}"

#: topic -> field (or pattern) -> description, for every topic the pipeline stages write.
STANDARD: dict[str, dict[str, str]] = {
    "/state/measured": {
        "k": "sampling instant index k, t = k t_s [-]",
        "q": f"measured {_Q}",
        "qd": f"measured {_QD} (with measurement noise)",
    },
    "/state/true": {"q": f"true (simulator) {_Q}", "qd": f"true (simulator) {_QD}"},
    "/reference": {
        "q": f"reference {_Q}",
        "qd": f"reference {_QD}",
        "p": "reference tool position in the world frame [m]",
        "quat": "reference tool orientation in the world frame, unit quaternion [w, x, y, z] [-]",
    },
    "/base/state": {
        "p": "base position in the inertial frame [m]",
        "quat": "base orientation in the inertial frame, unit quaternion [w, x, y, z] [-]",
        "v": "base linear velocity in the inertial frame [m/s]",
        "w": "base angular velocity in the inertial frame [rad/s]",
    },
    "/control/u": {
        "u": f"applied input: joint-acceleration command {_ACC} (MPC + excitation); joint torque [N m] "
        "for torque-input controllers (NMPC)"
    },
    "/control/u_mpc": {"u": f"the MPC's own input before the excitation is added {_ACC} ([N m] for NMPC)"},
    "/control/tau": {
        "tau": "joint torque applied to the robot [N m]",
        "tau_computed": "joint torque computed by the controller, not applied (velocity interface) [N m]",
    },
    "/control/qd_command": {"qd": f"joint-velocity set-point sent to the robot {_QD}"},
    "/prediction/one_step": {"x": "predicted next state x_k+1 = [q [rad], qd [rad/s]] made at k"},
    "/solver/stats": {
        "t_prep_ms": "RTI preparation phase wall time [ms]",
        "t_feedback_ms": "RTI feedback phase wall time [ms]",
        "t_total_ms": "preparation + feedback wall time [ms]",
        "qp_iter": "QP solver iterations [-]",
        "status": "QP solver status [-]",
        "failed": "true when the QP step failed [-]",
    },
    "/solver/margins": {
        "q": "chance-constraint tightening of the joint-position bounds at k+1 [rad]",
        "qd": "chance-constraint tightening of the joint-velocity bounds at k+1 [rad/s]",
    },
    "/gp/prediction": {
        "mean": f"GP mean of the residual at (x_k, u_k) {_ACC}",
        "var": "GP variance of the residual at (x_k, u_k) [(rad/s^2)^2]",
    },
    "/gp/training": {
        "iteration": "optimiser iteration [-]",
        "objective": "training objective summed over outputs (ELBO / log marginal likelihood / bound) [nat]",
        "objective_per_output": "training objective per output [nat]",
        "rmse": f"RMSE of the GP mean on the training set per output {_ACC}",
        "noise_var": "noise variance per output [(rad/s^2)^2]",
        "signal_var": "signal variance per output [(rad/s^2)^2]",
        "lengthscales_out*": "lengthscales of one output, one per input [q [rad], qd [rad/s], u [rad/s^2]]",
        "lengthscales": "lengthscales, one per input [q [rad], qd [rad/s], u [rad/s^2]]",
        "wall_s": "wall time since training start [s]",
    },
}


def for_topic(table: Descriptions, topic: str, fields: list[str]) -> dict[str, str]:
    """field -> description for the given fields of ``topic`` (fields without one are left out)."""
    entries = table.get(topic, {})
    patterns = [(pat, text) for pat, text in entries.items() if any(c in pat for c in "*?[")]
    out: dict[str, str] = {}
    for name in fields:
        text = entries.get(name) or next((t for pat, t in patterns if fnmatchcase(name, pat)), "")
        if text:
            out[name] = text
    return out


def merged(*tables: Descriptions | None) -> dict[str, dict[str, str]]:
    """The tables combined per topic; later tables win field by field."""
    out: dict[str, dict[str, str]] = {}
    for table in tables:
        for topic, entries in (table or {}).items():
            out.setdefault(topic, {}).update(entries)
    return out
