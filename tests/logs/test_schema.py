"""Schema inference and property-based round trips through LogWriter/read_log."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gpmpc.logs import LogSchemaError, LogWriter, read_log
from gpmpc.logs.schema import FieldSpec, TopicSchema, fields_from_jsonschema

_finite = st.floats(allow_nan=False, allow_infinity=False)
_int64 = st.integers(-(2**63), 2**63 - 1)
_names = st.text("abcxyz", min_size=1, max_size=4).filter(lambda s: s != "t")


@st.composite
def layouts(draw: st.DrawFn) -> list[FieldSpec]:
    names = draw(st.lists(_names, min_size=0, max_size=5, unique=True))
    names = [n for n in names if not any(n.startswith(f"{m}_") for m in names)]
    specs = []
    for name in names:
        kind = draw(st.sampled_from(["number", "integer", "boolean", "string", "array"]))
        specs.append(FieldSpec(name, kind, draw(st.integers(1, 4)) if kind == "array" else None))
    return specs


def _value(draw: st.DrawFn, spec: FieldSpec) -> Any:
    if spec.kind == "number":
        return draw(_finite)
    if spec.kind == "integer":
        return draw(_int64)
    if spec.kind == "boolean":
        return draw(st.booleans())
    if spec.kind == "string":
        return draw(st.text(max_size=8))
    return np.array(draw(st.lists(_finite, min_size=spec.length, max_size=spec.length)))


@st.composite
def topics(draw: st.DrawFn) -> tuple[list[FieldSpec], list[float], list[dict[str, Any]]]:
    specs = draw(layouts())
    n = draw(st.integers(1, 12))
    times = sorted(draw(st.lists(st.integers(0, 10**12), min_size=n, max_size=n)))
    msgs = [{spec.name: _value(draw, spec) for spec in specs} for _ in range(n)]
    return specs, [t / 1e9 for t in times], msgs


@settings(max_examples=60, deadline=None)
@given(topics())
def test_round_trip_property(case: tuple[list[FieldSpec], list[float], list[dict[str, Any]]]) -> None:
    specs, times, msgs = case
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "p.mcap"
        with LogWriter(path) as log:
            for t, msg in zip(times, msgs, strict=True):
                log.write("/p", t, msg)
        data = read_log(path, require_topics=["/p"])
    df = data.topic("/p")
    assert list(df.columns) == ["t"] + [c for spec in specs for c in spec.columns()]
    assert np.all(np.abs(df["t"].to_numpy() - np.array(times)) <= 1e-9 * np.maximum(1, times))
    for spec in specs:
        got = [row[spec.name] for row in msgs]
        if spec.kind == "array":
            np.testing.assert_array_equal(data.vector("/p", spec.name), np.array(got))
        else:
            assert df[spec.name].tolist() == got


def test_inferred_schema_and_columns() -> None:
    msg = {"q": np.zeros(3), "u": (1, 2), "c": 1.0, "k": np.int8(3), "b": False, "s": "x"}
    schema = TopicSchema.infer("f.mcap", "/ctrl/mpc", msg)
    assert schema.name == "ctrl.mpc"
    assert [f.columns() for f in schema.fields][:2] == [["q_0", "q_1", "q_2"], ["u_0", "u_1"]]
    js = schema.to_jsonschema()
    assert js["required"] == list(msg) and js["additionalProperties"] is False
    assert [p["type"] for p in js["properties"].values()] == [
        "array", "array", "number", "integer", "boolean", "string",
    ]  # fmt: skip
    assert fields_from_jsonschema(json.loads(schema.schema_bytes())) == schema.fields
    assert fields_from_jsonschema({"properties": {"x": {"type": "object"}}}) is None
    encoded = json.loads(schema.encode(msg, 0))
    assert encoded == {"q": [0.0] * 3, "u": [1.0, 2.0], "c": 1.0, "k": 3, "b": False, "s": "x"}


def test_encode_reports_mismatch_field() -> None:
    schema = TopicSchema.infer("f.mcap", "/a", {"x": 1.0})
    with pytest.raises(LogSchemaError, match="'y'"):
        schema.encode({"y": 1.0}, 1)
    with pytest.raises(LogSchemaError, match="mapping"):
        schema.encode([1.0], 1)  # type: ignore[arg-type]
