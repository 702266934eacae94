"""Outputs keyed by their config: a run whose composed config differs from its experiment's defaults gets a variant.

Every output path (collect log, GP artifact, evaluation log) carries a *variant* suffix. ``paths.variant`` set by the
user is used as it is. Left empty, the variant is derived from the config: the leaves of the run's *identity* that
differ from the identity of its experiment's default composition (``experiment=<name>``, plus
``controller=<name>`` for an evaluation) are hashed into ``_cfg<8 hex digits>``; a run with the experiment's
defaults keeps the plain names that `tabulate` reports. A stage's identity holds what its output depends on, so a
GP-MPC override does not re-key the data the GP was trained on:

- collect: every setting but ``gp``, ``controller`` and ``tuning``, plus ``collect_controller``: the experiment's
  data-collection controller node (linear MPC) resolved against the run's settings (a tuning value counts only
  where that controller uses it; `gpmpc collect` refuses another controller without an explicit variant);
- train: the collect identity plus ``gp``;
- evaluate: every setting but ``tuning`` (whose effect is in the resolved ``controller`` node).

Never part of an identity: where files go, what other stages do (:data:`NOT_IDENTITY`) and ``deviations`` lists.
A difference in one stage's identity keys the outputs of the stages it feeds, in this experiment and in the ones it
reads from (the GP of ``experiment.gp_source``), as a chain run with the same overrides writes them.
"""

from __future__ import annotations

import hashlib
import json
import re
from functools import lru_cache
from typing import Any

from omegaconf import DictConfig, OmegaConf

from gpmpc.errors import ConfigError

#: Top-level keys that never change a run's outputs (locations, progress output, other stages' settings).
NOT_IDENTITY = (
    "paths",
    "progress_every",
    "tabulate",
    "bench",
    "cv",
    "aggregate",
    "study",
    "eval_on",
    "allow_foreign_inputs",
    "max_qp_failure_share",
    "hydra",
)
#: Top-level keys outside each stage's identity (see the module docstring).
STAGE_EXCLUDES = {"collect": ("gp", "controller", "tuning"), "train": ("controller", "tuning"), "evaluate": ("tuning",)}
#: The controller `gpmpc collect` runs.
COLLECT_CONTROLLER = "linear_mpc"
ABSENT = "<absent>"


def compose_config(overrides: tuple[str, ...]) -> DictConfig:
    """The root config composed with ``overrides``, unresolved (inside a Hydra app through its own search path,
    otherwise from the package's conf/ in a temporary Hydra context)."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    if GlobalHydra.instance().is_initialized():
        return compose(config_name="config", overrides=list(overrides))
    from gpmpc.config_schema import register_schema
    from gpmpc.resources import conf_dir

    register_schema()
    with initialize_config_dir(config_dir=str(conf_dir()), version_base="1.3"):
        return compose(config_name="config", overrides=list(overrides))


@lru_cache(maxsize=64)
def _composed(overrides: tuple[str, ...]) -> str:
    """JSON of the unresolved composition (a pure function of the overrides, cached; callers get fresh copies)."""
    return json.dumps(OmegaConf.to_container(compose_config(overrides), resolve=False))


def default_config(overrides: tuple[str, ...]) -> DictConfig:
    """A fresh, unresolved copy of the composition of ``overrides``."""
    return OmegaConf.create(json.loads(_composed(overrides)))


def flat_leaves(cfg: DictConfig | dict) -> dict[str, Any]:
    """{dotted path: value} of every leaf of a resolved config (lists are leaves), JSON-normalised. Left out: the
    top-level keys in NOT_IDENTITY and every ``deviations`` list (documentation of a value, not a setting)."""
    data = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else cfg
    out: dict[str, Any] = {}

    def walk(node: Any, prefix: str) -> None:
        if isinstance(node, dict) and node:
            for k, v in node.items():
                if k != "deviations":
                    walk(v, f"{prefix}.{k}" if prefix else str(k))
        else:
            out[prefix] = node

    for key, value in data.items():
        if key not in NOT_IDENTITY:
            walk(value, str(key))
    return json.loads(json.dumps(out, default=str))


def _experiment(cfg: DictConfig) -> str:
    exp = OmegaConf.select(cfg, "experiment.name")
    if not exp:
        raise ConfigError("experiment.name", "missing", "select an experiment, e.g. experiment=planar2_train")
    return str(exp)


def collect_controller(cfg: DictConfig) -> dict[str, Any]:
    """The experiment's data-collection controller node resolved against ``cfg``'s other settings."""
    trial = OmegaConf.create(OmegaConf.to_container(cfg, resolve=False))
    OmegaConf.set_struct(trial, False)
    trial.controller = default_config((f"experiment={_experiment(cfg)}",)).controller
    return OmegaConf.to_container(trial, resolve=True)["controller"]


def identity(cfg: DictConfig, stage: str) -> dict[str, Any]:
    """The flat leaves ``stage``'s output depends on (see the module docstring)."""
    if stage not in STAGE_EXCLUDES:
        raise ConfigError("stage", f"unknown stage {stage!r}", f"one of {sorted(STAGE_EXCLUDES)}")
    drop = STAGE_EXCLUDES[stage]
    leaves = {k: v for k, v in flat_leaves(cfg).items() if k.split(".", 1)[0] not in drop}
    if stage != "evaluate":
        leaves.update(flat_leaves({"collect_controller": collect_controller(cfg)}))
    return leaves


