"""Reading a flight log back: every record the `mcap` reader can get, a cut-short tail tolerated.

The file is checked as any file a person names (`app.textfile`: a FIFO, device or folder is
refused) and read through `mcap`'s `StreamReader` in file order, so a log that ends inside a
chunk (a crash, a full disk) still gives every complete chunk before it; `LogFile.complete`
says whether the MCAP footer was reached, and `cut_reason` what stopped the reading.

A log is data from anywhere, so nothing in it is trusted:
- each chunk's declared uncompressed size is checked before it is inflated (at most
  `MAX_CHUNK_BYTES`, and `MAX_INFLATED_BYTES` for the whole log), and the inflating itself
  stops at the declared size, so a small file cannot make the reader allocate gigabytes;
- a message is decoded only under the schema this antleg writes for its name
  (`app.flightlog.schemas`): a log whose `antleg_msgs/msg/Tick` (or any schema of ours) says
  something else is not read as one, and its messages count as undecodable. The decoded
  messages' fields therefore have the types the code expects; their values (NaN, sizes, text)
  are still checked where they are used.
"""

from __future__ import annotations

import contextlib
import dataclasses
import io
import os
import struct
from collections.abc import Iterator
from typing import Any

import lz4.frame
import zstandard
from mcap.exceptions import EndOfFile, InvalidMagic, McapError, RecordLengthLimitExceeded
from mcap.records import Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory

from app.flightlog.robot import LogError
from app.flightlog.schemas import SCHEMAS
from app.textfile import TextFileError, read_bytes, shown

__all__ = ["MAX_CHUNK_BYTES", "MAX_INFLATED_BYTES", "MAX_LOG_BYTES", "LogFile", "LogMessage", "read_log"]

MAX_LOG_BYTES = 1 << 30
"""Largest log read (1 GiB: a 50 Hz hexapod run writes about 1 MiB a minute)."""
MAX_CHUNK_BYTES = 64 << 20
"""Largest uncompressed chunk read (64 MiB; the recorder closes a chunk every half second, a few KiB)."""
MAX_INFLATED_BYTES = 1 << 30
"""Most bytes inflated from the chunks of one log (1 GiB, as much as the largest file read)."""
_COMPRESSIONS = ("", "zstd", "lz4")


@dataclasses.dataclass(frozen=True)
class LogMessage:
    """One decoded message."""

    topic: str
    schema: str
    log_time_ns: int
    sequence: int
    message: Any
    """The decoded ROS 2 message (fields as attributes)."""


@dataclasses.dataclass(frozen=True)
class LogFile:
    """What a log holds, in file order."""

    path: str
    metadata: dict[str, dict[str, str]]
    messages: tuple[LogMessage, ...]
    complete: bool
    """The MCAP footer was reached: the run's end was written."""
    cut_reason: str | None
    """What stopped the reading of an incomplete log."""
    undecodable: int = 0
    """Messages whose channel, schema or bytes were damaged (left out)."""
    foreign_schemas: tuple[str, ...] = ()
    """Schemas with the name of one of ours and other contents (their messages are left out)."""

    def topic(self, name: str, schema: str | None = None) -> list[LogMessage]:
        """The messages on one topic (of one schema: a damaged file may hold others there)."""
        return [m for m in self.messages if m.topic == name and (schema is None or m.schema == schema)]

    @property
    def topics(self) -> list[str]:
        """Every topic, in order of first appearance."""
        return list(dict.fromkeys(m.topic for m in self.messages))


