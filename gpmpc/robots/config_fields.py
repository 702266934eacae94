"""Validated robot-config fields shared by the URDF robots (UR10e, space manipulator): URDF paths and per-joint
vectors, each error naming its ``robot.*`` field."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gpmpc.errors import ConfigError, MissingInputError
from gpmpc.resources import shipped_path


def resolve_urdf(cfg: Any, key: str, producer: str, example: str) -> Path:
    """The URDF file named by ``robot.<key>`` (absolute, or relative to the repository root: ``data/robots/...`` are
    the shipped descriptions, found in a checkout and in an installed wheel); ``producer`` is the command that writes
    it, ``example`` a path to suggest."""
    raw = cfg.get(key)
    if raw is None or str(raw).strip() == "":
        raise ConfigError(
            f"robot.{key}", "missing", f"give a URDF path relative to the repository root, e.g. {example}"
        )
    path = Path(str(raw))
    path = path if path.is_absolute() else shipped_path(path)
    if not path.is_file():
        raise MissingInputError(path, producer)
    return path


def joint_vector(raw: Any, field: str, n: int, positive: bool) -> np.ndarray:
    """(n,) float vector from a config list, one value per joint; > 0 (positive) or >= 0 everywhere."""
    if raw is None:
        raise ConfigError(field, "missing", f"give {n} values, one per joint")
    try:
        v = np.asarray(list(raw), dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise ConfigError(field, f"not a list of numbers: {raw!r}", f"give {n} values, one per joint") from exc
    ok = np.all(v > 0) if positive else np.all(v >= 0)
    if v.shape != (n,) or not ok:
        kind = "positive" if positive else "non-negative"
        raise ConfigError(field, f"need {n} {kind} values, got {v.tolist()}", "give one value per joint")
    return v
