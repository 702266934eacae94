"""LogWriter / read_log: round trip, schema, encodings, atomicity, determinism, errors."""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader

from gpmpc.errors import ConfigError, LogError, NonFiniteDataError
from gpmpc.logs import LogData, LogSchemaError, LogWriter, read_log
from gpmpc.logs.writer import LIBRARY

# ---------------------------------------------------------------------- a tiny JSON-Schema checker
# (the `jsonschema` package is not a dependency; this covers the subset the writer emits)
_KNOWN_KEYWORDS = {
    "$schema", "title", "type", "properties", "required", "additionalProperties",
    "items", "minItems", "maxItems",
}  # fmt: skip
_JSON_TYPES = {"object", "array", "number", "integer", "boolean", "string", "null"}


def check_schema(schema: Any) -> None:
    """Meta-validate: known keywords with values of the right JSON-Schema types."""
    assert isinstance(schema, dict)
    assert set(schema) <= _KNOWN_KEYWORDS, set(schema) - _KNOWN_KEYWORDS
    assert schema.get("type") in _JSON_TYPES
    if "properties" in schema:
        assert isinstance(schema["properties"], dict)
        for sub in schema["properties"].values():
            check_schema(sub)
    if "items" in schema:
        check_schema(schema["items"])
    if "required" in schema:
        assert isinstance(schema["required"], list)
        assert all(isinstance(r, str) for r in schema["required"])
    for key in ("minItems", "maxItems"):
        if key in schema:
            assert isinstance(schema[key], int) and not isinstance(schema[key], bool)
            assert schema[key] >= 0
    if "additionalProperties" in schema:
        assert isinstance(schema["additionalProperties"], bool)


def validate(instance: Any, schema: dict[str, Any]) -> bool:
    """True when ``instance`` satisfies ``schema`` (subset of draft 2020-12)."""
    kind = schema["type"]
    if kind == "object":
        if not isinstance(instance, dict):
            return False
        props = schema.get("properties", {})
        if any(r not in instance for r in schema.get("required", [])):
            return False
        if schema.get("additionalProperties") is False and set(instance) - set(props):
            return False
        return all(validate(instance[k], props[k]) for k in instance if k in props)
    if kind == "array":
        if not isinstance(instance, list):
            return False
        if not schema.get("minItems", 0) <= len(instance) <= schema.get("maxItems", math.inf):
            return False
        return all(validate(x, schema["items"]) for x in instance) if "items" in schema else True
    if kind == "number":
        return isinstance(instance, int | float) and not isinstance(instance, bool)
    if kind == "integer":
        return isinstance(instance, int) and not isinstance(instance, bool)
    if kind == "boolean":
        return isinstance(instance, bool)
    if kind == "string":
        return isinstance(instance, str)
    return False


def test_mini_validator_can_fail() -> None:
    schema = {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2}
    assert validate([1.0, 2.0], schema)
    assert not validate([1.0], schema)
    assert not validate([True, 1.0], schema)
    with pytest.raises(AssertionError):
        check_schema({"type": "vector"})


# ---------------------------------------------------------------------- helpers
def _write_sample(path: Path, n: int = 20, **kwargs: Any) -> None:
    with LogWriter(path, metadata={"config": {"dt": 0.01, "robot": "planar2"}}, **kwargs) as log:
        for i in range(n):
            t = 0.01 * i
            log.write("/state", t, {"q": np.array([i, -i], float), "dq": (0.5 * i, 1.0), "e": 1.5 * i})
            log.write("/info", t, {"step": i, "ok": i % 2 == 0, "status": f"s{i}"})


def _summary(path: Path) -> Any:
    with open(path, "rb") as f:
        reader = make_reader(f)
        return reader.get_header(), reader.get_summary(), list(reader.iter_messages())


