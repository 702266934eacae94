"""read_log on damaged, foreign or hand-made MCAP files: a typed error, never partial data."""

from __future__ import annotations

import json
import struct
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.writer import CompressionType, IndexType, Writer

from gpmpc.errors import LogError, MissingInputError, NonFiniteDataError
from gpmpc.logs import LogSchemaError, LogWriter, read_log

_FOOTER_AND_MAGIC = 29 + 8


def _good_file(path: Path, n: int = 10, chunk_size: int = 1 << 20) -> bytes:
    with LogWriter(path, metadata={"cfg": {"a": 1, "b": "x"}}, chunk_size=chunk_size) as log:
        for i in range(n):
            log.write("/a", 0.1 * i, {"q": [float(i), 2.0], "k": i})
            log.write("/b", 0.1 * i, {"s": "text", "e": 0.5})
    return path.read_bytes()


def _summary_start(raw: bytes) -> int:
    return struct.unpack_from("<Q", raw, len(raw) - _FOOTER_AND_MAGIC + 9)[0]


def _expect_log_error(path: Path, raw: bytes) -> LogError:
    path.write_bytes(raw)
    with pytest.raises(LogError) as info:
        read_log(path)
    assert not isinstance(info.value, MissingInputError)
    return info.value


def _raw_log(
    path: Path,
    payloads: Sequence[bytes],
    times_ns: Sequence[int] | None = None,
    message_encoding: str = "json",
    **writer_kwargs: object,
) -> None:
    """Write messages on topic /raw with the mcap library directly (bypassing LogWriter)."""
    times = list(times_ns) if times_ns is not None else [10 * i for i in range(len(payloads))]
    with open(path, "wb") as f:
        writer = Writer(f, **writer_kwargs)  # type: ignore[arg-type]
        writer.start(profile="", library="test")
        schema = writer.register_schema("raw", "jsonschema", b'{"type":"object"}')
        channel = writer.register_channel("/raw", message_encoding, schema)
        for t, data in zip(times, payloads, strict=True):
            writer.add_message(channel, log_time=t, data=data, publish_time=t)
        writer.finish()


# ---------------------------------------------------------------------- truncation
def test_cut_at_every_byte_offset_is_detected(tmp_path: Path) -> None:
    raw = _good_file(tmp_path / "good.mcap")
    read_log(tmp_path / "good.mcap")  # the intact file reads
    bad = tmp_path / "cut.mcap"
    for cut in range(len(raw)):
        err = _expect_log_error(bad, raw[:cut])
        assert "bad log" in str(err)


def test_cut_at_named_offsets_of_a_multichunk_file(tmp_path: Path) -> None:
    raw = _good_file(tmp_path / "good.mcap", n=300, chunk_size=512)
    assert len(read_log(tmp_path / "good.mcap").topic("/a")) == 300
    summary = _summary_start(raw)
    footer = len(raw) - _FOOTER_AND_MAGIC
    offsets = {
        "empty": 0,
        "half start magic": 4,
        "start magic only": 8,
        "mid data": len(raw) // 3,
        "before data end": summary - 13,
        "only summary and footer cut": summary,
        "inside summary": (summary + footer) // 2,
        "only footer cut": footer,
        "end magic cut": len(raw) - 8,
        "last byte cut": len(raw) - 1,
    }
    bad = tmp_path / "cut.mcap"
    for name, cut in offsets.items():
        err = _expect_log_error(bad, raw[:cut])
        assert err.problem, name
    assert "truncated" in _expect_log_error(bad, raw[:summary]).problem
    assert "truncated" in _expect_log_error(bad, raw[:footer]).problem


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(n=st.integers(1, 40), data=st.data())
def test_random_cuts_and_byte_flips(tmp_path: Path, n: int, data: st.DataObject) -> None:
    raw = _good_file(tmp_path / "good.mcap", n=n, chunk_size=data.draw(st.sampled_from([128, 1 << 20])))
    cut = data.draw(st.integers(0, len(raw) - 1))
    _expect_log_error(tmp_path / "cut.mcap", raw[:cut])
    pos = data.draw(st.integers(0, len(raw) - 1))
    flip = bytearray(raw)
    flip[pos] ^= data.draw(st.integers(1, 255))
    _expect_log_error(tmp_path / "flip.mcap", bytes(flip))


def test_every_single_byte_flip_is_detected(tmp_path: Path) -> None:
    """Data-section, chunk and summary CRCs plus the magic bytes cover every byte."""
    raw = _good_file(tmp_path / "good.mcap", n=3)
    for pos in range(len(raw)):
        flip = bytearray(raw)
        flip[pos] ^= 0x40
        _expect_log_error(tmp_path / "flip.mcap", bytes(flip))


def test_appended_bytes_are_detected(tmp_path: Path) -> None:
    raw = _good_file(tmp_path / "good.mcap", n=3)
    _expect_log_error(tmp_path / "long.mcap", raw + b"\x00")
    _expect_log_error(tmp_path / "long.mcap", raw + raw)


