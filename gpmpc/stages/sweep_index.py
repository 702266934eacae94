"""The index of a Hydra sweep: one JSON line per job start and end in ``<sweep dir>/index.jsonl``.

A Hydra callback (conf/config.yaml ``hydra.callbacks``), so it runs under every launcher (basic, joblib, Ray,
submitit): where the job runs, it appends its record to the index of its sweep folder. A job's records: ``start``
(job number, overrides, time) and ``end`` (status, wall time, the output the stage wrote, its error). A job with a
start and no end crashed or was killed; `gpmpc aggregate` lists it with the failed ones. :func:`read_index` skips
an unterminated last line (a cut write) and refuses any other damaged line (LogError with its line number).
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path
from typing import Any

from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf

from gpmpc.errors import LogError

INDEX = "index.jsonl"


def _append(path: Path, record: dict[str, Any]) -> None:
    """One line, written with a single O_APPEND write (parallel jobs do not interleave their lines)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    data = (json.dumps(record, default=str) + "\n").encode()
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        os.write(fd, data)
    finally:
        os.close(fd)


def _job(config: DictConfig) -> tuple[Path, dict[str, Any]] | None:
    """(index path, the job's identity) of a multirun job; None for a single run."""
    hydra = config.get("hydra")
    if hydra is None or "MULTIRUN" not in str(OmegaConf.select(hydra, "mode", default="")):
        return None
    return Path(str(hydra.sweep.dir)) / INDEX, {
        "job": int(OmegaConf.select(hydra, "job.num", default=-1)),
        "overrides": list(OmegaConf.select(hydra, "overrides.task", default=[]) or []),
        "stage": str(OmegaConf.select(hydra, "job.name", default="")),
        "pid": os.getpid(),
    }


class SweepIndex(Callback):
    """Appends ``start`` and ``end`` records of every multirun job to its sweep's index."""

    def __init__(self) -> None:
        self._t0: dict[int, float] = {}

    def on_job_start(self, config: DictConfig, **kwargs: Any) -> None:
        job = _job(config)
        if job is None:
            return
        path, rec = job
        self._t0[rec["job"]] = time.perf_counter()
        _append(path, {"event": "start", **rec, "time": time.time()})

    def on_job_end(self, config: DictConfig, job_return: Any, **kwargs: Any) -> None:
        job = _job(config)
        if job is None:
            return
        path, rec = job
        wall = time.perf_counter() - self._t0.pop(rec["job"], time.perf_counter())
        status = getattr(getattr(job_return, "status", None), "name", str(getattr(job_return, "status", "")))
        out: dict[str, Any] = {"event": "end", **rec, "status": status, "wall_s": wall, "time": time.time()}
        if status == "COMPLETED":
            value = job_return.return_value
            if isinstance(value, dict) and "path" in value:
                out["output"] = str(value["path"])
        else:
            out["error"] = str(getattr(job_return, "_return_value", "") or "")[:2000]
        _append(path, out)


def _record(path: Path, num: int, line: bytes) -> dict[str, Any]:
    """The record on line ``num`` of the index at ``path``: a JSON object with an integer ``job`` (LogError
    otherwise)."""
    fix = f"repair or delete line {num} of {path} (one JSON object per job start and end, written by SweepIndex)"
    try:
        rec = json.loads(line.decode("utf-8"))
    except ValueError as exc:  # UnicodeDecodeError and JSONDecodeError
        raise LogError(path, f"line {num} is not a JSON record ({exc})", fix) from None
    if not isinstance(rec, dict):
        raise LogError(path, f"line {num} is a JSON {type(rec).__name__}, not an object", fix)
    job = rec.get("job", -1)
    if isinstance(job, bool) or not isinstance(job, int):
        raise LogError(path, f"line {num}: 'job' must be an integer job number, got {job!r}", fix)
    if not isinstance(rec.get("overrides", []), list):
        raise LogError(path, f"line {num}: 'overrides' must be a list, got {rec['overrides']!r}", fix)
    return rec


def read_index(sweep: Path) -> dict[int, dict[str, Any]]:
    """{job number: {overrides, status (COMPLETED | FAILED | ... | NOT_FINISHED), output, wall_s, error}}.

    Each record is one ``write`` ending in its newline, so a writer killed or stopped by a full disk can only leave
    an unterminated LAST line: that line is skipped. Any other line that is not a record (binary, not JSON, not an
    object, a non-integer job number) is damage: LogError naming the index and the line."""
    jobs: dict[int, dict[str, Any]] = {}
    path = sweep / INDEX
    if not path.exists():
        return jobs
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise LogError(path, f"cannot read: {exc}", "check the sweep folder's permissions") from None
    lines = data.split(b"\n")
    for num, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        if num == len(lines):  # not followed by a newline: a record cut by its writer
            try:
                rec = _record(path, num, line)
            except LogError:
                continue
        else:
            rec = _record(path, num, line)
        job = jobs.setdefault(int(rec.get("job", -1)), {"status": "NOT_FINISHED"})
        job.update({k: v for k, v in rec.items() if k not in ("event", "time")})
        if rec.get("event") == "start":
            job["status"] = "NOT_FINISHED"
    return jobs
