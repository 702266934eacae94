"""The benchmarks' own settings (`gpmpc bench solver`, `gpmpc bench gp`), checked before anything runs: each error
names its field (exit code 2)."""

from __future__ import annotations

import numpy as np
from omegaconf import DictConfig

from gpmpc.errors import ConfigError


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


def check_gp_settings(b: DictConfig) -> None:
    """`gpmpc bench gp`, before any data is read or fit run: methods that have a gp config, at least one data set,
    and counts and tolerances in range."""
    for method in b.compare:
        if str(method) not in b.methods:
            raise ConfigError(
                "bench.compare",
                f"no gp config for method '{method}'",
                f"use one of {sorted(map(str, b.methods))} or add it to the defaults of conf/bench/gp.yaml",
            )
    if not b.datasets:
        raise ConfigError("bench.datasets", "names no data set", "e.g. bench.datasets=[ur10e_joint]")
    _integer(b, "folds", 2)
    _integer(b, "num_inducing", 1)
    _integer(b, "baseline_iterations", 0)
    _integer(b, "max_samples", int(b.folds), allow_null=True)  # each fold needs a sample
    _number(b, "noise_sems", False, "see conf/bench/gp.yaml")
    _number(b, "baseline_learning_rate", True, "see conf/bench/gp.yaml")
