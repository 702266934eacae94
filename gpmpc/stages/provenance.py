"""Inputs checked against their recorded provenance before a stage uses them.

Every log records how it was made (``run`` metadata: stage, experiment, resolved config, variant). A GP trained on
the wrong data replaces the good one without a trace, so a stage that trains or evaluates on a collect log first
checks that the log is one: written by `gpmpc collect`, for the expected experiment, robot, sampling time and number
of joints, at the expected variant. A mismatch is refused with the difference and the fix; ``allow_foreign_inputs:
true`` (conf/config.yaml) uses such a log deliberately, with a warning.
"""

from __future__ import annotations

from typing import Any

from omegaconf import DictConfig

from gpmpc.errors import LogError
from gpmpc.logs.reader import LogData
from gpmpc.stages import common


def collect_log_problems(
    log: LogData,
    *,
    experiment: str,
    robot: str | None,
    nq: int | None,
    control_period: float | None,
    variant: str | None,
) -> list[str]:
    """What in ``log``'s provenance differs from a collect log of ``experiment`` (None: not checked)."""
    run: dict[str, Any] = log.metadata.get("run", {}) or {}
    if not run:
        return ["it records no provenance (no 'run' metadata: not written by gpmpc)"]
    problems = []
    stage = str(run.get("stage", "?"))
    if stage != "collect":
        problems.append(f"it was written by `gpmpc {stage}`, not `gpmpc collect`")
    if str(run.get("experiment", "?")) != experiment:
        problems.append(f"it is a log of experiment '{run.get('experiment', '?')}', not '{experiment}'")
    config = run.get("config") if "config" in run else None
    config = log.meta_json("run", "config") if config is not None else {}
    if robot is not None and str(config.get("robot", {}).get("name", "?")) != robot:
        problems.append(f"its robot is '{config.get('robot', {}).get('name', '?')}', not '{robot}'")
    logged_ts = config.get("sim", {}).get("control_period")
    if control_period is not None and (logged_ts is None or abs(float(logged_ts) - control_period) > 1e-12):
        problems.append(f"its sampling time is {logged_ts} s, not {control_period} s")
    if nq is not None and "/state/measured" in log.topics:
        width = log.vector("/state/measured", "q").shape[1]
        if width != nq:
            problems.append(f"it has {width} joints, not {nq}")
    if variant is not None and str(run.get("variant", "")) != variant:
        problems.append(f"its variant is '{run.get('variant', '')}', not '{variant}' (made with other settings)")
    return problems


def check_collect_log(
    cfg: DictConfig, log: LogData, experiment: str, *, same_settings: bool = True, variant: str | None = None
) -> None:
    """Refuse (LogError) a log that is not ``experiment``'s collect log for ``cfg``, unless ``allow_foreign_inputs``.

    same_settings: also require this config's robot, sampling time and collect variant (``variant``, or this
    config's; False for a data set read with its own settings, e.g. a benchmark's)."""
    robot = common.build_robot(cfg)
    problems = collect_log_problems(
        log,
        experiment=experiment,
        robot=str(cfg.robot.name) if same_settings else None,
        nq=robot.limits.nq if same_settings else None,
        control_period=float(cfg.sim.control_period) if same_settings else None,
        variant=(common.path_variant(cfg, "collect") if variant is None else variant) if same_settings else None,
    )
    if not problems:
        return
    text = "; ".join(problems)
    if bool(cfg.get("allow_foreign_inputs", False)):
        common.progress(f"[{experiment}] warning: using {log.path} although {text} (allow_foreign_inputs=true)")
        return
    raise LogError(
        log.path,
        f"not the collect log this stage needs: {text}",
        f"run `gpmpc collect experiment={experiment}` with this run's settings, or pass "
        "allow_foreign_inputs=true to use this log deliberately",
    )