def default_overrides(cfg: DictConfig, stage: str) -> tuple[str, ...]:
    """The overrides whose composition is the default of ``cfg``'s run in ``stage``."""
    exp = _experiment(cfg)
    if stage == "evaluate":
        return (f"experiment={exp}", f"controller={cfg.controller.name}")
    return (f"experiment={exp}",)


def leaf_diff(mine: dict[str, Any], reference: dict[str, Any]) -> dict[str, Any]:
    """{path: value in ``mine``} where two flat leaf maps differ (a leaf missing from ``mine``: "<absent>"). A leaf
    missing on one side and null on the other is no difference: a knob added later with the default null (off)
    leaves the runs made before it valid."""
    out = {}
    for k in sorted(set(mine) | set(reference)):
        a, b = mine.get(k, ABSENT), reference.get(k, ABSENT)
        if a != b and not (_absent_or_null(a) and _absent_or_null(b)):
            out[k] = a
    return out


def _absent_or_null(value: Any) -> bool:
    return value is None or (isinstance(value, str) and value == ABSENT)


@lru_cache(maxsize=64)
def _default_identity(overrides: tuple[str, ...], stage: str) -> str:
    return json.dumps(identity(default_config(overrides), stage))


def stage_diff(cfg: DictConfig, stage: str) -> dict[str, Any]:
    """The identity leaves of ``cfg`` in ``stage`` that differ from those of the experiment's default composition."""
    return leaf_diff(identity(cfg, stage), json.loads(_default_identity(default_overrides(cfg, stage), stage)))


def variant_of(diff: dict[str, Any]) -> str:
    """The file-stem suffix of a config difference: "" for none, else "_cfg" + 8 hex digits of its hash."""
    if not diff:
        return ""
    digest = hashlib.sha256(json.dumps(diff, sort_keys=True, default=str).encode()).hexdigest()
    return f"_cfg{digest[:8]}"


#: characters a file-stem suffix (a path variant) may hold: no path separator, so no file lands outside its folder
_SUFFIX = re.compile(r"[A-Za-z0-9_.=+,-]*")


def checked_suffix(value: object, field: str) -> str:
    """``value`` as a file-stem suffix, or ConfigError naming ``field`` when it could leave its folder (a path
    separator, "..") or holds other characters."""
    text = str(value)
    if not _SUFFIX.fullmatch(text) or ".." in text:
        raise ConfigError(
            field,
            f"{text!r} is not a file-name suffix (letters, digits and _ . = + , - only; no '..')",
            f"e.g. {field}=_s0",
        )
    return text


def explicit_variant(cfg: DictConfig) -> str:
    """``paths.variant`` as the user set it ("" when unset), checked (:func:`checked_suffix`)."""
    return checked_suffix(OmegaConf.select(cfg, "paths.variant", default="") or "", "paths.variant")


