"""Command-line values checked against the config they override, before a stage does any work.

Hydra takes ``seed=abc`` or ``+controller.mpc.horizn=5`` as they are; the first fails deep inside a stage with a
traceback, the second is silently ignored. :func:`check_against_defaults` compares every leaf of the composed config
with the same leaf of the *reference*: the composition of the same config-group choices without value overrides.
A leaf the reference does not have is an unknown key (with the nearest known name as the fix), a value whose type
does not fit the reference's (a string for a number, a scalar for a list, ...) is a type error; both name the field.

Null is a value like any other: it is taken only where the reference is null, the setting is a mapping, or a file of
this composition under conf/ sets it to null or says what null does there (the rule and how conf/ is read:
:mod:`gpmpc.stages.conf_keys`); ``sim.dt=null`` is refused ("needs a number (like 0.001), got null"), and so is
``controller.mpc.tighten=null`` ("needs true or false"), which was taken as false. A composition that lacks a key every
shipped option of its group sets (a ``--config-dir`` experiment without ``q0_deg``) is refused naming that key.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping
from typing import Any

from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from gpmpc.errors import ConfigError
from gpmpc.stages.code_targets import check_config_targets
from gpmpc.stages.conf_keys import default_choices, nullable_paths, required_keys
from gpmpc.stages.variants import compose_config

#: The largest root ``seed``.
MAX_SEED = 2**32 - 1

#: Maps whose keys the user chooses (an entry may be added with ``+``).
OPEN_MAPS = (
    "tabulate.experiments",
    "study.systems",
    "study.variants",
    "bench.reference_scale",  # per controller (conf/bench/solver.yaml)
    "bench.baselines",
    "bench.systems",
)


def _flat(data: Any, prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    if isinstance(data, dict) and data:
        for k, v in data.items():
            out.update(_flat(v, f"{prefix}.{k}" if prefix else str(k)))
    else:
        out[prefix] = data
    return out


def _kind(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "boolean"
    if isinstance(v, int):
        return "integer"
    if isinstance(v, float):
        return "number"
    if isinstance(v, str):
        return "string"
    if isinstance(v, list):
        return "list"
    return "mapping" if isinstance(v, dict) else type(v).__name__


def _fits(value: Any, reference: Any) -> bool:
    """Whether a non-null value may replace the reference's value of a leaf (numbers for numbers, ...; anything for a
    null reference). Null is decided by :func:`_null_refused`."""
    if reference is None:
        return True
    if isinstance(reference, bool):
        return isinstance(value, bool)
    if isinstance(reference, int):
        return not isinstance(value, bool) and (
            isinstance(value, int) or (isinstance(value, float) and value.is_integer())
        )
    if isinstance(reference, float):
        return not isinstance(value, bool) and isinstance(value, int | float)
    if isinstance(reference, str):
        return not isinstance(value, list | dict)
    if isinstance(reference, list):
        if not isinstance(value, list):
            return False
        numeric = [r for r in reference if r is not None]
        if numeric and all(isinstance(r, int | float) and not isinstance(r, bool) for r in numeric):
            return all(v is None or (isinstance(v, int | float) and not isinstance(v, bool)) for v in value)
        return True
    if isinstance(reference, dict):
        return isinstance(value, dict)
    return True


def check_against_defaults(cfg: DictConfig, reference: DictConfig, choices: Mapping[str, Any] | None = None) -> None:
    """Raise ConfigError for the first unknown key, ill-typed value, null where null is not documented, or missing
    key of ``cfg`` against ``reference``. ``choices``: the config-group choices both were composed with (Hydra's
    ``hydra.runtime.choices``); None: those of ``cfg``'s experiment with the default groups
    (:func:`gpmpc.stages.conf_keys.default_choices`)."""
    data = OmegaConf.to_container(cfg, resolve=False)
    mine = _flat(data)
    ref = _resolved_leaves(reference)
    if choices is None:
        experiment = OmegaConf.select(cfg, "experiment.name", default=None)
        choices = default_choices(None if experiment is None else str(experiment))
    nullable = nullable_paths(choices)
    for path, value in mine.items():
        if _non_finite(value):
            raise ConfigError(
                path,
                f"{value!r} {'holds a number that is' if isinstance(value, list) else 'is'} not finite",
                "give a finite value (the run config is recorded in every log; where a knob documents null, null "
                "switches it off)",
            )
        if path in ref:
            if value is None:
                if ref[path] is None or isinstance(ref[path], dict) or path in nullable:
                    continue
                raise _null_refused(path, ref[path])
            if not _fits(value, ref[path]) and not _interpolation(value):
                kind = _kind(ref[path])
                raise ConfigError(
                    path,
                    f"expected {'an' if kind[0] in 'aeiou' else 'a'} {kind} (like {ref[path]!r}), got {value!r}",
                    f"e.g. {path}={ref[path]!r}"
                    if not isinstance(ref[path], list)
                    else f"give a list like {ref[path]!r}",
                )
            continue
        if any(path == m or path.startswith(m + ".") for m in OPEN_MAPS):
            continue
        if any(p.startswith(path + ".") for p in ref):  # the reference holds a mapping here
            if value is None or isinstance(value, dict):  # null or an empty mapping: "none of these"
                continue
            raise ConfigError(
                path,
                f"expected a mapping (or null), got {value!r}",
                f"set the keys under it ({path}.<key>=...) or {path}=null",
            )
        parent, _, key = path.rpartition(".")
        siblings = sorted(
            {p[len(parent) + 1 :].split(".", 1)[0] for p in ref if p.startswith(parent + ".")}
            if parent
            else {p.split(".", 1)[0] for p in ref}
        )
        if not siblings and parent:
            continue  # a whole new subtree under a key the reference leaves open (e.g. null)
        raise ConfigError(
            path, f"unknown setting '{key}'" + (f" under '{parent}'" if parent else ""), unknown_key_fix(key, siblings)
        )
    check_required_keys(data, choices)


def _cli_value(value: Any) -> str:
    """``value`` as a command-line override writes it."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, list):
        return "[" + ",".join(_cli_value(v) for v in value) + "]"
    if value is None:
        return "null"
    return str(value)


