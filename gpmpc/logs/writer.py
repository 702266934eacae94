"""Atomic, deterministic MCAP writer for flat JSON messages (opens in Foxglove).

Each topic becomes one channel with ``message_encoding="json"`` and a ``jsonschema``
schema inferred from its first message (see :mod:`gpmpc.logs.schema`), its fields described from
:mod:`gpmpc.logs.descriptions`; :meth:`LogWriter.write_foreign` writes messages of a fixed foreign schema
(e.g. Foxglove's, :mod:`gpmpc.logs.foxglove`). The file is
written to a temporary sibling and moved onto the target only when the ``with`` block
exits normally, so readers never see a half-written log.
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from types import TracebackType
from typing import IO, Any

import numpy as np
from mcap.writer import CompressionType, Writer

from gpmpc.atomic import commit, open_temp, signals_deferred
from gpmpc.errors import ConfigError, LogError, NonFiniteDataError
from gpmpc.logs import descriptions as desc
from gpmpc.logs.clock import CLOCK_METADATA, check_offset, clock_metadata
from gpmpc.logs.schema import FOREIGN_SCHEMA_PREFIXES, TopicSchema

#: Called after each :meth:`LogWriter.write` with (topic, t [s], message).
Listener = Callable[[str, float, Mapping[str, Any]], None]

#: Library string stored in the MCAP header. A constant (no versions, hosts or clocks) so that
#: identical input gives byte-identical files.
LIBRARY = "gpmpc.logs"
#: Message encoding and schema encoding of every channel (Foxglove well-known values).
MESSAGE_ENCODING = "json"
SCHEMA_ENCODING = "jsonschema"

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
_NS_PER_S = 1_000_000_000
_MAX_LOG_TIME = 2**64 - 1


def _plain(obj: Any) -> Any:
    """``json.dumps`` fallback: numpy scalars/arrays, paths and mappings to plain JSON."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, Mapping):
        return dict(obj)
    raise TypeError(f"object of type {type(obj).__name__} is not JSON serialisable")


