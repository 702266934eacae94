"""Strict MCAP reader: whole-file integrity checks, then topics as pandas DataFrames.

A log is accepted only if it is complete: start and end magic, a footer that points at a
summary section whose CRC matches, a record stream that parses to the footer with valid
chunk and data-section CRCs, and message counts that agree with the summary statistics
(those container checks live in :mod:`gpmpc.logs.integrity`).
Anything else (a file cut at any byte, flipped bytes, garbage) raises :class:`LogError`;
partial data are never returned.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from operator import attrgetter
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from mcap.records import Message

from gpmpc.errors import LogError, MissingInputError, NonFiniteDataError
from gpmpc.logs.clock import offset_from_metadata
from gpmpc.logs.integrity import MAGIC, check_envelope, parse_records
from gpmpc.logs.schema import ARRAY_KIND, TIME_COLUMN, FieldSpec, LogSchemaError, TopicSchema, fields_from_jsonschema

# MAGIC re-exported from gpmpc.logs.integrity
__all__ = ["MAGIC", "META_KINDS", "LogData", "lookup", "lookup_number", "read_log"]


@dataclass
class LogData:
    """A fully read log.

    Attributes:
        path: the file read.
        metadata: name -> key -> str (non-str values were JSON-encoded; see :meth:`meta_json`).
        topics: topic -> DataFrame with column "t" [s] (log time less the ``clock`` offset: simulation time) first,
            then one column per scalar field and columns f_0..f_{k-1} per vector field f; rows sorted by log time.
        layouts: topic -> field layout (used by :meth:`vector`).
        foreign: topic -> schema name of the topics with a foreign schema (e.g. ``foxglove.FrameTransforms``),
            checked for integrity but not decoded.
    """

    path: Path
    metadata: dict[str, dict[str, str]]
    topics: dict[str, pd.DataFrame]
    layouts: dict[str, tuple[FieldSpec, ...]] = field(default_factory=dict, repr=False)
    foreign: dict[str, str] = field(default_factory=dict)

    def topic(self, name: str) -> pd.DataFrame:
        """The DataFrame of topic ``name``; LogError listing the present topics when missing."""
        try:
            return self.topics[name]
        except KeyError:
            raise LogError(
                self.path,
                f"topic '{name}' not in log; present topics: {sorted(self.topics)}",
                "check the topic name or re-run the stage that writes it",
            ) from None

    def vector(self, topic: str, field: str) -> np.ndarray:
        """Field ``field`` of ``topic`` as floats: (n, k) for a vector, (n, 1) for a scalar."""
        df = self.topic(topic)
        cols = self._columns(topic, field, df)
        try:
            return df[cols].to_numpy(dtype=float)
        except (TypeError, ValueError) as exc:
            raise LogError(self.path, f"field '{topic}.{field}' is not numeric: {exc}") from exc

    def has_field(self, topic: str, field: str) -> bool:
        """True when ``topic`` carries a field named ``field``."""
        return any(spec.name == field for spec in self.layouts.get(topic, ()))

    def _columns(self, topic: str, field: str, df: pd.DataFrame) -> list[str]:
        for spec in self.layouts.get(topic, ()):
            if spec.name == field:
                return spec.columns()
        if field in df.columns:
            return [field]
        cols: list[str] = []
        while f"{field}_{len(cols)}" in df.columns:
            cols.append(f"{field}_{len(cols)}")
        if cols:
            return cols
        names = [s.name for s in self.layouts[topic]] if topic in self.layouts else list(df.columns)
        raise LogError(self.path, f"topic '{topic}' has no field '{field}'; fields: {names}")

    def scalar(self, topic: str, field: str, kind: str = "number") -> np.ndarray:
        """Scalar field ``field`` of ``topic`` as a 1-D array: floats for ``kind`` "number" (an integer field too),
        bools for "boolean", objects for "string"; LogError naming the topic and field when it is missing, a vector
        or of another type."""
        df = self.topic(topic)
        cols = self._columns(topic, field, df)
        spec = next((s for s in self.layouts.get(topic, ()) if s.name == field), None)
        length = spec.length if spec is not None else (None if cols == [field] else len(cols))
        have = spec.kind if spec is not None else _dtype_kind(df[cols[0]])
        if have == "integer" and kind == "number":
            have = "number"
        if length is not None or have != kind:
            shown = f"a vector of length {length}" if length is not None else f"of type {have}"
            raise LogError(
                self.path,
                f"field '{topic}.{field}' is {shown}, expected one {kind} per message",
                f"log '{field}' as one {kind} per message on '{topic}' (re-run the stage that writes it)",
            )
        col = df[cols[0]]
        if kind == "number":
            return col.to_numpy(dtype=float)
        return col.to_numpy(dtype=bool) if kind == "boolean" else col.to_numpy()

    def width(self, topic: str, field: str) -> int:
        """The number of columns of field ``field`` of ``topic`` (a vector's length, 1 for a scalar); LogError
        when it is missing."""
        return len(self._columns(topic, field, self.topic(topic)))

    def meta_json(self, name: str, key: str, kind: type | tuple[type, ...] | None = None) -> Any:
        """``json.loads(metadata[name][key])``; LogError when missing, not JSON or not of type ``kind`` (None: the
        type :data:`META_KINDS` gives the key, any type for other keys; ``object``: any type)."""
        if name not in self.metadata:
            raise LogError(self.path, f"no metadata '{name}'; present: {sorted(self.metadata)}")
        entry = self.metadata[name]
        if key not in entry:
            raise LogError(self.path, f"metadata '{name}' has no key '{key}'; keys: {sorted(entry)}")
        try:
            value = json.loads(entry[key])
        except ValueError as exc:
            raise LogError(
                self.path,
                f"metadata '{name}.{key}' is not JSON ({exc})",
                f"read plain strings as .metadata['{name}']['{key}']",
            ) from exc
        kind = META_KINDS.get((name, key), object) if kind is None else kind
        if not _is_kind(value, kind):
            stage = entry.get("stage") if name == "run" else None
            raise LogError(
                self.path,
                f"metadata '{name}.{key}' is JSON {_json_type(value)}, expected {_kind_names(kind)}",
                f"re-create the log with `gpmpc {stage}`" if stage else "re-create it with the stage that writes it",
            )
        return value


#: (metadata name, key) -> the JSON type of its value (gpmpc.stages.common.run_metadata): a dict is a JSON object
META_KINDS: dict[tuple[str, str], type] = {("run", "config"): dict, ("run", "config_diff"): dict}
_JSON_NAMES = {dict: "an object", list: "an array", str: "a string", bool: "a boolean", int: "an integer",
               float: "a number", type(None): "null"}  # fmt: skip


def _is_kind(value: Any, kind: type | tuple[type, ...]) -> bool:
    kinds = kind if isinstance(kind, tuple) else (kind,)
    if isinstance(value, bool) and bool not in kinds and object not in kinds:  # JSON true is no number
        return False
    return isinstance(value, kinds) or (isinstance(value, int) and float in kinds)


def _json_type(value: Any) -> str:
    return next((n for t, n in _JSON_NAMES.items() if type(value) is t), type(value).__name__)


def _kind_names(kind: type | tuple[type, ...]) -> str:
    return " or ".join(_JSON_NAMES.get(k, k.__name__) for k in (kind if isinstance(kind, tuple) else (kind,)))


def _dtype_kind(col: pd.Series) -> str:
    if pd.api.types.is_bool_dtype(col):
        return "boolean"
    if pd.api.types.is_integer_dtype(col):
        return "integer"
    return "number" if pd.api.types.is_float_dtype(col) else "string"


def lookup(node: Any, *keys: str, default: Any = None) -> Any:
    """``node[k0][k1]...`` of nested JSON objects (e.g. a logged run config), ``default`` where a key is missing or a
    value on the way is no object."""
    for key in keys:
        if not isinstance(node, dict) or key not in node:
            return default
        node = node[key]
    return node


def lookup_number(node: Any, *keys: str) -> float | None:
    """:func:`lookup` of a number (e.g. a logged run config's sim.control_period); None where it is missing or no
    number (a JSON boolean included)."""
    value = lookup(node, *keys)
    return float(value) if isinstance(value, int | float) and not isinstance(value, bool) else None


def read_log(path: str | Path, *, producer: str = "", require_topics: Sequence[str] = ()) -> LogData:
    """Read and verify a whole MCAP log written by :class:`gpmpc.logs.writer.LogWriter`.

    Args:
        path: the .mcap file.
        producer: the stage/command that writes it (named in error fix hints).
        require_topics: topics that must be present.
    Raises:
        MissingInputError: the file does not exist.
        LogError: truncated/corrupt file, undecodable JSON, inconsistent layout, missing topic.
        NonFiniteDataError: NaN/inf/null in a numeric field (``what="file:topic.field"``,
            ``index`` = row after sorting by log time).
    """
    path = Path(path)
    if not path.exists():
        raise MissingInputError(path, producer)
    fix = f"delete it and re-run `{producer}`" if producer else ""
    if not path.is_file():
        raise LogError(path, "not a regular file", fix)
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise LogError(path, f"cannot read: {exc}", fix) from exc
    check_envelope(path, data, fix)
    parsed = parse_records(path, data, fix)

    topics: dict[str, pd.DataFrame] = {}
    layouts: dict[str, tuple[FieldSpec, ...]] = {}
    offset = offset_from_metadata(path, parsed.metadata)
    for topic, (messages, schema) in parsed.topics.items():
        frame, layout = _topic_frame(path, topic, messages, schema, fix, offset)
        topics[topic] = frame
        layouts[topic] = layout
    missing = [name for name in require_topics if name not in topics]
    if missing:
        raise LogError(
            path,
            f"required topic(s) {missing} not in log; present topics: {sorted(topics)}",
            fix or "re-run the stage that writes it",
        )
    return LogData(path=path, metadata=parsed.metadata, topics=topics, layouts=layouts, foreign=parsed.foreign)


# ---------------------------------------------------------------------- topic decoding
_DECODER = json.JSONDecoder()
_NUMBER_TYPES = {int, float, type(None)}  # null counts as a non-finite number


def _topic_frame(
    path: Path, topic: str, messages: list[Message], schema: Any, fix: str, offset: int = 0
) -> tuple[pd.DataFrame, tuple[FieldSpec, ...]]:
    """Decode one topic's JSON messages into a DataFrame (rows sorted by log time)."""
    messages.sort(key=attrgetter("log_time"))  # stable: equal times keep file order
    rows: list[Any] = []
    for i, msg in enumerate(messages):
        try:
            rows.append(_DECODER.decode(msg.data.decode("utf-8")))
        except ValueError as exc:
            raise LogError(path, f"topic '{topic}' row {i}: message JSON does not decode ({exc})", fix) from exc
        if not isinstance(rows[-1], dict):
            raise LogError(path, f"topic '{topic}' row {i}: message is not a JSON object", fix)
    times = np.array([m.log_time - offset for m in messages], dtype=np.float64) / 1e9
    if rows:
        layout = _layout_from_row(path, topic, rows[0], fix)
    else:
        layout = fields_from_jsonschema(schema) or ()
    TopicSchema(topic, layout, path).check_columns()

    names = {spec.name for spec in layout}
    for i, row in enumerate(rows):
        if row.keys() != names:
            extra = sorted(set(row) - names)
            lacking = sorted(names - set(row))
            raise LogSchemaError(
                path,
                topic,
                str((extra or lacking)[0]),
                f"row {i} has different fields than row 0 (extra {extra}, missing {lacking})",
            )
    columns: dict[str, Any] = {TIME_COLUMN: times}
    first_bad: tuple[int, str] | None = None
    for spec in layout:
        values = [row[spec.name] for row in rows]
        arr = _column(path, topic, spec, values)
        if arr.dtype == np.float64:
            finite = np.isfinite(arr) if arr.ndim == 1 else np.isfinite(arr).all(axis=1)
            if not finite.all():
                row = int(np.argmin(finite))
                if first_bad is None or row < first_bad[0]:
                    first_bad = (row, spec.name)
        if spec.length is None:
            columns[spec.name] = arr
        else:
            columns.update(zip(spec.columns(), arr.reshape(len(rows), spec.length).T, strict=True))
    if first_bad is not None:
        raise NonFiniteDataError(f"{path}:{topic}.{first_bad[1]}", first_bad[0])
    return pd.DataFrame(columns), layout


def _layout_from_row(path: Path, topic: str, row: dict[str, Any], fix: str) -> tuple[FieldSpec, ...]:
    fields: list[FieldSpec] = []
    for name, value in row.items():
        if isinstance(value, bool):
            fields.append(FieldSpec(name, "boolean"))
        elif isinstance(value, int):
            fields.append(FieldSpec(name, "integer"))
        elif isinstance(value, float) or value is None:
            fields.append(FieldSpec(name, "number"))
        elif isinstance(value, str):
            fields.append(FieldSpec(name, "string"))
        elif isinstance(value, list) and value:
            fields.append(FieldSpec(name, ARRAY_KIND, len(value)))
        else:
            raise LogSchemaError(path, topic, name, f"unsupported JSON value {value!r} (nested or empty)", fix)
    return tuple(fields)


def _column(path: Path, topic: str, spec: FieldSpec, values: list[Any]) -> np.ndarray:
    """One field's values as an array: float64/int64/bool/object (n,) or float64 (n, k)."""
    if not values:
        empty = {"integer": np.int64, "boolean": bool, "string": object}.get(spec.kind, np.float64)
        return np.zeros((0,) if spec.length is None else (0, spec.length), dtype=empty)
    if spec.length is not None:
        for i, v in enumerate(values):
            if type(v) is not list or len(v) != spec.length:
                raise LogSchemaError(path, topic, spec.name, f"row {i} is not a vector of length {spec.length}")
        kinds = {type(x) for v in values for x in v}
        if not kinds <= _NUMBER_TYPES:
            raise LogSchemaError(path, topic, spec.name, "vector holds non-numbers")
        return np.array(values, dtype=np.float64).reshape(len(values), spec.length)
    kinds = set(map(type, values))
    if kinds <= _NUMBER_TYPES and spec.kind in ("number", "integer"):
        if kinds <= {int}:
            try:
                return np.array(values, dtype=np.int64)
            except OverflowError:
                pass
        return np.array(values, dtype=np.float64)
    if kinds == {bool} and spec.kind == "boolean":
        return np.array(values, dtype=bool)
    if kinds == {str} and spec.kind == "string":
        return np.array(values, dtype=object)
    raise LogSchemaError(path, topic, spec.name, f"mixed value types {sorted(k.__name__ for k in kinds)}")