def _null_refused(path: str, reference: Any) -> ConfigError:
    """The error of ``path=null`` where the reference holds ``reference`` and conf/ does not say what null does."""
    rule = "null is taken only where the default is null or conf/ says what null does"
    if isinstance(reference, bool):
        return ConfigError(path, "needs true or false, got null", f"give a value: {path}=true or {path}=false ({rule})")
    kind, value = _kind(reference), _cli_value(reference)
    override = f"'{path}={value}'" if isinstance(reference, list) else f"{path}={value}"
    return ConfigError(
        path,
        f"needs {'an' if kind[0] in 'aeiou' else 'a'} {kind} (like {value}), got null",
        f"give a value: {override} ({rule})",
    )


def _present(data: Any, path: str) -> bool:
    """Whether ``path`` is in the container ``data`` (or a value other than a mapping stands above it: a mapping
    set to null has no keys to miss)."""
    node = data
    for part in path.split("."):
        if not isinstance(node, dict):
            return True
        if part not in node:
            return False
        node = node[part]
    return True


def check_required_keys(data: dict, choices: Mapping[str, Any]) -> None:
    """ConfigError naming the config paths that every shipped option of a group sets and the composition ``data`` (a
    container) lacks, the first as the field (:func:`gpmpc.stages.conf_keys.required_keys`)."""
    for group, keys in required_keys(OPEN_MAPS).items():
        missing = [k for k in keys if not _present(data, k.path)]
        missing = [k for k in missing if not any(k.path.startswith(m.path + ".") for m in missing)]
        if missing:
            chosen = choices.get(group)
            others = ", ".join(k.path for k in missing[1:])
            raise ConfigError(
                missing[0].path,
                f"missing: every shipped {group} option sets it (conf/{group}/*.yaml)"
                + (f", {group}={chosen} does not" if chosen is not None else "")
                + (f"; missing as well: {others}" if others else ""),
                f"set {'them' if others else 'it'} in that {group} file, as {missing[0].example}",
            )


def unknown_key_fix(name: str, known: list[str], listed: bool = True) -> str:
    """The fix of an unknown setting ``name``: the nearest of the ``known`` names beside it, and (``listed``) all of
    them."""
    near = difflib.get_close_matches(name, known, n=1)
    listing = f"known settings here: {', '.join(known)}" if known and listed else ""
    if near:
        return f"did you mean '{near[0]}'?" + (f" ({listing})" if listing else "")
    return listing or "`gpmpc <stage> --cfg job` prints every setting; `+key=value` adds one to an open map"


