"""Typed schema of the stage-level settings of ``conf/config.yaml`` (Hydra structured config).

The schema is the first entry of the root config's defaults list, so Hydra checks every command-line value and every
config file against it while composing: ``seed=abc`` or ``+sed=1`` fail at composition naming the key, before any
stage code is imported. It holds types only; the values and their documentation stay in ``conf/config.yaml``. The
config groups (robot/, controller/, gp/, ...) are typed ``Any`` here and checked against their own files by
:mod:`gpmpc.stages.config_check`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from hydra.core.config_store import ConfigStore
from omegaconf import MISSING

#: Name under which the schema is stored in Hydra's ConfigStore (the first entry of conf/config.yaml's defaults).
SCHEMA_NAME = "gpmpc_schema"


@dataclass
class PathsSchema:
    data_dir: str = MISSING
    results_dir: str = MISSING
    variant: str = MISSING


@dataclass
class CollectSchema:
    excitation_std: float = MISSING


@dataclass
class DeviationSchema:
    field: str = MISSING
    file: str = MISSING
    thesis: str = MISSING
    reason: str = MISSING


@dataclass
class RootSchema:
    # config groups (each checked against its own files), in the order of the defaults list
    robot: Any = MISSING
    trajectory: Any = MISSING
    controller: Any = MISSING
    gp: Any = MISSING
    sim: Any = MISSING
    tabulate: Any = MISSING
    bench: Any = MISSING
    cv: Any = MISSING
    aggregate: Any = MISSING
    study: Any = MISSING
    tuning: Any = MISSING
    experiment: Any = MISSING
    # stage-level settings of conf/config.yaml
    seed: int = MISSING
    paths: PathsSchema = field(default_factory=PathsSchema)
    collect: CollectSchema = field(default_factory=CollectSchema)
    deviations: list[DeviationSchema] = field(default_factory=list)
    allow_foreign_inputs: bool = MISSING
    eval_on: str | None = MISSING
    train_collect_variants: list[str] | None = None
    max_qp_failure_share: float = MISSING
    progress_every: float = MISSING


def register_schema() -> None:
    """Store the schema in Hydra's ConfigStore (idempotent; needed before the root config is composed)."""
    ConfigStore.instance().store(name=SCHEMA_NAME, node=RootSchema)
