"""The benchmarks' own settings (`gpmpc bench solver`, `gpmpc bench gp`), checked before anything runs: each error
names its field (exit code 2)."""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig, ListConfig

from gpmpc.errors import ConfigError
from gpmpc.stages.config_check import refuse_repeats


def _integer(b: DictConfig, key: str, low: int, allow_null: bool = False) -> None:
    """bench.<key> is an integer >= low (or null where allowed)."""
    value = b.get(key, None if allow_null else low)
    if value is None and allow_null:
        return
    if isinstance(value, bool) or not isinstance(value, int) or value < low:
        raise ConfigError(f"bench.{key}", f"must be an integer >= {low}, got {value!r}", f"e.g. bench.{key}={low}")


def _number(b: DictConfig, key: str, positive: bool, fix: str) -> None:
    """bench.<key> is a finite number > 0 (``positive``) or >= 0."""
    value = b.get(key)
    number = isinstance(value, int | float) and not isinstance(value, bool) and bool(np.isfinite(value))
    if not number or value < 0 or (positive and value == 0):
        what = "a positive number" if positive else "a number >= 0"
        raise ConfigError(f"bench.{key}", f"must be {what}, got {value!r}", fix)


def check_solver_settings(b: DictConfig) -> None:
    """`gpmpc bench solver`: the run counts are in range and every controller named in skip / systems /
    reference_scale / baselines is one of bench.controllers (a misspelt name would otherwise be ignored)."""
    _integer(b, "repeats", 1)
    _integer(b, "sqp_max_iter", 1)
    _integer(b, "noise_probe_iterations", 0)
    _number(b, "slowdown_warn", True, "e.g. bench.slowdown_warn=1.3 (see conf/bench/solver.yaml)")
    if "sqp_tol" in b:
        _number(b, "sqp_tol", True, "e.g. bench.sqp_tol=1e-8")
    known = sorted(str(n) for n in b.controllers)
    named = [("skip", n) for n in (b.get("skip") or [])]
    for field in ("systems", "reference_scale", "baselines"):
        named += [(field, n) for n in (b.get(field) or {})]
    named += [("baselines", v) for v in (b.get("baselines") or {}).values()]
    for field, name in named:
        if str(name) not in known:
            raise ConfigError(
                f"bench.{field}", f"names controller '{name}', which is not in bench.controllers", f"use one of {known}"
            )


def _names(b: DictConfig, key: str, fix: str) -> list[str]:
    """bench.<key> as a non-empty list of distinct names."""
    value = b.get(key)
    if not isinstance(value, ListConfig | list):
        raise ConfigError(f"bench.{key}", f"must be a list of names, got {value!r}", fix)
    names = [str(v) for v in value]
    if not names:
        raise ConfigError(f"bench.{key}", "is empty", fix)
    refuse_repeats(names, f"bench.{key}", f"list each once, {fix}")
    return names


def check_gp_settings(b: DictConfig) -> None:
    """`gpmpc bench gp`, before any data is read or fit run: methods that have a gp config, at least one data set,
    each named once, and counts and tolerances in range."""
    for method in _names(b, "compare", "e.g. bench.compare=[vfe,fitc,svgp]"):
        if method not in b.methods:
            raise ConfigError(
                "bench.compare",
                f"no gp config for method '{method}'",
                f"use one of {sorted(map(str, b.methods))} or add it to the defaults of conf/bench/gp.yaml",
            )
    _names(b, "datasets", "e.g. bench.datasets=[ur10e_joint]")
    _integer(b, "folds", 2)
    _integer(b, "num_inducing", 1)
    _integer(b, "baseline_iterations", 0)
    _integer(b, "max_samples", 2, allow_null=True)
    if b.get("max_samples") is not None and int(b.max_samples) < int(b.folds):  # each fold needs a sample
        raise ConfigError(
            "bench.folds",
            f"{b.folds} folds need as many samples, but bench.max_samples={b.max_samples} keeps fewer",
            "use fewer folds or raise bench.max_samples",
        )
    _number(b, "noise_sems", False, "see conf/bench/gp.yaml")
    _number(b, "baseline_learning_rate", True, "see conf/bench/gp.yaml")


def check_gp_data(b: DictConfig, name: str, n: int) -> None:
    """bench.folds and bench.num_inducing against the ``n`` samples of data set ``name`` (after max_samples), so
    the error names the bench field rather than the cv/gp field it is passed on as: K folds need K samples, and
    every fit needs at least M~ training samples (a CV fit trains on n minus the largest fold)."""
    k, m = int(b.folds), int(b.num_inducing)
    if k > n:
        raise ConfigError(
            "bench.folds", f"{k} folds but data set '{name}' has {n} samples", f"use at most bench.folds={n}"
        )
    cv = not bool(b.get("baseline_only", False)) or (int(b.baseline_iterations) > 0 and bool(b.baseline_cv))
    smallest = n - -(-n // k) if cv else n  # the largest time block has ceil(n / K) samples
    if m > smallest:
        where = f"the {smallest} training samples of a {k}-fold CV fit" if cv else f"the {n} samples"
        raise ConfigError(
            "bench.num_inducing",
            f"{m} inducing points exceed {where} on data set '{name}'",
            f"use at most bench.num_inducing={smallest}",
        )
