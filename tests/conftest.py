"""Shared fixtures: compose the real Hydra configuration with overrides, outputs redirected to a tmp dir."""

from __future__ import annotations

from pathlib import Path

import pytest
from hydra.core.global_hydra import GlobalHydra

from gpmpc.resources import conf_dir
from gpmpc.stages.variants import compose_config

CONF = conf_dir()
EXPERIMENTS = sorted(p.stem for p in (CONF / "experiment").glob("*.yaml"))


def run_overrides(overrides: list[str]) -> str:
    """The ``tabulate.run_overrides`` override telling tabulate which overrides the runs were made with."""
    return "tabulate.run_overrides=[" + ",".join(f"'{o}'" for o in overrides) + "]"


def tabulate_only(*experiments: str) -> list[str]:
    """Overrides removing every other experiment from the default ``tabulate.experiments`` mapping."""
    from omegaconf import OmegaConf

    listed = OmegaConf.load(CONF / "tabulate" / "default.yaml").experiments
    return [f"~tabulate.experiments.{e}" for e in listed if e not in experiments]


def compose_cfg(overrides: list[str], tmp: Path | None = None):
    GlobalHydra.instance().clear()
    extra = [f"paths.data_dir={tmp / 'data'}", f"paths.results_dir={tmp / 'results'}"] if tmp else []
    return compose_config((*overrides, *extra))


@pytest.fixture
def make_cfg(tmp_path):
    def _make(*overrides: str):
        return compose_cfg(list(overrides), tmp_path)

    return _make


def run_chain(
    tmp: Path,
    experiments: tuple[str, ...],
    overrides: list[str],
    controllers: tuple[str, ...] = ("linear_mpc", "gp_mpc", "nmpc"),
) -> dict:
    """collect -> train -> evaluate every controller on each experiment, then tabulate only those experiments;
    outputs under ``tmp``. Returns tabulate's result."""
    from gpmpc.stages import rollout, tabulate, train

    for exp in experiments:
        rollout.run_collect(compose_cfg([f"experiment={exp}", *overrides], tmp))
        train.run(compose_cfg([f"experiment={exp}", *overrides], tmp))
        for ctrl in controllers:
            rollout.run_evaluate(compose_cfg([f"experiment={exp}", f"controller={ctrl}", *overrides], tmp))
    return tabulate.run(compose_cfg([*overrides, *tabulate_only(*experiments), run_overrides(overrides)], tmp))


def chain_path(kind: str, tmp: Path, exp: str, overrides: list[str], ctrl: str | None = None) -> Path:
    """Where :func:`run_chain` (or any stage run with ``overrides``) writes: "collect", "gp" or "eval" output, at the
    variant the overrides key (gpmpc.stages.variants)."""
    from gpmpc.stages import common

    cfg = compose_cfg([f"experiment={exp}", *([f"controller={ctrl}"] if ctrl else []), *overrides], tmp)
    fn = {"collect": common.collect_log_path, "gp": common.gp_artifact_path, "eval": common.evaluation_log_path}[kind]
    return fn(cfg)


def robot_cfg(name: str, **changes):
    """conf/robot/<name>.yaml with ``changes`` (dotted keys) applied, for the robot tests."""
    from omegaconf import OmegaConf

    from gpmpc.resources import conf_dir

    node = OmegaConf.load(conf_dir() / "robot" / f"{name}.yaml")
    for k, v in changes.items():
        OmegaConf.update(node, k, v, merge=False)
    return node
