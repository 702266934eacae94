"""The layout of a closed-loop run's log (collect and evaluate alike), checked before it is used.

:func:`gpmpc.closed_loop.run_closed_loop` writes, for a run of T steps, T + 1 measured states and T + 1 reference
samples (k = 0..T) and T inputs, one-step predictions and solver records (k = 0..T-1), step k at t_0 + k t_s. A log
whose topics do not have these lengths or times (cut, merged or edited) would give GP targets or metrics over
misaligned samples, or fail deep in numpy; it is refused here with the log file and the topic named.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from gpmpc import closed_loop as ch
from gpmpc.errors import ConfigError, LogError
from gpmpc.logs.reader import LogData

#: topic -> its length relative to T (the number of steps): +1 for the state-like topics, 0 for the per-step ones
RUN_TOPICS = {ch.T_MEASURED: 1, ch.T_REFERENCE: 1, ch.T_PRED: 0, ch.T_SOLVER: 0}

#: Allowed deviation of a log time from the sampling grid t_0 + k t_s, as a share of t_s. MCAP stores integer
#: nanoseconds (round(t 1e9)), so a genuine log is on the grid to within ~1 ns; 1e-3 t_s is a generous margin that
#: still refuses any dropped, duplicated or shifted sample.
TIME_TOLERANCE = 1e-3


def remake_fix(log: LogData, default_stage: str) -> str:
    """How to re-create ``log``: the stage and experiment its run metadata names (``default_stage`` when none)."""
    run = log.metadata.get("run", {})
    stage = run.get("stage") if run.get("stage") in ("collect", "evaluate") else default_stage
    return f"re-create it with `gpmpc {stage} experiment={run.get('experiment', '<experiment>')}`"


def check_run_log_layout(log: LogData, nq: int | None = None) -> int:
    """The number of steps T of a closed-loop run's log; LogError for an empty topic, topic lengths off the layout
    of the module docstring, or fields off :func:`check_run_log_fields` (``nq``: the joint count of the robot the
    run's config names, None: not checked)."""
    steps = len(log.topic(ch.T_SOLVER))
    fix = remake_fix(log, "evaluate")
    if steps == 0:
        raise LogError(log.path, f"topic '{ch.T_SOLVER}' has no messages (the run logged no step)", fix)
    for topic, extra in RUN_TOPICS.items():
        n = len(log.topic(topic))
        if n != steps + extra:
            raise LogError(
                log.path,
                f"topic '{topic}' has {n} messages, but a run of {steps} steps ('{ch.T_SOLVER}') logs "
                f"{steps + extra} (the log was cut or edited)",
                fix,
            )
    check_run_log_fields(log, nq)
    return steps


#: /solver/stats fields the metrics read -> their kind (:meth:`LogData.scalar`)
SOLVER_FIELDS = {"t_prep_ms": "number", "t_feedback_ms": "number", "t_total_ms": "number", "failed": "boolean"}
#: topic -> field -> (fixed vector length, what it is) of a task-space reference and of the floating base's state
#: (closed_loop._pose_message, _base_message)
_POSE = {"p": (3, "a position [m]"), "quat": (4, "a unit quaternion [w, x, y, z]")}
POSE_WIDTHS = {
    ch.T_REFERENCE: _POSE,
    ch.T_BASE: {**_POSE, "v": (3, "a linear velocity [m/s]"), "w": (3, "an angular velocity [rad/s]")},
}


def check_run_log_fields(log: LogData, nq: int | None = None) -> None:
    """LogError naming the topic and field unless the fields of a closed-loop log are those
    :func:`gpmpc.closed_loop.run_closed_loop` writes for a robot of nq joints: /state/measured q, qd and (joint
    space) /reference q, qd of one width nq (``nq`` when given), /prediction/one_step x = [q, qd] of width 2 nq (the
    joint state for every controller: the input-rate state of a jerk cost is not logged), a task-space /reference
    p (3), quat (4), /base/state p (3), quat (4), v (3), w (3) where logged, and the /solver/stats fields the
    metrics read (:data:`SOLVER_FIELDS`)."""
    fix = remake_fix(log, "evaluate")
    width = _with_fix(log.width, fix, ch.T_MEASURED, "q")
    if nq is not None and width != nq:
        raise LogError(
            log.path, f"'{ch.T_MEASURED}.q' has length {width}, but the robot of the run's config has {nq} joints", fix
        )
    joints = f"'{ch.T_MEASURED}.q' has {width} joints"
    want = {(ch.T_MEASURED, "qd"): (width, joints), (ch.T_PRED, "x"): (2 * width, f"[q, qd]: {joints}")}
    if not log.has_field(ch.T_REFERENCE, "p"):  # joint space
        want.update({(ch.T_REFERENCE, "q"): (width, joints), (ch.T_REFERENCE, "qd"): (width, joints)})
    for topic, widths in POSE_WIDTHS.items():
        if topic in log.topics and (topic != ch.T_REFERENCE or log.has_field(topic, "p")):
            want.update({(topic, field): spec for field, spec in widths.items()})
    for (topic, field), (n, why) in want.items():
        have = _with_fix(log.width, fix, topic, field)
        if have != n:
            raise LogError(log.path, f"'{topic}.{field}' has length {have}, expected {n} ({why})", fix)
    for field, kind in SOLVER_FIELDS.items():
        _with_fix(log.scalar, fix, ch.T_SOLVER, field, kind)


def _with_fix(read: Callable[..., Any], fix: str, *args: Any) -> Any:
    """``read(*args)``, a LogError it raises (a missing field, another type) with ``fix``."""
    try:
        return read(*args)
    except LogError as err:
        raise LogError(err.path, err.problem, fix) from None


def check_evaluation_stage(log: LogData) -> None:
    """LogError unless the log was written by `gpmpc evaluate` (a collect log, dithered for identification, is no
    evaluation run)."""
    stage = log.metadata.get("run", {}).get("stage")
    if stage != "evaluate":
        raise LogError(
            log.path,
            f"written by `gpmpc {stage}`, not by `gpmpc evaluate`" if stage else "records no stage (no run metadata)",
            "put an evaluation log there: `gpmpc evaluate experiment=<e> controller=<c>`",
        )


def trajectory_from_log(log: LogData, ts: float) -> tuple[np.ndarray, np.ndarray]:
    """The measured states x (T+1, 2 nq) = [q, qd] and applied inputs u (T, nq) of a closed-loop log, checked
    against the layout of the module docstring; q, qd and u of one length nq (the log's own joint count).

    Raises LogError (log path, topic, fix) for an empty topic, mismatched vector lengths, message counts off that
    layout, and times that are not strictly increasing, not on the t_s grid or where states and inputs differ.
    """
    if not (np.isfinite(ts) and ts > 0):
        raise ConfigError("sim.control_period", f"must be a positive number of seconds, got {ts}", "e.g. 0.01")
    fix = remake_fix(log, "collect")
    for topic in (ch.T_MEASURED, ch.T_U):
        if len(log.topic(topic)) == 0:
            raise LogError(log.path, f"topic '{topic}' has no messages", fix)
    q, qd, u = log.vector(ch.T_MEASURED, "q"), log.vector(ch.T_MEASURED, "qd"), log.vector(ch.T_U, "u")
    nq = q.shape[1]
    for name, arr in ((f"{ch.T_MEASURED}.qd", qd), (f"{ch.T_U}.u", u)):
        if arr.shape[1] != nq:
            raise LogError(
                log.path,
                f"'{name}' has length {arr.shape[1]} but '{ch.T_MEASURED}.q' has {nq} (the robot's joint count)",
                fix,
            )
    if q.shape[0] != u.shape[0] + 1:
        raise LogError(
            log.path,
            f"'{ch.T_MEASURED}' has {q.shape[0]} messages and '{ch.T_U}' {u.shape[0]}: a collect log has one state "
            f"per input plus the final state ({u.shape[0] + 1} states for {u.shape[0]} inputs)",
            fix,
        )
    _check_times(log, ts, fix)
    return np.hstack([q, qd]), u


def _check_times(log: LogData, ts: float, fix: str) -> None:
    """States strictly increasing on the grid t_0 + k t_s, each input at its state's time (TIME_TOLERANCE)."""
    tol = TIME_TOLERANCE * ts
    t_x, t_u = (log.topic(name)["t"].to_numpy(dtype=float) for name in (ch.T_MEASURED, ch.T_U))
    for topic, t in ((ch.T_MEASURED, t_x), (ch.T_U, t_u)):
        if (i := _first(np.diff(t) <= 0)) is not None:
            raise LogError(
                log.path,
                f"'{topic}' times are not strictly increasing: row {i + 1} at t = {float(t[i + 1])!r} s, row {i} at "
                f"t = {float(t[i])!r} s",
                fix,
            )
    grid = t_x[0] + ts * np.arange(t_x.shape[0])
    if (i := _first(np.abs(t_x - grid) > tol)) is not None:
        raise LogError(
            log.path,
            f"'{ch.T_MEASURED}' times are not evenly spaced at t_s = {ts} s: row {i} at t = {float(t_x[i])!r} s, "
            f"expected {float(grid[i])!r} s (tolerance {tol:.3g} s)",
            f"{fix}, or set sim.control_period to the log's sampling time",
        )
    if (i := _first(np.abs(t_u - t_x[:-1]) > tol)) is not None:
        raise LogError(
            log.path,
            f"'{ch.T_U}' row {i} at t = {float(t_u[i])!r} s does not line up with '{ch.T_MEASURED}' row {i} at "
            f"t = {float(t_x[i])!r} s (tolerance {tol:.3g} s)",
            fix,
        )


def _first(mask: np.ndarray) -> int | None:
    """The index of the first True of ``mask``, None when there is none."""
    hits = np.flatnonzero(mask)
    return int(hits[0]) if hits.size else None
