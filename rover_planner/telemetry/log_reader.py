"""Reading a recorded MCAP log linearly, whole or cut short.

The file is read front to back (records in the order written, which is the order they
were recorded), so a log whose writer was killed before it wrote the summary is read
up to its last complete chunk; `complete` says whether the footer was reached. Which
frames came from the vehicle is told by the channel metadata the recorder writes.

Example:
    >>> import tempfile, pathlib
    >>> from rover_planner.telemetry.recorder import Recorder
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "x.mcap"
    >>> rec = Recorder(path); rec.publish("/planner/events", {"kind": "plan"}); rec.close()
    >>> log = LogReader(path)
    >>> [(ch.topic, m.data) for ch, m in log.messages()], log.complete
    ([('/planner/events', b'{"kind":"plan"}')], True)
"""

from __future__ import annotations

import base64
import binascii
import json
import struct
import zlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import Any, NamedTuple

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import EndOfFile, InvalidMagic, McapError, UnsupportedCompressionError
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Chunk, Footer, Message, Metadata, Schema
from mcap.writer import MCAP0_MAGIC as MCAP_MAGIC

from rover_planner.common.errors import LogFileError
from rover_planner.telemetry.log_topics import RAW_TOPIC


def from_vehicle(channel: Channel) -> bool:
    """Whether a MAVLink channel carries frames the vehicle sent (as the planner or the vehicle recorded them)."""
    meta = channel.metadata
    return (meta.get("direction") == "in" and meta.get("remote") == "vehicle") or (
        meta.get("direction") == "out" and meta.get("local") == "vehicle")


def to_vehicle(channel: Channel) -> bool:
    """Whether a MAVLink channel carries frames sent to the vehicle (on the vehicle's link)."""
    meta = channel.metadata
    return (meta.get("direction") == "out" and meta.get("remote") == "vehicle") or (
        meta.get("direction") == "in" and meta.get("local") == "vehicle")


def is_raw(channel: Channel) -> bool:
    return channel.topic == RAW_TOPIC


def raw_frame(log_path: str | Path, message: Any) -> bytes:
    """The frame bytes of a message on /mavlink/raw (LogFileError naming `log_path` if it holds none)."""
    try:
        return base64.b64decode(json.loads(message.data)["data"], validate=True)
    except (ValueError, KeyError, TypeError, binascii.Error):
        raise LogFileError(str(log_path), RAW_TOPIC, f"log_time {message.log_time}",
                           "not a base64 MAVLink frame") from None


class Record(NamedTuple):
    """A message's time (ns since the epoch), sequence (MAVLink seq for MAVLink channels) and JSON bytes."""

    log_time: int
    sequence: int
    data: bytes


@dataclass
class Batch:
    """The messages of one chunk, in file order: channel ids, sequences and log times as columns, and the
    whole records of the channels picked."""

    channel_ids: np.ndarray
    sequences: np.ndarray
    log_times: np.ndarray
    picked: list[tuple[Channel, Record]]


class _IndexEntries(NamedTuple):
    """A message index record: (log_time, offset in the uncompressed chunk) of one channel's messages."""

    channel_id: int
    entries: np.ndarray


_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_INDEX_HEAD = struct.Struct("<HI")  # channel id, byte length of the entries
_LENGTH = struct.Struct("<Q")
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time
RECORD_SIZE_LIMIT = 1 << 30
_READERS: dict[int, Any] = {Opcode.CHUNK: Chunk.read, Opcode.SCHEMA: Schema.read, Opcode.CHANNEL: Channel.read,
                            Opcode.METADATA: Metadata.read, Opcode.ATTACHMENT: Attachment.read,
                            Opcode.FOOTER: Footer.read}
_LOOSE_BATCH = 4096
# What a damaged file can raise while being read: it ends the reading, with `error` set.
_READ_ERRORS = (McapError, EOFError, struct.error, zlib.error, ValueError, IndexError, zstandard.ZstdError,
                RuntimeError)


def _little_endian(raw: np.ndarray, at: np.ndarray, size: int) -> np.ndarray:
    """Unsigned little-endian integers of `size` bytes at offsets `at` of a byte array."""
    out = np.zeros(len(at), np.int64)
    for k in range(size):
        out |= raw[at + k].astype(np.int64) << (8 * k)
    return out


