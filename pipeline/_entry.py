"""Shared wrapper: run a stage function and turn every failure into a clear message and a non-zero exit.

- gpmpc errors: their message and fix, their exit code (2 for bad input);
- file-system faults (read-only or missing folder, full disk, a name too long, a file where a folder belongs): the
  path, what failed and the fix, exit 2;
- Ctrl-C and SIGTERM (what `timeout`, SLURM and systemd send): the stage unwinds like an error, so every output
  being written is deleted and earlier results stay intact, exit 130 / 143 -- also when the interrupt lands inside
  a library that turns it into an error of its own (OmegaConf does, mid-access);
- a stage run with ``grouped=True`` replaces its outputs together at its end or not at all
  (:func:`gpmpc.atomic.output_group`): an interrupt or a late error never leaves new files beside old ones.

In a multirun a failed job raises :class:`StageFailed` (after the same message) instead of exiting: the launcher
marks the job FAILED, runs the others and records it in the sweep index (gpmpc/stages/sweep_index.py).
"""

from __future__ import annotations

import errno
import importlib
import signal
import sys
from collections.abc import Callable
from typing import Any

from hydra.errors import MissingConfigException
from omegaconf import DictConfig

from gpmpc.atomic import output_group
from gpmpc.config_schema import register_schema
from gpmpc.errors import GpmpcError
from gpmpc.stages.config_check import check_cli_config

register_schema()  # before @hydra.main composes conf/config.yaml, whose first default is the schema

FS_FIXES = {
    errno.EROFS: "the file system is read-only: choose writable paths.data_dir / paths.results_dir",
    errno.EACCES: "no permission: choose writable paths.data_dir / paths.results_dir or fix the permissions",
    errno.EPERM: "no permission: choose writable paths.data_dir / paths.results_dir or fix the permissions",
    errno.ENOSPC: "the disk is full: free space and run the stage again (earlier outputs are intact)",
    errno.EDQUOT: "the disk quota is exhausted: free space and run the stage again",
    errno.ENAMETOOLONG: "the file name is too long: shorten paths.variant or the output folders",
    errno.ENOTDIR: "a file stands where a folder is expected: remove or rename it",
    errno.EISDIR: "a folder stands where a file is expected: remove or rename it",
    errno.EEXIST: "a file stands where a folder is expected: remove or rename it",
    errno.ENOENT: "a folder on the path does not exist: check paths.data_dir / paths.results_dir",
}


class StageFailed(Exception):
    """A multirun job's failure (message printed; ``code`` is the exit code a single run would have had)."""

    def __init__(self, message: str, code: int) -> None:
        super().__init__(message)
        self.code = code

    def __reduce__(self):  # a process-pool launcher (joblib) sends it back to the parent: keep the code
        return (type(self), (str(self), self.code))


class Terminated(BaseException):
    """Raised by the SIGTERM handler so that the stage unwinds (outputs being written are deleted)."""


class _Signals:
    """SIGINT / SIGTERM handlers that remember the signal before they raise KeyboardInterrupt / Terminated."""

    def __init__(self) -> None:
        self.received: list[int] = []

    def __call__(self, signum: int, _frame: Any) -> None:
        self.received.append(signum)
        raise KeyboardInterrupt if signum == signal.SIGINT else Terminated(signum)


def run_stage(stage: str, target: str | Callable[[DictConfig], Any], cfg: DictConfig, *, grouped: bool = False) -> Any:
    """Check ``cfg``, then run the stage function ``target`` (a callable, or "module:function", imported after the
    check so that a bad value fails before the heavy imports), every failure turned into a message and an exit code
    (see the module docstring); ``grouped``: its outputs replace their targets together at the end."""
    signals = _Signals()
    previous = {s: signal.signal(s, signals) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        check_cli_config(cfg)
        if isinstance(target, str):
            module, function = target.split(":")
            target = getattr(importlib.import_module(module), function)
        if not grouped:
            return target(cfg)
        with output_group():
            return target(cfg)
    except GpmpcError as err:
        if signals.received:  # e.g. a check that failed because the interrupt cut a read short
            _interrupted(stage, signals.received[0])
        _fail(stage, str(err), err.exit_code)
    except MissingConfigException as err:  # an OSError to Python: a config group choice composed inside a stage
        missing = str(err.missing_cfg_file or "a config")
        options = f"choose one of {sorted(err.options)}" if err.options else "see the files of conf/"
        _fail(stage, f"no config '{missing}' ({str(err).splitlines()[0]})\n  fix: {options}", 2)
    except OSError as err:
        if signals.received:
            _interrupted(stage, signals.received[0])
        where = err.filename if err.filename is not None else "a file"
        fix = FS_FIXES.get(err.errno, "check the path and the disk")
        _fail(stage, f"cannot write or read {where}: {err.strerror or err}\n  fix: {fix}", 2)
    except KeyboardInterrupt:
        _interrupted(stage, signal.SIGINT)
    except Terminated:
        _interrupted(stage, signal.SIGTERM)
    except Exception as err:
        if signals.received:  # the interrupt surfaced as a library's own error
            _interrupted(stage, signals.received[0])
        err.raised_in_stage = True  # a fault of the stage's code (gpmpc.cli tells it from a config that does not load)
        raise
    finally:
        for s, handler in previous.items():
            if handler is not None:  # None: a handler not set from Python, which cannot be put back
                signal.signal(s, handler)


def _interrupted(stage: str, signum: int) -> None:
    if signum == signal.SIGINT:
        _fail(stage, "interrupted; earlier outputs are left intact", 130)
    _fail(stage, "terminated (SIGTERM); earlier outputs are left intact", 143)


def _fail(stage: str, message: str, code: int) -> None:
    print(f"gpmpc {stage}: error: {message}", file=sys.stderr, flush=True)
    if code not in (130, 143) and _multirun():
        raise StageFailed(message, code)
    sys.exit(code)


def _multirun() -> bool:
    from hydra.core.hydra_config import HydraConfig

    return HydraConfig.initialized() and "MULTIRUN" in str(HydraConfig.get().mode)
