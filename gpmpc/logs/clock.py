"""Log time on a real epoch: MCAP log_time = offset + round(t 1e9) ns, with t the simulation time [s].

A writer given ``time_offset_ns`` (the run's start wall-clock time) stores it in the metadata record
``clock``; the reader subtracts it again, so its ``t`` column stays the simulation time. The offset is a
timing field: two runs of the same config differ in it and in nothing the reader returns.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from gpmpc.errors import ConfigError, LogError

#: Name of the metadata record holding the offset.
CLOCK_METADATA = "clock"
OFFSET_KEY = "log_time_offset_ns"
#: Largest accepted offset: leaves room for ~292 years of simulation time in uint64 ns.
MAX_OFFSET_NS = 2**63 - 1


def check_offset(offset_ns: object) -> int:
    """``offset_ns`` as an int in [0, 2^63); ConfigError otherwise."""
    if isinstance(offset_ns, bool) or not isinstance(offset_ns, int) or not 0 <= offset_ns <= MAX_OFFSET_NS:
        raise ConfigError(
            "time_offset_ns",
            f"must be an int in [0, 2^63) ns, got {offset_ns!r}",
            "pass time.time_ns() at the start of the run, or 0",
        )
    return offset_ns


def clock_metadata(offset_ns: int) -> dict[str, object]:
    """The ``clock`` metadata record for ``offset_ns``."""
    return {
        OFFSET_KEY: offset_ns,
        "meaning": "MCAP log_time/publish_time = log_time_offset_ns + simulation time [ns]; "
        "log_time_offset_ns is the run's start wall-clock time since the Unix epoch",
    }


def offset_from_metadata(path: Path, metadata: Mapping[str, Mapping[str, str]]) -> int:
    """The offset recorded in a log's metadata (0 when the log has no ``clock`` record)."""
    raw = metadata.get(CLOCK_METADATA, {}).get(OFFSET_KEY)
    if raw is None:
        return 0
    try:
        return check_offset(int(raw))
    except (ValueError, ConfigError) as exc:
        raise LogError(path, f"metadata '{CLOCK_METADATA}.{OFFSET_KEY}' = {raw!r} is not an offset in ns") from exc
