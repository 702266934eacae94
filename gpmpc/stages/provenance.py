"""Inputs checked against their recorded provenance before a stage uses them.

Every log records how it was made (``run`` metadata: stage, experiment, resolved config, variant). A GP trained on
the wrong data replaces the good one without a trace, so a stage that trains or evaluates on a collect log first
checks that the log is one: written by `gpmpc collect`, for the expected experiment, robot, sampling time and number
of joints, at the expected variant. Likewise controller=gp_mpc checks that the GP artifact it loads was trained
by `gpmpc train` for the experiment, GP method and train variant it expects (:func:`check_gp_artifact`). A mismatch
is refused with the difference and the fix; ``allow_foreign_inputs: true`` (conf/config.yaml) uses such an input
deliberately, with a warning.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from omegaconf import DictConfig

from gpmpc.errors import ArtifactError, LogError
from gpmpc.logs.reader import LogData, lookup, lookup_number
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
    logged_robot = lookup(config, "robot", "name", default="?")
    if robot is not None and str(logged_robot) != robot:
        problems.append(f"its robot is '{logged_robot}', not '{robot}'")
    logged_ts = lookup_number(config, "sim", "control_period")
    if control_period is not None and (logged_ts is None or abs(logged_ts - control_period) > 1e-12):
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
    refuse_foreign(
        cfg,
        experiment,
        log.path,
        problems,
        lambda text: LogError(
            log.path,
            f"not the collect log this stage needs: {text}",
            f"run `gpmpc collect experiment={experiment}` with this run's settings, or pass "
            "allow_foreign_inputs=true to use this log deliberately",
        ),
    )


def refuse_foreign(
    cfg: DictConfig, label: str, path: Path, problems: list[str], error: Callable[[str], Exception]
) -> None:
    """Raise ``error(the problems joined)`` for an input with provenance ``problems``; with allow_foreign_inputs
    only say so (a warning line labelled ``label``); nothing for no problems."""
    if not problems:
        return
    text = "; ".join(problems)
    if bool(cfg.get("allow_foreign_inputs", False)):
        common.progress(f"[{label}] warning: using {path} although {text} (allow_foreign_inputs=true)")
        return
    raise error(text)


def check_gp_artifact(cfg: DictConfig, gp: Any, path: Path, command: str) -> None:
    """Refuse (ArtifactError) a loaded GP artifact ``path`` that was not trained for this run, unless
    ``allow_foreign_inputs``: its recorded training experiment must be ``experiment.gp_source`` (default: this
    experiment), its method ``gp.method``, and its recorded train variant (when it records one: artifacts written
    before the variant was recorded are not checked for it) ``experiment.gp_variant`` when set, else this run's
    train variant, i.e. the suffix of the file it is loaded from. An artifact that records no training experiment
    (not written by `gpmpc train`) is refused as a log without provenance is. ``command`` re-trains the expected
    GP."""
    experiment = str(cfg.experiment.get("gp_source", cfg.experiment.name))
    fixed = cfg.experiment.get("gp_variant")
    variant = common.path_variant(cfg, "train") if fixed is None else str(fixed)
    training = gp.metadata if isinstance(gp.metadata, dict) else {}
    if "experiment" not in training:
        problems = ["it records no provenance (no training experiment in its meta: not written by `gpmpc train`)"]
    else:
        problems = []
        if str(training["experiment"]) != experiment:
            problems.append(f"it was trained on experiment '{training['experiment']}', not '{experiment}'")
        if str(gp.method) != str(cfg.gp.method):
            problems.append(f"its GP method is '{gp.method}', not '{cfg.gp.method}' (gp.method)")
        if "variant" in training and str(training["variant"]) != variant:
            problems.append(
                f"its variant is '{training['variant']}', not '{variant}' (trained with other settings"
                f"{', on ' + str(training['source_log']) if 'source_log' in training else ''})"
            )
    refuse_foreign(
        cfg,
        str(cfg.experiment.name),
        path,
        problems,
        lambda text: ArtifactError(
            path,
            f"not the GP this run needs: {text}",
            f"re-train it with `{command}`, or pass allow_foreign_inputs=true to use this artifact deliberately",
        ),
    )
