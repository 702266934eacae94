"""Argument checks of :func:`gpmpc.gp.training.fit_gp`: the torch device and positive numeric settings."""

from __future__ import annotations

import numpy as np
import torch

from gpmpc.errors import ConfigError


def resolve_device(device: str) -> torch.device:
    """torch device for ``device`` ("cpu" or "cuda[:i]"); ConfigError if unknown/unavailable."""
    if not isinstance(device, str) or not (device == "cpu" or device.startswith("cuda")):
        raise ConfigError("gp.device", f"unknown device {device!r}", "use 'cpu' or 'cuda'")
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ConfigError(
            "gp.device",
            "CUDA requested but torch.cuda.is_available() is False",
            "use gp.device=cpu (training M=20 SVGPs on the CPU is fast) or install a CUDA torch",
        )
    try:
        return torch.device(device)
    except RuntimeError as exc:
        raise ConfigError("gp.device", f"invalid device {device!r}: {exc}", "use 'cpu' or 'cuda'") from exc


def _positive(field: str, value, integer: bool = False, allow_zero: bool = False) -> None:
    ok = isinstance(value, int | np.integer) if integer else isinstance(value, int | float | np.number)
    if not ok or isinstance(value, bool) or not (value >= 0 if allow_zero else value > 0):
        kind = "integer" if integer else "number"
        raise ConfigError(
            field,
            f"must be a {'non-negative' if allow_zero else 'positive'} {kind}, got {value!r}",
            "fix the value in the gp config",
        )