class LogReader:
    """One pass over an MCAP file: `messages()` yields (channel, Record); schemas, metadata and attachments on
    the way."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._file = open(self.path, "rb")  # noqa: SIM115 -- closed when messages() ends
            self.size = self.path.stat().st_size
        except OSError as e:
            raise LogFileError(str(self.path), None, "", e.strerror or str(e)) from None
        self.channels: dict[int, Channel] = {}
        self.schemas: dict[int, Schema] = {}  # by id, each read before the first channel that names it
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: dict[str, bytes] = {}
        self.complete = False
        self.error = ""

    def position(self) -> int:
        """Bytes read so far (for a progress bar)."""
        return self._file.tell() if not self._file.closed else self.size

    def messages(self) -> Iterator[tuple[Channel, Record]]:
        """Every message in file order. A file cut short ends early: `complete` is False and `error` says why."""
        for batch in self.batches():
            yield from batch.picked

    def batches(self, pick: Callable[[Channel], bool] = lambda channel: True) -> Iterator[Batch]:
        """The messages chunk by chunk, as columns; the whole record only of channels `pick` chooses."""
        self._pick = pick
        self._picked: dict[int, bool] = {}
        # A chunk waits for the message indexes written after it: with them its messages are found
        # without walking the records one by one. Messages outside chunks are gathered into batches.
        pending: tuple[Chunk, list[tuple[int, np.ndarray]]] | None = None
        loose: list[tuple[Channel, Record]] = []
        try:
            for record in self._records():
                if isinstance(record, _IndexEntries):
                    if pending is not None:
                        pending[1].append((record.channel_id, record.entries))
                    continue
                if pending is not None:
                    yield self._chunk(*pending)
                    pending = None
                if isinstance(record, Message):
                    channel = self.channels.get(record.channel_id)
                    if channel is not None:
                        loose.append((channel, Record(record.log_time, record.sequence, record.data)))
                    if len(loose) >= _LOOSE_BATCH:
                        yield self._loose(loose)
                        loose = []
                    continue
                if loose:
                    yield self._loose(loose)
                    loose = []
                if isinstance(record, Chunk):
                    pending = (record, [])
                elif isinstance(record, Channel):
                    self.channels[record.id] = record
                elif isinstance(record, Schema):
                    self.schemas[record.id] = record
                elif isinstance(record, Metadata):
                    self.metadata[record.name] = dict(record.metadata)
                elif isinstance(record, Attachment):
                    self.attachments[record.name] = record.data
                elif isinstance(record, Footer):
                    self.complete = True
            if pending is not None:
                chunk, pending = pending, None
                yield self._chunk(*chunk)
            if loose:
                yield self._loose(loose)
        except InvalidMagic:
            raise LogFileError(str(self.path), None, "", "not an MCAP file (no MCAP magic bytes)") from None
        except _READ_ERRORS as e:
            self.error = str(e) if str(e) and not isinstance(e, EndOfFile) else f"cut short at {self.size} bytes"
        finally:
            self._file.close()
        if self.error:
            # What was whole before the cut still counts: a chunk whose indexes were cut, loose messages.
            try:
                if pending is not None:
                    yield self._chunk(pending[0], None)
                if loose:
                    yield self._loose(loose)
            except _READ_ERRORS:
                pass

    def _loose(self, messages: list[tuple[Channel, Record]]) -> Batch:
        picked = [(ch, r) for ch, r in messages if self._take(ch.id)]
        return Batch(np.array([ch.id for ch, _ in messages], np.int64),
                     np.array([r.sequence for _, r in messages], np.int64),
                     np.array([r.log_time for _, r in messages], np.int64), picked)

    def _records(self) -> Iterator[Any]:
        """The file's top-level records, parsed by mcap's record classes; the indexes (the summary repeats
        what a linear pass sees, and mcap parses each index entry by itself) are skipped unread."""
        f = self._file
        magic = f.read(8)
        if magic != MCAP_MAGIC:
            raise InvalidMagic(tuple(magic))
        while True:
            head = f.read(9)
            if len(head) < 9:
                raise EndOfFile()
            opcode, length = _RECORD_HEAD.unpack(head)
            if length > RECORD_SIZE_LIMIT:
                raise McapError(f"a record of {length} bytes (opcode {opcode}): not a log this reader takes")
            if opcode == Opcode.MESSAGE_INDEX:
                body = f.read(length)
                if len(body) < length:
                    raise EndOfFile()
                channel_id, size = _INDEX_HEAD.unpack_from(body)
                yield _IndexEntries(channel_id, np.frombuffer(body, "<u8", size // 8, 6).reshape(-1, 2))
                continue
            reader = _READERS.get(opcode)
            if reader is None and opcode != Opcode.MESSAGE:
                f.seek(length, 1)
                continue
            body = f.read(length)
            if len(body) < length:
                raise EndOfFile()
            stream = ReadDataStream(BytesIO(body))
            yield Message.read(stream, length) if reader is None else reader(stream)
            if opcode == Opcode.FOOTER:
                return

    def _chunk(self, chunk: Chunk, indexes: list[tuple[int, np.ndarray]] | None) -> Batch:
        """The messages of a chunk. mcap's reader builds each record through several small reads (~6 us a
        message, most of a replay's time); here they are located by the chunk's message indexes and read as
        numpy columns, or, without usable indexes, sliced out one by one with struct, following the MCAP
        spec's layout. The rare other records are left to mcap's parsers."""
        if chunk.compression == "zstd":
            data = zstandard.ZstdDecompressor().decompress(chunk.data, max_output_size=chunk.uncompressed_size)
        elif chunk.compression == "lz4":
            data = lz4.frame.decompress(chunk.data)
        elif chunk.compression == "":
            data = chunk.data
        else:
            raise UnsupportedCompressionError(chunk.compression)
        if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
            raise McapError(f"a chunk of messages from {chunk.message_start_time} ns is corrupt (CRC mismatch)")
        if indexes and all(cid in self.channels for cid, _ in indexes):
            batch = self._indexed(data, indexes)
            if batch is not None:
                return batch
        return self._scanned(data)

    def _indexed(self, data: bytes, indexes: list[tuple[int, np.ndarray]]) -> Batch | None:
        """The chunk's messages found by its indexes; None if the chunk holds other records too (a channel
        first seen here) or the indexes do not fit it, for the scan to read."""
        ids = np.concatenate([np.full(len(e), cid, np.int64) for cid, e in indexes])
        entries = np.concatenate([e for _, e in indexes])
        order = np.argsort(entries[:, 1], kind="stable")
        ids, times, offsets = ids[order], entries[order, 0].astype(np.int64), entries[order, 1].astype(np.int64)
        if len(offsets) == 0 or offsets[0] < 0 or offsets[-1] + 31 > len(data):
            return None
        raw = np.frombuffer(data, np.uint8)
        lengths = _little_endian(raw, offsets + 1, 8)  # opcode (1), then the uint64 record length
        if int((lengths + 9).sum()) != len(data) or np.any(offsets[1:] != offsets[:-1] + 9 + lengths[:-1]):
            return None
        seqs = _little_endian(raw, offsets + 11, 4)  # ... channel id (2), then the uint32 sequence
        picked: list[tuple[Channel, Record]] = []
        wanted = [cid for cid, _ in indexes if self._take(cid)]
        if wanted:
            view = memoryview(data)
            for row in np.nonzero(np.isin(ids, wanted))[0]:
                o = int(offsets[row])
                picked.append((self.channels[int(ids[row])],
                               Record(int(times[row]), int(seqs[row]), bytes(view[o + 31:o + 9 + int(lengths[row])]))))
        return Batch(ids, seqs, times, picked)

    def _take(self, channel_id: int) -> bool:
        take = self._picked.get(channel_id)
        if take is None:
            take = self._picked[channel_id] = self._pick(self.channels[channel_id])
        return take

    def _scanned(self, data: bytes) -> Batch:
        view = memoryview(data)
        channels, picked_ids = self.channels, self._picked
        head, message_head = _RECORD_HEAD, _MESSAGE_HEAD
        ids: list[int] = []
        seqs: list[int] = []
        times: list[int] = []
        picked: list[tuple[Channel, Record]] = []
        pos, end = 0, len(data)
        while pos + 9 <= end:
            opcode, length = head.unpack_from(data, pos)
            body = pos + 9
            pos = body + length
            if pos > end:
                raise EndOfFile()
            if opcode == Opcode.MESSAGE:
                channel_id, sequence, log_time, _ = message_head.unpack_from(data, body)
                take = picked_ids.get(channel_id)
                if take is None:
                    channel = channels.get(channel_id)
                    if channel is None:
                        continue  # a message before its channel: not a log we wrote; skipped
                    take = picked_ids[channel_id] = self._pick(channel)
                if take:
                    picked.append((channels[channel_id], Record(log_time, sequence, bytes(view[body + 22:pos]))))
                ids.append(channel_id)
                seqs.append(sequence)
                times.append(log_time)
            elif opcode == Opcode.CHANNEL:
                record = Channel.read(ReadDataStream(BytesIO(data[body:pos])))
                channels[record.id] = record
            elif opcode == Opcode.SCHEMA:
                schema = Schema.read(ReadDataStream(BytesIO(data[body:pos])))
                self.schemas[schema.id] = schema
        return Batch(np.array(ids, np.int64), np.array(seqs, np.int64), np.array(times, np.int64), picked)
