"""Shared wrapper: run a stage function and turn gpmpc errors into a clear message and a non-zero exit."""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Any

from omegaconf import DictConfig

from gpmpc.errors import GpmpcError


def run_stage(stage: str, fn: Callable[[DictConfig], Any], cfg: DictConfig) -> Any:
    try:
        return fn(cfg)
    except GpmpcError as err:
        print(f"gpmpc {stage}: error: {err}", file=sys.stderr, flush=True)
        sys.exit(err.exit_code)
    except KeyboardInterrupt:
        print(f"gpmpc {stage}: interrupted; earlier outputs are left intact", file=sys.stderr, flush=True)
        sys.exit(130)
