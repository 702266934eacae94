"""The layout of a closed-loop run's log, checked before its metrics are computed (tabulate, aggregate, study).

:func:`gpmpc.closed_loop.run_closed_loop` writes, for a run of T steps, T + 1 measured states and T + 1 reference
samples (k = 0..T) and T one-step predictions and solver records (k = 0..T-1). A log whose topics do not have these
lengths (cut, merged or edited) would give metrics over misaligned samples or fail deep in numpy; it is refused
here with the log file and the topic named.
"""

from __future__ import annotations

from gpmpc import closed_loop as ch
from gpmpc.errors import LogError
from gpmpc.logs.reader import LogData

#: topic -> its length relative to T (the number of steps): +1 for the state-like topics, 0 for the per-step ones
RUN_TOPICS = {ch.T_MEASURED: 1, ch.T_REFERENCE: 1, ch.T_PRED: 0, ch.T_SOLVER: 0}


def _producer(log: LogData) -> str:
    run = log.metadata.get("run", {})
    stage = run.get("stage") if run.get("stage") in ("collect", "evaluate") else "evaluate"
    return f"re-create it with `gpmpc {stage} experiment={run.get('experiment', '<experiment>')} ...`"


def check_run_log_layout(log: LogData) -> int:
    """The number of steps T of a closed-loop run's log; LogError for an empty topic or topic lengths off the layout
    of the module docstring."""
    steps = len(log.topic(ch.T_SOLVER))
    if steps == 0:
        raise LogError(log.path, f"topic '{ch.T_SOLVER}' has no messages (the run logged no step)", _producer(log))
    for topic, extra in RUN_TOPICS.items():
        n = len(log.topic(topic))
        if n != steps + extra:
            raise LogError(
                log.path,
                f"topic '{topic}' has {n} messages, but a run of {steps} steps ('{ch.T_SOLVER}') logs "
                f"{steps + extra} (the log was cut or edited)",
                _producer(log),
            )
    return steps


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