def _is_utf8(text: str) -> bool:
    """False for strings MCAP cannot store (lone surrogates)."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def encode_metadata(path: Path, name: str, data: Mapping[str, Any]) -> dict[str, str]:
    """MCAP metadata is str -> str: keep str values, JSON-encode everything else."""
    if not isinstance(name, str) or not name or not _is_utf8(name):
        raise LogError(path, f"metadata name {name!r} is not a non-empty UTF-8 string")
    if not isinstance(data, Mapping):
        raise LogError(path, f"metadata '{name}' must be a mapping, got {type(data).__name__}")
    out: dict[str, str] = {}
    for key, value in data.items():
        if not isinstance(key, str) or not _is_utf8(key):
            raise LogError(path, f"metadata '{name}': key {key!r} is not a UTF-8 string")
        if isinstance(value, str) and _is_utf8(value):
            out[key] = value
            continue
        try:
            out[key] = json.dumps(value, allow_nan=False, default=_plain)
        except ValueError as exc:
            if "Out of range float" in str(exc):
                raise NonFiniteDataError(f"metadata {name}.{key}", 0) from exc
            raise LogError(path, f"metadata '{name}.{key}': {exc}") from exc
        except TypeError as exc:
            raise LogError(path, f"metadata '{name}.{key}': {exc}", "store numbers, strings, lists or dicts") from exc
    return out


class LogWriter:
    """Write one MCAP log atomically. Use as a context manager::

        with LogWriter("runs/sim.mcap", metadata={"config": cfg}) as log:
            log.write("/state", t, {"q": q, "dq": dq})

    Args:
        path: target file; parent directories are created.
        metadata: name -> mapping written as MCAP metadata records (non-str values JSON-encoded).
        profile: MCAP header profile string (default "": no ROS/other profile).
        compression: chunk compression, "zstd" (default; Foxglove reads it), "lz4" or "none".
        chunk_size: uncompressed chunk size [bytes] before a chunk is closed (default 1 MiB).
        descriptions: topic -> field -> description (with unit) put into the schemas, on top of
            :data:`gpmpc.logs.descriptions.STANDARD`.
        time_offset_ns: added to every log/publish time (e.g. the run's start wall-clock time, so the log sits on a
            real epoch); recorded in the ``clock`` metadata and subtracted again by the reader. 0: none.
    """

    def __init__(
        self,
        path: str | Path,
        metadata: Mapping[str, Mapping[str, Any]] | None = None,
        profile: str = "",
        *,
        compression: str = "zstd",
        chunk_size: int = 1 << 20,
        descriptions: desc.Descriptions | None = None,
        time_offset_ns: int = 0,
    ) -> None:
        self.path = Path(path)
        if compression not in _COMPRESSION:
            raise ConfigError("compression", f"unknown value {compression!r}", f"use one of {sorted(_COMPRESSION)}")
        if not isinstance(chunk_size, int) or chunk_size <= 0:
            raise ConfigError("chunk_size", f"must be a positive int, got {chunk_size!r}")
        self._profile = profile
        self._compression = _COMPRESSION[compression]
        self._chunk_size = chunk_size
        self._meta_names: set[str] = set()
        self._pending_meta: list[tuple[str, dict[str, str]]] = []
        self._state = "new"
        self._tmp: Path | None = None
        self._stream: IO[bytes] | None = None
        self._mcap: Writer | None = None
        self._schemas: dict[str, TopicSchema] = {}
        self._channels: dict[str, int] = {}
        self._counts: dict[str, int] = {}
        self._foreign: dict[str, str] = {}  # topic -> schema name of write_foreign topics
        self._listeners: list[Listener] = []
        self._descriptions = desc.merged(desc.STANDARD, descriptions)
        self.time_offset_ns = check_offset(time_offset_ns)
        for name, data in (metadata or {}).items():
            self.add_metadata(name, data)
        if self.time_offset_ns:
            self.add_metadata(CLOCK_METADATA, clock_metadata(self.time_offset_ns))

    # ------------------------------------------------------------------ context manager
    def __enter__(self) -> LogWriter:
        if self._state != "new":
            raise LogError(self.path, "a LogWriter can be entered only once", "create a new LogWriter")
        with signals_deferred():  # the temporary file exists only once _discard() can find it
            self._tmp, self._stream = self._open_temp()
        try:  # __exit__ does not run when __enter__ fails (a SIGTERM while the header is written, say)
            self._mcap = Writer(
                self._stream,
                chunk_size=self._chunk_size,
                compression=self._compression,
                enable_crcs=True,
                enable_data_crcs=True,
            )
            self._mcap.start(profile=self._profile, library=LIBRARY)
            self._state = "open"
            for name, data in self._pending_meta:
                self._mcap.add_metadata(name, data)
            self._pending_meta.clear()
        except BaseException:
            self._state = "closed"
            self._discard()
            raise
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self._state = "closed"
        if exc_type is not None:
            self._discard()
            return
        try:
            if self._mcap is None or self._stream is None or self._tmp is None:
                raise LogError(self.path, "writer was not opened")
            self._mcap.finish()
            self._stream.flush()
            os.fsync(self._stream.fileno())
            self._stream.close()
            commit(self._tmp, self.path)
        except OSError as err:
            self._discard()
            raise LogError(self.path, f"could not write the log: {err}", "check the path and disk") from err
        except BaseException:
            self._discard()
            raise

    def _open_temp(self) -> tuple[Path, IO[bytes]]:
        """A new, uniquely named file beside the target (respects the umask; stale ones of dead writers removed)."""
        return open_temp(self.path)  # closed in __exit__

    def _discard(self) -> None:
        if self._stream is not None and not self._stream.closed:
            self._stream.close()
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)

    # ------------------------------------------------------------------ writing
    def _require_open(self) -> Writer:
        if self._state != "open" or self._mcap is None:
            raise LogError(
                self.path, f"writer is {self._state}, not open", "write inside `with LogWriter(...) as log:`"
            )
        return self._mcap

    def add_metadata(self, name: str, data: Mapping[str, Any]) -> None:
        """Add a metadata record ``name`` (str -> value; non-str values are JSON-encoded)."""
        if self._state == "closed":
            raise LogError(self.path, "writer is closed", "add metadata inside the `with` block")
        encoded = encode_metadata(self.path, name, data)
        if name in self._meta_names:
            raise LogError(self.path, f"metadata '{name}' added twice", "merge the maps or use another name")
        self._meta_names.add(name)
        if self._state == "open":
            self._require_open().add_metadata(name, encoded)
        else:
            self._pending_meta.append((name, encoded))

    def write(self, topic: str, t: float, msg: Mapping[str, Any]) -> None:
        """Append one message.

        Args:
            topic: channel name, e.g. "/sim/state".
            t: log time [s], finite and >= 0; stored as round(t*1e9) ns (log and publish time).
            msg: field -> float/int/bool/str or a fixed-length 1-D numeric sequence/array.
        Raises:
            LogSchemaError: fields, types or vector lengths differ from the topic's first message.
            NonFiniteDataError: a NaN/inf value (``what="topic.field"``, ``index`` = message index).
        """
        mcap = self._require_open()
        self._check_topic(topic, own=True)
        index = self._counts.get(topic, 0)
        log_time = self._log_time(topic, t, index)
        schema = self._schemas.get(topic)
        if schema is None:
            names = [str(k) for k in msg] if isinstance(msg, Mapping) else []
            schema = TopicSchema.infer(self.path, topic, msg, desc.for_topic(self._descriptions, topic, names))
            if schema.name.startswith(FOREIGN_SCHEMA_PREFIXES):
                raise LogError(
                    self.path, f"topic '{topic}' maps to the reserved schema name '{schema.name}'", "rename the topic"
                )
            data = schema.encode(msg, index)  # validate before registering anything
            schema_id = mcap.register_schema(schema.name, SCHEMA_ENCODING, schema.schema_bytes())
            self._channels[topic] = mcap.register_channel(topic, MESSAGE_ENCODING, schema_id)
            self._schemas[topic] = schema
        else:
            data = schema.encode(msg, index)
        mcap.add_message(
            self._channels[topic], log_time=log_time, data=data, publish_time=log_time, sequence=index % 2**32
        )
        self._counts[topic] = index + 1
        for listener in self._listeners:
            listener(topic, t, msg)

    def write_foreign(
        self, topic: str, t: float, msg: Mapping[str, Any], schema_name: str, schema: Mapping[str, Any]
    ) -> None:
        """Append one message of a fixed foreign JSON schema (e.g. ``foxglove.FrameTransforms``).

        The schema is registered with the topic's first message; ``msg`` is JSON-encoded as it is (nested
        objects allowed, no NaN/inf). The reader skips these topics (:attr:`LogData.foreign`).
        """
        mcap = self._require_open()
        self._check_topic(topic, own=False)
        if not schema_name.startswith(FOREIGN_SCHEMA_PREFIXES):
            raise LogError(
                self.path,
                f"topic '{topic}': schema '{schema_name}' is not a foreign schema",
                f"use a name starting with one of {FOREIGN_SCHEMA_PREFIXES}, or write()",
            )
        index = self._counts.get(topic, 0)
        log_time = self._log_time(topic, t, index)
        try:
            data = json.dumps(msg, allow_nan=False, separators=(",", ":"), default=_plain).encode()
        except ValueError as exc:
            raise NonFiniteDataError(topic, index) from exc
        if topic not in self._foreign:
            schema_id = mcap.register_schema(
                schema_name, SCHEMA_ENCODING, json.dumps(schema, separators=(",", ":")).encode()
            )
            self._channels[topic] = mcap.register_channel(topic, MESSAGE_ENCODING, schema_id)
            self._foreign[topic] = schema_name
        elif self._foreign[topic] != schema_name:
            raise LogError(self.path, f"topic '{topic}' has schema '{self._foreign[topic]}', not '{schema_name}'")
        mcap.add_message(
            self._channels[topic], log_time=log_time, data=data, publish_time=log_time, sequence=index % 2**32
        )
        self._counts[topic] = index + 1

    def add_listener(self, listener: Listener) -> None:
        """Call ``listener(topic, t, msg)`` after every later :meth:`write` (not after :meth:`write_foreign`)."""
        self._listeners.append(listener)

    def stamp(self, t: float) -> int:
        """The log time [ns] a message at simulation time ``t`` [s] gets (offset included)."""
        return self._log_time("<stamp>", t, 0)

    def _check_topic(self, topic: Any, own: bool) -> None:
        if not isinstance(topic, str) or not topic or not _is_utf8(topic):
            raise LogError(self.path, f"topic {topic!r} is not a non-empty UTF-8 string")
        other = self._foreign if own else self._schemas
        if topic in other:
            kind = "a foreign-schema" if own else "an own-schema"
            raise LogError(self.path, f"topic '{topic}' is already {kind} topic", "use another topic name")

    def _log_time(self, topic: str, t: Any, index: int) -> int:
        offset = self.time_offset_ns
        if type(t) is float and 0.0 <= t < 1.8e9:  # fast path: finite, >= 0, fits uint64 ns with any offset
            return round(t * _NS_PER_S) + offset
        if isinstance(t, bool | np.bool_) or not isinstance(t, int | float | np.integer | np.floating):
            raise LogError(self.path, f"topic '{topic}': time t={t!r} is not a number")
        if not math.isfinite(float(t)):
            raise NonFiniteDataError(f"{topic}.t", index)
        if t < 0:
            raise LogError(self.path, f"topic '{topic}': time t={t} s is negative", "log times must be >= 0")
        ns = round(float(t) * _NS_PER_S) + offset
        if ns > _MAX_LOG_TIME:
            raise LogError(self.path, f"topic '{topic}': time t={t} s does not fit in uint64 ns")
        return ns
