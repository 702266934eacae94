"""Which code a configuration may name: gpmpc loads no code from a value it did not ship.

Hydra imports whatever a ``_target_`` (and a logging handler's ``class`` or ``()``) names, so an override such as
``+hydra.callbacks.x._target_=torch.ops.load_library`` would load any shared library at start-up. Every such name is
therefore checked before Hydra runs (on the command line's overrides, :func:`check_override_targets`) and again
before a stage runs (on the composed config, :func:`check_config_targets`, which also covers ``--config-dir``):

- in the job's config (``controller.mpc._target_`` and the like): a name under ``gpmpc.``;
- under ``hydra.`` (callbacks, launchers, sweepers): ``gpmpc.``, Hydra's core plugins and callbacks
  (``hydra._internal.core_plugins.``, ``hydra.experimental.callbacks.``) or ``hydra_plugins.`` (the joblib, Ray and
  submitit launchers);
- logging handlers and formatters of ``hydra.job_logging`` / ``hydra.hydra_logging``: ``logging.``, ``hydra.`` or
  ``colorlog.`` (Hydra's colorlog plugin).

A name must be written out: an interpolation (``${...}``) in its place is refused, as it could resolve to anything.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from gpmpc.errors import ConfigError

JOB_PREFIXES = ("gpmpc.",)
HYDRA_PREFIXES = ("gpmpc.", "hydra._internal.core_plugins.", "hydra.experimental.callbacks.", "hydra_plugins.")
LOGGING_PREFIXES = ("logging.", "hydra.", "colorlog.")
LOGGING_SECTIONS = ("hydra.job_logging", "hydra.hydra_logging")
LOGGING_KEYS = ("class", "()")


def _prefixes(key: str) -> tuple[str, ...] | None:
    """The allowed prefixes of the code named at ``key`` (a dotted path), None when ``key`` names no code."""
    parent, _, last = key.rpartition(".")
    if any(key == s or key.startswith(s + ".") for s in LOGGING_SECTIONS) and last in LOGGING_KEYS:
        return LOGGING_PREFIXES
    if last != "_target_":
        return None
    return HYDRA_PREFIXES if key.startswith("hydra.") or parent == "hydra" else JOB_PREFIXES


def _check_name(key: str, value: Any, prefixes: tuple[str, ...]) -> None:
    ok = isinstance(value, str) and "${" not in value and value.startswith(prefixes)
    if not ok:
        raise ConfigError(
            key,
            f"names code outside what gpmpc ships: {value!r} (allowed: names under {', '.join(prefixes)})",
            "gpmpc loads no other code from a config; choose a config group instead (e.g. controller=nmpc, "
            "hydra/launcher=ray) or write the class into gpmpc",
        )


def check_tree_targets(tree: Any, path: str = "") -> None:
    """Raise ConfigError for the first name of code in ``tree`` (a plain dict/list config, rooted at ``path``) that
    is not allowed where it stands."""
    if isinstance(tree, dict):
        for k, v in tree.items():
            key = f"{path}.{k}" if path else str(k)
            prefixes = _prefixes(key)
            if prefixes is not None and not isinstance(v, dict | list):
                _check_name(key, v, prefixes)
            else:
                check_tree_targets(v, key)
    elif isinstance(tree, list):
        for i, v in enumerate(tree):
            check_tree_targets(v, f"{path}[{i}]")


def check_override_targets(overrides: Iterable[Any]) -> None:
    """:func:`check_tree_targets` of every parsed Hydra override (sweeps and ``hydra.*`` included): its key and
    each of its values."""
    for o in overrides:
        key = str(o.key_or_group)
        try:
            values = list(o.sweep_iterator()) if o.is_sweep_override() else [o.value()]
        except Exception:  # noqa: BLE001 -- glob(): expands to config files (ours) and only inside Hydra's loader
            if (prefixes := _prefixes(key)) is not None:  # a pattern is no name written out
                _check_name(key, "${" + o.input_line.split("=", 1)[-1] + "}", prefixes)
            continue
        for value in values:
            if isinstance(value, dict | list):
                check_tree_targets(value, key)
            elif (prefixes := _prefixes(key)) is not None:
                _check_name(key, value, prefixes)


def check_config_targets(job: Any, hydra: Any = None) -> None:
    """The composed config's names of code: the job's (a plain container without ``hydra``) and, when given,
    Hydra's own section."""
    check_tree_targets(job)
    if hydra is not None:
        check_tree_targets(hydra, "hydra")
