"""JSON-schema inference and message encoding for one MCAP topic.

A topic carries flat JSON objects whose fields are scalars (number, integer, boolean,
string) or fixed-length 1-D vectors of numbers. The layout is inferred from the first
message of a topic (:meth:`TopicSchema.infer`); every later message must match it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpmpc.errors import LogError, NonFiniteDataError

#: JSON-schema dialect declared in every schema (Foxglove accepts draft 2020-12).
JSON_SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"
#: Column name reserved by the reader for the log time [s].
TIME_COLUMN = "t"

#: Schema-name prefixes of foreign (fixed, nested) schemas, e.g. Foxglove's; the reader skips their topics.
FOREIGN_SCHEMA_PREFIXES = ("foxglove.",)

SCALAR_KINDS = ("number", "integer", "boolean", "string")
ARRAY_KIND = "array"

_ENCODER = json.JSONEncoder(allow_nan=False, separators=(",", ":"), check_circular=False)


class LogSchemaError(LogError):
    """A message does not fit the layout of its topic (field names, types, vector lengths)."""

    def __init__(self, path: str | Path, topic: str, field: str, problem: str, fix: str = "") -> None:
        self.topic = topic
        self.field = field
        super().__init__(
            path,
            f"topic '{topic}', field '{field}': {problem}",
            fix or "write every message of a topic with the same fields, types and vector lengths",
        )


@dataclass(frozen=True)
class FieldSpec:
    """One message field: ``kind`` is a JSON-schema type; ``length`` is set for vectors only.

    ``description`` (meaning and unit, e.g. "joint positions [rad]") goes into the JSON schema, where Foxglove
    shows it; it does not take part in comparisons (the reader recovers layouts without it).
    """

    name: str
    kind: str
    length: int | None = None
    description: str = field(default="", compare=False)

    def columns(self) -> list[str]:
        """Reader columns: ``[name]`` for a scalar, ``[name_0, ..., name_{k-1}]`` for a vector."""
        if self.length is None:
            return [self.name]
        return [f"{self.name}_{i}" for i in range(self.length)]

    def to_jsonschema(self) -> dict[str, Any]:
        """JSON-schema fragment for this field."""
        out: dict[str, Any] = {"type": self.kind if self.length is None else ARRAY_KIND}
        if self.length is not None:
            out.update(items={"type": "number"}, minItems=self.length, maxItems=self.length)
        if self.description:
            out["description"] = self.description
        return out


_EXACT_KINDS = {float: "number", int: "integer", bool: "boolean", str: "string"}
_NUMERIC = ("number", "integer")


def scalar_kind(value: Any) -> str | None:
    """JSON-schema type of a scalar (python or numpy), or None when it is not a supported scalar."""
    kind = _EXACT_KINDS.get(type(value))  # fast path for plain python scalars
    if kind is not None:
        return kind
    if isinstance(value, bool | np.bool_):
        return "boolean"
    if isinstance(value, int | np.integer):
        return "integer"
    if isinstance(value, float | np.floating):
        return "number"
    if isinstance(value, str):
        return "string"
    return None


def _as_vector(value: Any) -> list[Any] | None:
    """A 1-D list from a list/tuple/ndarray, or None when ``value`` is not a sequence."""
    if isinstance(value, np.ndarray):
        return value.tolist() if value.ndim == 1 else None
    if isinstance(value, list | tuple):
        return list(value)
    return None


@dataclass(frozen=True)
class TopicSchema:
    """Layout of one topic: ordered fields. ``path`` is only used in error messages."""

    topic: str
    fields: tuple[FieldSpec, ...]
    path: Path

    @property
    def name(self) -> str:
        """Schema name shown in Foxglove, derived from the topic (``/a/b`` -> ``a.b``)."""
        return self.topic.strip("/").replace("/", ".") or "root"

    @classmethod
    def infer(
        cls, path: str | Path, topic: str, msg: Mapping[str, Any], descriptions: Mapping[str, str] | None = None
    ) -> TopicSchema:
        """Infer the layout from the first message of ``topic``.

        Scalars map to number/integer/boolean/string; 1-D sequences (lists, tuples, numpy
        arrays) of numbers map to arrays of number with ``minItems = maxItems = len``.
        ``descriptions``: field name -> description (with unit); fields without one get none.
        """
        describe = (descriptions or {}).get
        path = Path(path)
        if not isinstance(msg, Mapping):
            raise LogSchemaError(path, topic, "<message>", f"expected a mapping, got {type(msg).__name__}")
        fields: list[FieldSpec] = []
        for name, value in msg.items():
            if not isinstance(name, str) or not name:
                raise LogSchemaError(path, topic, str(name), "field names must be non-empty strings")
            kind = scalar_kind(value)
            if kind is not None:
                fields.append(FieldSpec(name, kind, description=describe(name, "")))
                continue
            vec = _as_vector(value)
            if vec is None:
                raise LogSchemaError(
                    path,
                    topic,
                    name,
                    f"unsupported value of type {type(value).__name__}",
                    "use float/int/bool/str or a 1-D sequence / numpy array of numbers",
                )
            if not vec:
                raise LogSchemaError(path, topic, name, "empty vector", "log vectors of length >= 1")
            for item in vec:
                if scalar_kind(item) not in _NUMERIC:
                    raise LogSchemaError(
                        path,
                        topic,
                        name,
                        f"vector element {item!r} is not a number",
                        "vectors must hold numbers only (no nesting, bools or strings)",
                    )
            fields.append(FieldSpec(name, ARRAY_KIND, len(vec), describe(name, "")))
        schema = cls(topic, tuple(fields), path)
        schema.check_columns()
        return schema

    def check_columns(self) -> None:
        """Raise LogSchemaError when two fields (or a field and 't') map to the same column."""
        seen: dict[str, str] = {TIME_COLUMN: "<log time>"}
        for spec in self.fields:
            for col in spec.columns():
                if col in seen:
                    raise LogSchemaError(
                        self.path,
                        self.topic,
                        spec.name,
                        f"column '{col}' collides with field {seen[col]}",
                        f"rename the field ('{TIME_COLUMN}' is reserved and vector f expands to f_0, f_1, ...)",
                    )
                seen[col] = f"'{spec.name}'"

    def to_jsonschema(self) -> dict[str, Any]:
        """The JSON Schema (draft 2020-12) of this topic's messages."""
        return {
            "$schema": JSON_SCHEMA_DIALECT,
            "title": self.name,
            "type": "object",
            "properties": {spec.name: spec.to_jsonschema() for spec in self.fields},
            "required": [spec.name for spec in self.fields],
            "additionalProperties": False,
        }

    def schema_bytes(self) -> bytes:
        """Deterministic UTF-8 JSON encoding of :meth:`to_jsonschema`."""
        return json.dumps(self.to_jsonschema(), separators=(",", ":")).encode()

    def encode(self, msg: Mapping[str, Any], index: int) -> bytes:
        """Validate ``msg`` against the layout and return compact JSON bytes.

        ``index`` is the message's position on this topic (used in NonFiniteDataError).
        Numpy scalars/arrays become plain JSON; integers in number fields become floats.
        """
        if not isinstance(msg, Mapping):
            raise LogSchemaError(self.path, self.topic, "<message>", f"expected a mapping, got {type(msg).__name__}")
        if len(msg) != len(self.fields):
            self._raise_key_mismatch(msg)
        out: dict[str, Any] = {}
        isfinite = math.isfinite
        for spec in self.fields:
            name = spec.name
            try:
                value = msg[name]
            except KeyError:
                self._raise_key_mismatch(msg)
            kind = type(value)
            # fast paths for the common cases; everything else goes through _convert
            if kind is float and spec.kind == "number" and isfinite(value):
                out[name] = value
            elif (
                kind is np.ndarray
                and value.shape == (spec.length,)
                and value.dtype == np.float64
                and all(map(isfinite, vec := value.tolist()))
            ):
                out[name] = vec
            else:
                out[name] = self._convert(spec, value, index)
        return _ENCODER.encode(out).encode()

    def _raise_key_mismatch(self, msg: Mapping[str, Any]) -> None:
        expected = [spec.name for spec in self.fields]
        extra = [k for k in msg if k not in expected]
        missing = [k for k in expected if k not in msg]
        field = str((extra or missing)[0])
        raise LogSchemaError(
            self.path,
            self.topic,
            field,
            f"field names differ from the first message (extra {extra}, missing {missing})",
        )

    def _convert(self, spec: FieldSpec, value: Any, index: int) -> Any:
        if spec.length is None:
            kind = scalar_kind(value)
            if kind == spec.kind or (spec.kind == "number" and kind == "integer"):
                if kind == "string":
                    return value
                if kind == "boolean":
                    return bool(value)
                if spec.kind == "integer":
                    return int(value)
                x = float(value)
                if not math.isfinite(x):
                    raise NonFiniteDataError(f"{self.topic}.{spec.name}", index)
                return x
            raise LogSchemaError(
                self.path, self.topic, spec.name, f"expected {spec.kind}, got {type(value).__name__} (message {index})"
            )
        vec = _as_vector(value)
        if vec is None or len(vec) != spec.length:
            got = "not a 1-D sequence" if vec is None else f"length {len(vec)}"
            raise LogSchemaError(
                self.path,
                self.topic,
                spec.name,
                f"expected a vector of length {spec.length}, got {got} (message {index})",
            )
        if any(type(x) is not float for x in vec):
            vec = [float(x) for x in vec if scalar_kind(x) in _NUMERIC]
            if len(vec) != spec.length:
                raise LogSchemaError(self.path, self.topic, spec.name, f"vector holds non-numbers (message {index})")
        if not all(map(math.isfinite, vec)):
            raise NonFiniteDataError(f"{self.topic}.{spec.name}", index)
        return vec


def fields_from_jsonschema(schema: Any) -> tuple[FieldSpec, ...] | None:
    """Recover the field layout from a schema written by :meth:`TopicSchema.to_jsonschema`.

    Returns None when ``schema`` is not such a flat object schema.
    """
    if not isinstance(schema, dict) or not isinstance(schema.get("properties"), dict):
        return None
    fields: list[FieldSpec] = []
    for name, prop in schema["properties"].items():
        kind = prop.get("type") if isinstance(prop, dict) else None
        if kind in SCALAR_KINDS:
            fields.append(FieldSpec(name, kind))
        elif kind == ARRAY_KIND and isinstance(prop.get("maxItems"), int) and prop["maxItems"] > 0:
            fields.append(FieldSpec(name, ARRAY_KIND, prop["maxItems"]))
        else:
            return None
    return tuple(fields)
