"""Whole-file integrity checks of an MCAP log (container level), used by :func:`gpmpc.logs.reader.read_log`.

:func:`check_envelope` checks start/end magic, the footer and the summary CRC (catches truncation at any byte);
:func:`parse_records` streams every record to the footer with chunk and data-section CRCs validated, checks the
message counts against the summary statistics and groups the messages by topic. Any failure raises
:class:`~gpmpc.errors.LogError`. Decoding the JSON messages into DataFrames is left to the reader.
"""

from __future__ import annotations

import io
import json
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Channel, DataEnd, Footer, Header, Message, Metadata, Schema, Statistics
from mcap.stream_reader import StreamReader

from gpmpc.errors import LogError
from gpmpc.logs.schema import FOREIGN_SCHEMA_PREFIXES

MAGIC = b"\x89MCAP0\r\n"
_FOOTER_LEN = 1 + 8 + 8 + 8 + 4  # opcode, record length, summary_start, summary_offset_start, crc
_FOOTER_CRC_SPAN = _FOOTER_LEN - 4  # the summary CRC also covers the footer up to its crc field
_MIN_FILE_LEN = len(MAGIC) + _FOOTER_LEN + len(MAGIC)

try:  # decompression errors of the optional codecs, raised on corrupt chunks
    from zstandard import ZstdError
except ImportError:  # pragma: no cover - zstandard is a dependency of mcap's zstd support
    ZstdError = McapError  # type: ignore[misc,assignment]
_PARSE_ERRORS = (McapError, ValueError, struct.error, EOFError, OverflowError, RuntimeError, ZstdError)


def check_envelope(path: Path, data: bytes, fix: str) -> None:
    """Magic bytes, footer and summary CRC: catches truncation at any byte offset."""
    n = len(data)
    if n == 0:
        raise LogError(path, "file is empty (truncated)", fix)
    if data[: len(MAGIC)] != MAGIC[:n]:
        raise LogError(path, "not an MCAP file (bad start magic)", fix)
    if n < _MIN_FILE_LEN:
        raise LogError(path, f"truncated: only {n} bytes, too short for an MCAP file", fix)
    if data[-len(MAGIC) :] != MAGIC:
        raise LogError(path, "truncated or corrupt: end magic missing (file cut off before the footer)", fix)
    foot = n - len(MAGIC) - _FOOTER_LEN
    opcode, length, summary_start, summary_offset_start, summary_crc = struct.unpack_from("<BQQQI", data, foot)
    if opcode != Opcode.FOOTER or length != _FOOTER_LEN - 9:
        raise LogError(path, "truncated or corrupt: footer record missing", fix)
    if summary_start == 0:
        raise LogError(path, "summary section missing (incomplete log)", fix)
    if not len(MAGIC) < summary_start <= foot or not (
        summary_offset_start == 0 or summary_start <= summary_offset_start <= foot
    ):
        raise LogError(path, "corrupt footer: summary offsets point outside the file", fix)
    if summary_crc != 0:
        actual = zlib.crc32(data[summary_start : foot + _FOOTER_CRC_SPAN])
        if actual != summary_crc:
            raise LogError(path, "corrupt summary section: CRC mismatch", fix)


@dataclass
class Parsed:
    metadata: dict[str, dict[str, str]]
    topics: dict[str, tuple[list[Message], Any]]  # topic -> (messages, decoded schema or None)
    foreign: dict[str, str]  # topic -> schema name (not decoded)


def parse_records(path: Path, data: bytes, fix: str) -> Parsed:
    """Stream every record to the footer, validating chunk and data-section CRCs."""
    stream = io.BytesIO(data)
    reader = StreamReader(stream, validate_crcs=True, record_size_limit=len(data))
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: dict[int, list[Message]] = {}
    metadata: dict[str, dict[str, str]] = {}
    stats: Statistics | None = None
    seen_header = in_summary = seen_footer = False
    try:
        for rec in reader.records:
            if not seen_header:
                if not isinstance(rec, Header):
                    raise LogError(path, "corrupt: first record is not a header", fix)
                seen_header = True
            elif isinstance(rec, Message):
                if in_summary:
                    raise LogError(path, "corrupt: message record in the summary section", fix)
                messages.setdefault(rec.channel_id, []).append(rec)
            elif isinstance(rec, Schema | Channel):
                table: dict[int, Any] = schemas if isinstance(rec, Schema) else channels
                if table.setdefault(rec.id, rec) != rec:
                    kind = type(rec).__name__.lower()
                    raise LogError(path, f"corrupt: two different {kind} records with id {rec.id}", fix)
            elif isinstance(rec, Metadata):
                if rec.name in metadata:
                    raise LogError(path, f"metadata '{rec.name}' appears twice", fix)
                metadata[rec.name] = dict(rec.metadata)
            elif isinstance(rec, DataEnd):
                in_summary = True
            elif isinstance(rec, Statistics):
                stats = rec
            elif isinstance(rec, Footer):
                seen_footer = True
    except _PARSE_ERRORS as exc:
        raise LogError(path, f"corrupt or truncated MCAP data ({type(exc).__name__}: {exc})", fix) from exc
    if not (seen_footer and in_summary) or stream.tell() != len(data):
        raise LogError(path, "corrupt: record stream does not end at the footer", fix)
    _check_counts(path, messages, stats, fix)

    topics: dict[str, tuple[list[Message], Any]] = {}
    foreign: dict[str, str] = {}
    for channel_id in sorted(set(channels) | set(messages)):
        channel = channels.get(channel_id)
        if channel is None:
            raise LogError(path, f"corrupt: messages on unknown channel id {channel_id}", fix)
        if channel.message_encoding != "json":
            raise LogError(
                path,
                f"topic '{channel.topic}' uses message encoding '{channel.message_encoding}'; only json is supported",
                fix,
            )
        schema = _decode_schema(path, channel, schemas, fix)
        name = schemas[channel.schema_id].name if channel.schema_id in schemas else ""
        if name.startswith(FOREIGN_SCHEMA_PREFIXES):
            foreign[channel.topic] = name
            continue
        msgs, prev_schema = topics.get(channel.topic, ([], None))
        topics[channel.topic] = (msgs + messages.get(channel_id, []), prev_schema or schema)
    return Parsed(metadata=metadata, topics=topics, foreign=foreign)


def _check_counts(path: Path, messages: dict[int, list[Message]], stats: Statistics | None, fix: str) -> None:
    if stats is None:
        return
    total = sum(map(len, messages.values()))
    counts = {cid: n for cid, n in stats.channel_message_counts.items() if n}
    if stats.message_count != total or counts != {c: len(m) for c, m in messages.items()}:
        raise LogError(path, f"corrupt: summary statistics list {stats.message_count} messages, {total} were read", fix)


def _decode_schema(path: Path, channel: Channel, schemas: dict[int, Schema], fix: str) -> Any:
    if channel.schema_id == 0:
        return None
    schema = schemas.get(channel.schema_id)
    if schema is None:
        raise LogError(path, f"corrupt: topic '{channel.topic}' refers to a missing schema", fix)
    if schema.encoding != "jsonschema":
        return None
    try:
        return json.loads(schema.data)
    except ValueError as exc:
        raise LogError(path, f"schema of topic '{channel.topic}' is not valid JSON ({exc})", fix) from exc