def stage_variant(cfg: DictConfig, stage: str) -> str:
    """The variant of ``stage``'s output for ``cfg``: ``paths.variant`` when set, else derived from the config."""
    return explicit_variant(cfg) or variant_of(stage_diff(cfg, stage))


def check_collect_controller(cfg: DictConfig) -> None:
    """`gpmpc collect` runs the data-collection controller (:func:`collect_controller`); another one needs an
    explicit ``paths.variant``: its log must not replace the data every later stage trains on."""
    if explicit_variant(cfg):
        return
    have = flat_leaves({"controller": OmegaConf.to_container(cfg.controller, resolve=True)})
    changed = sorted(leaf_diff(have, flat_leaves({"controller": collect_controller(cfg)})))
    if changed:
        shown = ", ".join(changed[:4]) + (" ..." if len(changed) > 4 else "")
        raise ConfigError(
            "controller",
            f"collect runs the experiment's data-collection controller "
            f"({COLLECT_CONTROLLER} with its defaults); this run changes {shown}",
            "drop the controller overrides (tuning.* overrides reach it), or name the run with "
            "paths.variant=_<name> and pass the same paths.variant to train and evaluate",
        )


def run_overrides(cfg: DictConfig) -> tuple[str, ...]:
    """The overrides the tabulated runs were made with: ``tabulate.run_overrides`` when given, else the content
    overrides of this command line (Hydra's task overrides without the experiment/controller selection and without
    keys in NOT_IDENTITY), else none."""
    given = OmegaConf.select(cfg, "tabulate.run_overrides", default=None)
    if given is not None:
        return checked_run_overrides(given)
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return ()
    kept = []
    for o in HydraConfig.get().overrides.task:
        key = str(o).split("=", 1)[0].lstrip("+~")
        if key in ("experiment", "controller") or key.split(".", 1)[0] in NOT_IDENTITY:
            continue
        kept.append(str(o))
    return tuple(kept)


def checked_run_overrides(given: Any) -> tuple[str, ...]:
    """``tabulate.run_overrides`` as a tuple of override strings, each checked as the command line is
    (:func:`gpmpc.stages.command_line.check_command_line`: types, NaN, unknown keys, code names); ConfigError naming
    ``tabulate.run_overrides`` otherwise."""
    from gpmpc.stages.command_line import check_command_line

    field = "tabulate.run_overrides"
    if not OmegaConf.is_list(given) and not isinstance(given, list | tuple):
        raise ConfigError(field, f"expected a list of overrides, got {given!r}", f"e.g. '{field}=[seed=1]' (or null)")
    entries = [str(o) for o in given]
    for i, entry in enumerate(entries):
        key = entry.lstrip("+~").split("=", 1)[0]
        if key in ("experiment", "controller") or key.split(".", 1)[0] == "hydra":
            raise ConfigError(
                f"{field}[{i}]",
                f"{entry!r} selects what tabulate sets itself (experiment, controller) or Hydra's own settings",
                "list only content overrides, e.g. seed=1 or gp.iterations=2000",
            )
    try:
        check_command_line(entries)
    except ConfigError as err:
        raise ConfigError(f"{field} ({err.field})", err.problem, err.fix) from None
    return tuple(entries)


def expected_config(cfg: DictConfig, experiment: str, controller: str) -> DictConfig:
    """The config a run of ``controller`` on ``experiment`` has when it is made with :func:`run_overrides`, with
    cfg's paths: what `gpmpc tabulate` expects to find in that run's log."""
    out = compose_config((f"experiment={experiment}", f"controller={controller}", *run_overrides(cfg)))
    OmegaConf.set_struct(out, False)
    for key, value in OmegaConf.to_container(cfg.paths, resolve=True).items():
        out.paths[key] = value
    return out


def recorded_config_diff(recorded: dict[str, Any], expected: DictConfig) -> dict[str, Any]:
    """The evaluate-identity leaves where a log's recorded (resolved) config differs from ``expected``."""
    return leaf_diff(identity(OmegaConf.create(recorded), "evaluate"), identity(expected, "evaluate"))