# ---------------------------------------------------------------------- garbage / missing
@pytest.mark.parametrize(
    "raw",
    [
        b"",
        b"hello world, this is not an MCAP file at all....................",
        bytes(np.random.default_rng(0).integers(0, 256, 4096, dtype=np.uint8)),
        b"\x89MCAP0\r\n" + bytes(200) + b"\x89MCAP0\r\n",
        b"\x89MCAP0\r\n" * 20,
    ],
)
def test_garbage_is_a_log_error(tmp_path: Path, raw: bytes) -> None:
    _expect_log_error(tmp_path / "junk.mcap", raw)


def test_directory_is_a_log_error(tmp_path: Path) -> None:
    (tmp_path / "d.mcap").mkdir()
    with pytest.raises(LogError, match="not a regular file"):
        read_log(tmp_path / "d.mcap")


def test_missing_file_names_the_producer(tmp_path: Path) -> None:
    with pytest.raises(MissingInputError) as info:
        read_log(tmp_path / "nope.mcap", producer="gpmpc collect")
    assert info.value.path == tmp_path / "nope.mcap"
    assert "gpmpc collect" in str(info.value) and "nope.mcap" in str(info.value)


def test_file_without_summary_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / "nosummary.mcap"
    _raw_log(
        path, [b'{"x":1.0}'], repeat_channels=False, repeat_schemas=False, use_statistics=False,
        use_summary_offsets=False, index_types=IndexType.NONE,
    )  # fmt: skip
    with pytest.raises(LogError, match="summary section missing"):
        read_log(path)


# ---------------------------------------------------------------------- hand-made content
@pytest.mark.parametrize("token", [b"NaN", b"Infinity", b"-Infinity", b"null"])
def test_raw_non_finite_scalar_reports_file_topic_field_row(tmp_path: Path, token: bytes) -> None:
    path = tmp_path / "raw.mcap"
    payloads = [b'{"x":%d.5,"y":1.0}' % i for i in range(6)]
    payloads[3] = b'{"x":' + token + b',"y":1.0}'
    _raw_log(path, payloads)
    with pytest.raises(NonFiniteDataError) as info:
        read_log(path)
    assert info.value.what == f"{path}:/raw.x" and info.value.index == 3  # the full path: which file


def test_raw_non_finite_in_vector_uses_sorted_row(tmp_path: Path) -> None:
    path = tmp_path / "raw.mcap"
    payloads = [json.dumps({"s": 1.0, "v": [float(i), 0.0]}).encode() for i in range(5)]
    payloads[4] = b'{"s":1.0,"v":[0.0,NaN]}'  # written last, but earliest in time
    payloads[2] = b'{"s":NaN,"v":[0.0,1.0]}'
    _raw_log(path, payloads, times_ns=[50, 40, 30, 20, 10])
    with pytest.raises(NonFiniteDataError) as info:
        read_log(path)
    assert info.value.what == f"{path}:/raw.v" and info.value.index == 0


def test_raw_finite_file_reads(tmp_path: Path) -> None:
    path = tmp_path / "raw.mcap"
    _raw_log(path, [b'{"x":1,"v":[1,2]}', b'{"x":2.5,"v":[3.5,4]}'], compression=CompressionType.NONE)
    data = read_log(path)
    assert data.topic("/raw")["x"].tolist() == [1.0, 2.5]
    np.testing.assert_array_equal(data.vector("/raw", "v"), [[1.0, 2.0], [3.5, 4.0]])


@pytest.mark.parametrize(
    ("payloads", "match"),
    [
        ([b'{"x":1.0}', b"{not json"], "does not decode"),
        ([b'{"x":1.0}', b"\xff\xfe"], "does not decode"),
        ([b"[1.0, 2.0]"], "not a JSON object"),
        ([b'{"x":1.0}', b'{"x":1.0,"y":2.0}'], "different fields"),
        ([b'{"x":1.0}', b'{"x":"a"}'], "mixed value types"),
        ([b'{"v":[1.0,2.0]}', b'{"v":[1.0]}'], "length 2"),
        ([b'{"v":[1.0,2.0]}', b'{"v":[1.0,"a"]}'], "non-numbers"),
        ([b'{"d":{"a":1}}'], "unsupported JSON value"),
        ([b'{"t":1.0}'], "collides"),
    ],
)
def test_raw_bad_payloads_are_log_errors(tmp_path: Path, payloads: list[bytes], match: str) -> None:
    path = tmp_path / "raw.mcap"
    _raw_log(path, payloads)
    with pytest.raises(LogError, match=match) as info:
        read_log(path)
    assert "/raw" in str(info.value)


def test_raw_inconsistent_layout_is_a_schema_error(tmp_path: Path) -> None:
    path = tmp_path / "raw.mcap"
    _raw_log(path, [b'{"x":1.0}', b'{"z":1.0}'])
    with pytest.raises(LogSchemaError):
        read_log(path)


def test_non_json_channel_is_rejected(tmp_path: Path) -> None:
    path = tmp_path / "raw.mcap"
    _raw_log(path, [b"\x00\x01"], message_encoding="protobuf")
    with pytest.raises(LogError, match="protobuf"):
        read_log(path)