def read_log(path: str | os.PathLike[str]) -> LogFile:
    """Read a flight log.

    Raises:
        LogError: not a readable regular file, not MCAP, or not an antleg flight log (one line).
    """
    name = shown(path)
    try:
        data = read_bytes(path, limit_bytes=MAX_LOG_BYTES)
    except TextFileError as exc:
        raise LogError(f"{name}: cannot read: {exc}") from None
    reader = StreamReader(io.BytesIO(data), record_size_limit=len(data) + 1, emit_chunks=True)
    records = _unchunked(reader.records, name)
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    metadata: dict[str, dict[str, str]] = {}
    messages: list[LogMessage] = []
    decoders = DecoderFactory()
    complete, cut = False, None
    undecodable = 0
    foreign: dict[str, None] = {}
    try:
        first = next(records)
    except (McapError, EOFError, ValueError, struct.error) as exc:
        raise LogError(f"{name}: not an MCAP file ({_why(exc)})") from None
    if type(first).__name__ != "Header":
        raise LogError(f"{name}: not an MCAP file (no header record)")
    try:
        for record in records:
            if isinstance(record, Schema):
                if record.name in SCHEMAS and (
                    record.encoding != "ros2msg" or record.data != SCHEMAS[record.name].encode()
                ):
                    foreign[record.name] = None  # not ours under our name: its messages stay unread
                    schemas.pop(record.id, None)
                    continue
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Metadata):
                metadata[record.name] = dict(record.metadata)
            elif isinstance(record, Message):
                decoded = _decoded(record, channels, schemas, decoders)
                if decoded is None:
                    undecodable += 1
                else:
                    messages.append(decoded)
            elif isinstance(record, Footer):
                complete = True
    except _TooLarge as exc:
        raise LogError(f"{name}: {exc}") from None
    except Exception as exc:  # whatever a damaged tail raises, the run up to it stands
        cut = _why(exc)
        complete = False  # (a footer without the closing magic after it: the file was cut there)
    if "antleg.run" not in metadata:
        if not messages and cut is not None:
            raise LogError(f"{name}: not a readable MCAP file ({cut})")
        raise LogError(f"{name}: not an antleg flight log (no antleg.run metadata)")
    cut = None if complete else cut or "no footer"
    return LogFile(os.fspath(path), metadata, tuple(messages), complete, cut, undecodable, tuple(foreign))


class _TooLarge(ValueError):
    """A chunk that would inflate past the caps: the log is refused, not read up to it."""


def _unchunked(records: Iterator[Any], name: str) -> Iterator[Any]:
    """The records, each chunk's opened after its declared size is checked against the caps."""
    inflated = 0
    for record in records:
        if not isinstance(record, Chunk):
            yield record
            continue
        size = record.uncompressed_size
        if not isinstance(size, int) or size < 0:
            raise ValueError("a chunk with no valid size")
        if size > MAX_CHUNK_BYTES:
            raise _TooLarge(
                f"a chunk declares {size} bytes uncompressed, more than the {MAX_CHUNK_BYTES} a chunk may "
                "hold; not read"
            )
        inflated += size
        if inflated > MAX_INFLATED_BYTES:
            raise _TooLarge(
                f"its chunks inflate to more than the {MAX_INFLATED_BYTES} bytes a log may hold; not read"
            )
        if record.compression not in _COMPRESSIONS:
            raise ValueError(f"a chunk compressed with {shown(record.compression[:20])!r}")
        raw = _inflate(record, size)
        if len(raw) != size:
            raise ValueError("a chunk whose data is not the size it declares")
        yield from breakup_chunk(dataclasses.replace(record, compression="", data=raw))


def _inflate(chunk: Chunk, size: int) -> bytes:
    """A chunk's data inflated, never past `size` + 1 bytes whatever its frames claim."""
    if chunk.compression == "":
        return bytes(chunk.data[: size + 1])
    if chunk.compression == "zstd":
        reader = zstandard.ZstdDecompressor().stream_reader(io.BytesIO(chunk.data), read_across_frames=True)
        parts, got = [], 0
        with reader:
            while got <= size:
                part = reader.read(size + 1 - got)
                if not part:
                    break
                parts.append(part)
                got += len(part)
        return b"".join(parts)
    return lz4.frame.LZ4FrameDecompressor().decompress(chunk.data, max_length=size + 1)


def _decoded(
    record: Message, channels: dict[int, Channel], schemas: dict[int, Schema], decoders: DecoderFactory
) -> LogMessage | None:
    """The message decoded, or None when its channel, schema or bytes are damaged."""
    channel = channels.get(record.channel_id)
    schema = schemas.get(channel.schema_id) if channel is not None else None
    if channel is None or schema is None:
        return None
    try:
        # The vendored ROS IDL parser prints its complaints about a damaged schema to stderr.
        with contextlib.redirect_stderr(io.StringIO()):
            decode = decoders.decoder_for(channel.message_encoding, schema)
            if decode is None:
                return None
            decoded = decode(record.data)
    except Exception:  # damaged bytes raise whatever the decoder meets first
        return None
    return LogMessage(channel.topic, schema.name, record.log_time, record.sequence, decoded)


def _why(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()
    detail = text[0][:120] if text else ""
    # (The record size limit is the file's size: a record longer than that is one the file cuts.)
    if isinstance(exc, EndOfFile | EOFError | RecordLengthLimitExceeded | struct.error):
        return "the file ends inside a record"
    if isinstance(exc, InvalidMagic):
        return "it does not begin with MCAP's magic bytes"
    return f"{type(exc).__name__}: {detail}" if detail else type(exc).__name__