def _resolved_leaves(reference: DictConfig) -> dict[str, Any]:
    """Leaves of ``reference``, each interpolation replaced by its value where it resolves (its type is the one a
    value given in its place must have: ``controller.mpc.horizon`` is ``${tuning.horizon}``, an integer)."""
    leaves = _flat(OmegaConf.to_container(reference, resolve=False))
    for path, value in leaves.items():
        if _interpolation(value):
            try:
                leaves[path] = OmegaConf.select(reference, path, throw_on_resolution_failure=True)
            except OmegaConfBaseException:  # one that needs a Hydra run (e.g. ${now:...}) stays as text
                continue
            if not isinstance(leaves[path], bool | int | float | str | None):
                leaves[path] = value
    return leaves


def refuse_repeats(names: list[str], field: str, fix: str) -> None:
    """ConfigError naming ``field`` when a name of ``names`` (a list setting) is given more than once: each would
    run, and count, twice."""
    repeated = list(dict.fromkeys(n for n in names if names.count(n) > 1))
    if repeated:
        raise ConfigError(field, f"lists {', '.join(repeated)} more than once (got [{','.join(names)}])", fix)


def _non_finite(value: Any) -> bool:
    """A NaN or infinite number, or a list holding one."""
    if isinstance(value, float):
        return not math.isfinite(value)
    return isinstance(value, list) and any(_non_finite(v) for v in value)


def _interpolation(value: Any) -> bool:
    return isinstance(value, str) and "${" in value


def check_root_values(cfg: DictConfig) -> None:
    """The ranges of conf/config.yaml's stage-level settings (their types are the schema's): ``seed`` in
    [0, 2**32 - 1] (what every generator it seeds takes, with room for the seed + k of restarts and CV seeds),
    ``max_qp_failure_share`` and ``progress_every`` in [0, 1], ``paths.data_dir`` / ``paths.results_dir`` not
    empty."""
    seed = cfg.get("seed")
    if isinstance(seed, int) and not isinstance(seed, bool) and not 0 <= seed <= MAX_SEED:
        raise ConfigError("seed", f"must be an integer in [0, 2**32 - 1], got {seed}", "e.g. seed=0")
    for key in ("paths.data_dir", "paths.results_dir"):  # "" would write into the working directory
        value = OmegaConf.select(cfg, key, default=None)
        if isinstance(value, str) and not value.strip():
            raise ConfigError(key, "is empty", f"name a folder, e.g. {key}=. for the working directory")
    for key, meaning in (("max_qp_failure_share", "1.0 accepts every run"), ("progress_every", "0 disables")):
        value = cfg.get(key)
        if isinstance(value, int | float) and not isinstance(value, bool) and not 0.0 <= value <= 1.0:
            raise ConfigError(key, f"must lie in [0, 1], got {value}", f"a share of the run ({meaning})")


def group_overrides(choices: Mapping[str, Any]) -> tuple[str, ...]:
    """The ``group=option`` overrides of a run's config-group choices (Hydra's ``hydra.runtime.choices``) that
    compose its reference: Hydra's own groups and groups placed elsewhere (``a@b``, ``a/b``) left out."""
    return tuple(
        f"{g}={c}"
        for g, c in choices.items()
        if c is not None and not str(g).startswith("hydra") and "@" not in str(g) and "/" not in str(g)
    )


def check_cli_config(cfg: DictConfig) -> None:
    """:func:`check_against_defaults` against the composition of this Hydra run's config-group choices (a no-op
    outside a Hydra app), then :func:`check_root_values`."""
    from hydra.core.hydra_config import HydraConfig

    if not HydraConfig.initialized():
        return
    hydra = HydraConfig.get()  # a --config-dir config was not seen by the command-line check: its code names now
    check_config_targets(OmegaConf.to_container(cfg, resolve=False), OmegaConf.to_container(hydra, resolve=False))
    choices = hydra.runtime.choices
    check_against_defaults(cfg, compose_config(group_overrides(choices)), dict(choices))
    check_root_values(cfg)
    chosen, name = choices.get("experiment"), OmegaConf.select(cfg, "experiment.name", default=None)
    if chosen is not None and name is not None and str(name) != str(chosen):  # the logs would claim another one
        raise ConfigError(
            "experiment.name",
            f"'{name}' differs from the chosen experiment '{chosen}' (every output is filed and labelled by it)",
            f"choose the experiment with experiment={name} instead of renaming experiment={chosen}",
        )