# ---------------------------------------------------------------------- round trip
@pytest.mark.parametrize("compression", ["zstd", "lz4", "none"])
def test_round_trip_all_field_kinds(tmp_path: Path, compression: str) -> None:
    path = tmp_path / "sub" / "dir" / "log.mcap"  # parents are created
    meta = {
        "config": {"dt": 0.01, "name": "run-1", "nested": {"a": [1, 2], "b": {"c": None}}},
        "numpy": {"arr": np.arange(3), "x": np.float32(0.5), "i": np.int64(7), "p": Path("a/b")},
    }
    with LogWriter(path, metadata=meta, compression=compression) as log:
        for i in range(5):
            log.write(
                "/sim/state",
                0.1 * i,
                {
                    "q": np.array([0.1 * i, 1e-300, -2.5]),
                    "u": [i, 2 * i],  # ints in a vector -> floats
                    "cost": np.float64(i) / 3,
                    "f32": np.float32(1.25),
                    "step": np.int64(i),
                    "flag": np.bool_(i % 2),
                    "mode": "gp" if i else "nominal",
                },
            )
        log.add_metadata("late", {"count": 5})
    data = read_log(path)
    assert isinstance(data, LogData) and data.path == path
    df = data.topic("/sim/state")
    assert list(df.columns) == "t q_0 q_1 q_2 u_0 u_1 cost f32 step flag mode".split()
    np.testing.assert_allclose(df["t"], 0.1 * np.arange(5), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(data.vector("/sim/state", "q")[:, 1], 1e-300)  # exact floats
    np.testing.assert_array_equal(df["cost"], np.arange(5) / 3)
    np.testing.assert_array_equal(data.vector("/sim/state", "u"), [[i, 2 * i] for i in range(5)])
    assert df["step"].dtype == np.int64 and list(df["step"]) == [0, 1, 2, 3, 4]
    assert df["flag"].dtype == bool and list(df["flag"]) == [False, True, False, True, False]
    assert list(df["mode"]) == ["nominal", "gp", "gp", "gp", "gp"]
    assert data.vector("/sim/state", "cost").shape == (5, 1)
    assert data.vector("/sim/state", "q").shape == (5, 3)
    # metadata: str values raw, others JSON
    assert data.metadata["config"]["name"] == "run-1"
    assert data.meta_json("config", "nested") == {"a": [1, 2], "b": {"c": None}}
    assert data.meta_json("config", "dt") == 0.01
    assert data.meta_json("numpy", "arr") == [0, 1, 2]
    assert data.meta_json("numpy", "x") == 0.5 and data.meta_json("numpy", "i") == 7
    assert data.metadata["numpy"]["p"] == '"a/b"'
    assert data.meta_json("late", "count") == 5


def test_rows_sorted_by_log_time_and_many_chunks(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    times = [0.5, 0.1, 0.3, 0.2, 0.4, 0.0]
    with LogWriter(path, chunk_size=64) as log:  # many small chunks
        for i, t in enumerate(times):
            log.write("/a", t, {"i": i})
            log.write("/b", t, {"x": float(i)})
    header, summary, _ = _summary(path)
    assert summary.statistics.chunk_count > 3
    df = read_log(path).topic("/a")
    assert list(df["t"]) == sorted(times)
    assert list(df["i"]) == [5, 1, 3, 2, 4, 0]


def test_empty_message_and_no_messages(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    with LogWriter(path, metadata={"m": {"k": "v"}}):
        pass
    data = read_log(path)
    assert data.topics == {} and data.metadata == {"m": {"k": "v"}}
    with LogWriter(path) as log:
        log.write("/tick", 1.0, {})
    assert list(read_log(path).topic("/tick").columns) == ["t"]


# ---------------------------------------------------------------------- schema and encodings
def test_channels_and_schemas_are_foxglove_json(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    _write_sample(path, profile="")
    header, summary, messages = _summary(path)
    assert header.library == LIBRARY and header.profile == ""
    assert {c.topic for c in summary.channels.values()} == {"/state", "/info"}
    assert all(c.message_encoding == "json" for c in summary.channels.values())
    assert all(s.encoding == "jsonschema" for s in summary.schemas.values())
    assert {ci.compression for ci in summary.chunk_indexes} == {"zstd"}
    assert len(messages) == 40
    schemas = {
        summary.channels[cid].topic: json.loads(summary.schemas[c.schema_id].data)
        for cid, c in summary.channels.items()
    }
    for schema in schemas.values():
        check_schema(schema)
        assert schema["type"] == "object"
    assert schemas["/state"]["properties"] == {
        "q": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2},
        "dq": {"type": "array", "items": {"type": "number"}, "minItems": 2, "maxItems": 2},
        "e": {"type": "number"},
    }
    assert schemas["/info"]["properties"] == {
        "step": {"type": "integer"},
        "ok": {"type": "boolean"},
        "status": {"type": "string"},
    }
    for _schema, channel, message in messages:
        payload = json.loads(message.data)
        assert validate(payload, schemas[channel.topic])
        assert message.log_time == message.publish_time
    state = [m for _, c, m in messages if c.topic == "/state"]
    assert [m.log_time for m in state] == [round(0.01 * i * 1e9) for i in range(20)]
    assert [m.sequence for m in state] == list(range(20))


# ---------------------------------------------------------------------- determinism
def test_same_messages_give_byte_identical_files(tmp_path: Path) -> None:
    _write_sample(tmp_path / "a.mcap")
    time.sleep(0.01)
    _write_sample(tmp_path / "b.mcap")
    a, b = (tmp_path / "a.mcap").read_bytes(), (tmp_path / "b.mcap").read_bytes()
    assert a == b
    _write_sample(tmp_path / "c.mcap", n=21)
    assert (tmp_path / "c.mcap").read_bytes() != a


# ---------------------------------------------------------------------- atomic write
def test_exception_inside_with_keeps_earlier_file(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    _write_sample(path)
    before = path.read_bytes()
    with pytest.raises(RuntimeError, match="boom"):
        with LogWriter(path) as log:
            log.write("/x", 0.0, {"a": 1.0})
            raise RuntimeError("boom")
    assert path.read_bytes() == before
    assert os.listdir(tmp_path) == ["log.mcap"]


def test_writer_error_inside_with_keeps_earlier_file(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    path.write_bytes(b"earlier")
    with pytest.raises(NonFiniteDataError):
        with LogWriter(path) as log:
            log.write("/x", 0.0, {"a": float("nan")})
    assert path.read_bytes() == b"earlier"
    assert os.listdir(tmp_path) == ["log.mcap"]


def test_file_appears_only_on_normal_exit(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    with LogWriter(path) as log:
        log.write("/x", 0.0, {"a": 1.0})
        assert not path.exists()
        temps = os.listdir(tmp_path)
        assert len(temps) == 1 and ".tmp" in temps[0]
    assert os.listdir(tmp_path) == ["log.mcap"]
    assert read_log(path).topic("/x")["a"].tolist() == [1.0]


# ---------------------------------------------------------------------- writer refusals
@pytest.mark.parametrize(
    ("msg", "field"),
    [
        ({"x": float("nan"), "v": [1.0, 2.0]}, "x"),
        ({"x": 1.0, "v": [1.0, math.inf]}, "v"),
        ({"x": np.float32("nan"), "v": [1.0, 2.0]}, "x"),
        ({"x": 1.0, "v": np.array([-np.inf, 0.0])}, "v"),
    ],
)
def test_writer_refuses_non_finite(tmp_path: Path, msg: dict[str, Any], field: str) -> None:
    path = tmp_path / "log.mcap"
    with LogWriter(path) as log:
        for i in range(3):
            log.write("/a", 0.1 * i, {"x": 1.0, "v": [1.0, 2.0]})
        with pytest.raises(NonFiniteDataError) as info:
            log.write("/a", 0.3, msg)
        assert info.value.what == f"/a.{field}" and info.value.index == 3
        log.write("/a", 0.4, {"x": 2.0, "v": [3.0, 4.0]})  # the refused message left no trace
    df = read_log(path).topic("/a")
    assert df["x"].tolist() == [1.0, 1.0, 1.0, 2.0]


def test_writer_refuses_non_finite_first_message_and_time(tmp_path: Path) -> None:
    with LogWriter(tmp_path / "log.mcap") as log:
        with pytest.raises(NonFiniteDataError) as info:
            log.write("/a", 0.0, {"x": math.inf})
        assert info.value.index == 0
        with pytest.raises(NonFiniteDataError):
            log.write("/a", float("nan"), {"x": 1.0})
        log.write("/a", 0.0, {"x": 1.0})
    assert read_log(tmp_path / "log.mcap").topic("/a")["x"].tolist() == [1.0]


@pytest.mark.parametrize(
    ("second", "field"),
    [
        ({"x": 1.0, "v": [1.0, 2.0], "extra": 1}, "extra"),
        ({"v": [1.0, 2.0]}, "x"),
        ({"x": 1.0, "w": [1.0, 2.0]}, "w"),
        ({"x": 1.0, "v": [1.0, 2.0, 3.0]}, "v"),
        ({"x": 1.0, "v": 2.0}, "v"),
        ({"x": "a", "v": [1.0, 2.0]}, "x"),
        ({"x": [1.0], "v": [1.0, 2.0]}, "x"),
        ({"x": 1.0, "v": ["a", "b"]}, "v"),
        ({"x": True, "v": [1.0, 2.0]}, "x"),
    ],
)
def test_schema_mismatch_names_topic_and_field(tmp_path: Path, second: dict, field: str) -> None:
    with LogWriter(tmp_path / "log.mcap") as log:
        log.write("/topic", 0.0, {"x": 1.0, "v": [1.0, 2.0]})
        with pytest.raises(LogSchemaError) as info:
            log.write("/topic", 0.1, second)
    err = info.value
    assert isinstance(err, LogError)
    assert err.topic == "/topic" and err.field == field
    assert "/topic" in str(err) and field in str(err)


def test_integer_and_number_fields(tmp_path: Path) -> None:
    with LogWriter(tmp_path / "log.mcap") as log:
        log.write("/a", 0.0, {"f": 1.5, "i": 1})
        log.write("/a", 0.1, {"f": 2, "i": np.int32(2)})  # int into a number field is fine
        with pytest.raises(LogSchemaError):
            log.write("/a", 0.2, {"f": 1.0, "i": 2.5})  # float into an integer field is not
    df = read_log(tmp_path / "log.mcap").topic("/a")
    assert df["f"].dtype == np.float64 and df["f"].tolist() == [1.5, 2.0]
    assert df["i"].tolist() == [1, 2]


@pytest.mark.parametrize(
    "msg",
    [
        {"t": 1.0},  # collides with the time column
        {"q": [1.0, 2.0], "q_1": 3.0},  # collides with an expanded vector column
        {"v": []},
        {"v": [[1.0], [2.0]]},
        {"v": np.zeros((2, 2))},
        {"v": [True, False]},
        {"d": {"a": 1}},
        {"n": None},
        {1: 1.0},
    ],
)
def test_unsupported_first_messages(tmp_path: Path, msg: dict) -> None:
    with LogWriter(tmp_path / "log.mcap") as log:
        with pytest.raises(LogSchemaError):
            log.write("/a", 0.0, msg)


def test_writer_usage_errors(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    writer = LogWriter(path)
    with pytest.raises(LogError, match="not open"):
        writer.write("/a", 0.0, {"x": 1.0})
    with writer as log:
        with pytest.raises(LogError, match="negative"):
            log.write("/a", -0.1, {"x": 1.0})
        with pytest.raises(LogError, match="not a number"):
            log.write("/a", "0", {"x": 1.0})
        with pytest.raises(LogError, match="topic"):
            log.write("", 0.0, {"x": 1.0})
        with pytest.raises(LogError, match="twice"):
            log.add_metadata("m", {"a": 1})
            log.add_metadata("m", {"b": 2})
        with pytest.raises(NonFiniteDataError):
            log.add_metadata("bad", {"x": [1.0, math.nan]})
        with pytest.raises(LogError, match="not JSON serialisable"):
            log.add_metadata("obj", {"x": object()})
    with pytest.raises(LogError, match="once"):
        with writer:
            pass
    with pytest.raises(LogError):
        writer.write("/a", 0.0, {"x": 1.0})
    with pytest.raises(ConfigError):
        LogWriter(path, compression="gzip")
    with pytest.raises(ConfigError):
        LogWriter(path, chunk_size=0)


# ---------------------------------------------------------------------- LogData accessors
def test_logdata_accessor_errors(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    _write_sample(path)
    data = read_log(path, require_topics=["/state"])
    with pytest.raises(LogError) as info:
        data.topic("/nope")
    assert "/nope" in str(info.value) and "/info" in str(info.value) and "/state" in str(info.value)
    with pytest.raises(LogError, match="no field 'z'"):
        data.vector("/state", "z")
    with pytest.raises(LogError, match="not numeric"):
        data.vector("/info", "status")
    assert data.vector("/info", "ok").dtype == np.float64
    with pytest.raises(LogError, match="no metadata 'x'"):
        data.meta_json("x", "dt")
    with pytest.raises(LogError, match="no key 'y'"):
        data.meta_json("config", "y")
    with pytest.raises(LogError, match="not JSON"):
        data.meta_json("config", "robot")  # a plain string, stored raw
    assert data.metadata["config"]["robot"] == "planar2"
    with pytest.raises(LogError) as info:
        read_log(path, require_topics=["/state", "/mpc"], producer="gpmpc sim")
    assert "/mpc" in str(info.value) and "gpmpc sim" in str(info.value)


# ---------------------------------------------------------------------- performance
@pytest.mark.slow
def test_write_and_read_1500_steps_8_topics_fast(tmp_path: Path) -> None:
    """1500 steps x 8 topics with vectors of length 2-4 (measured ~0.45 s write, ~0.27 s read)."""
    rng = np.random.default_rng(0)
    vecs = [[rng.normal(size=k) for k in (2, 3, 4)] for _ in range(1500)]
    path = tmp_path / "perf.mcap"
    t0 = time.perf_counter()
    with LogWriter(path) as log:
        for i, (a, b, c) in enumerate(vecs):
            for k in range(8):
                log.write(f"/topic{k}", 0.002 * i, {"a": a, "b": b, "c": c, "s": float(i)})
    t1 = time.perf_counter()
    data = read_log(path)
    t2 = time.perf_counter()
    assert len(data.topics) == 8 and all(len(df) == 1500 for df in data.topics.values())
    assert t1 - t0 < 1.0 and t2 - t1 < 1.0, (t1 - t0, t2 - t1)
