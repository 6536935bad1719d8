"""Everything on the MAVLink links, plus the planner's own topics, recorded to an MCAP file.

Each MAVLink frame is written twice, at the time it was received or sent (log_time, ns
since the Unix epoch; the MCAP `sequence` is the frame's MAVLink seq):

- decoded, on `/mavlink/<MESSAGE_NAME>`, JSON with a JSON Schema from pymavlink's
  definitions; one channel per link, direction, sysid and compid (in its metadata);
- raw, the exact bytes (base64 in JSON), on `/mavlink/raw`, one channel per link and
  direction, so a replay can re-send them bit for bit.

Other topics (Foxglove messages, planner events) go through `publish`. On a link given
to `attach`, frames and messages are encoded and written when the link has nothing to
read (pymavlink's idle hooks), in the order they came and with the times they came at:
behind a lock-stepped vehicle that is while it runs its next window, so the recording
is off the exchange's critical path (about a third of the planner's time per window).
Elsewhere, and after PENDING_MAX held, they are written at once. With `live`, every
decoded frame and published message is handed to that live view too as it is written
(the same JSON bytes; telemetry/live_view.py), which never holds up recording. A background
thread closes the current chunk and flushes it to disk at least every `flush_s`, so a
process killed with SIGKILL leaves a file readable up to the last second; `close()`
writes the summary and index. A write error mid-run is reported once through `warn`
and recording stops; the mission goes on.

With `max_bytes`, the log is cut into parts: when a part has grown past it (checked at
each flush) it is finished and the next one started, `run-X.mcap`, `run-X.2.mcap`, ...
Each part is a complete MCAP file with its own schemas and channels and the metadata
records written so far (attachments stay in the first), so any part opens on its own.

Example:
    >>> import tempfile, pathlib
    >>> from pymavlink.dialects.v20 import ardupilotmega as mavlink
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "x.mcap"
    >>> rec = Recorder(path)
    >>> rec.add_link("vehicle", "udpout:127.0.0.1:14550", local="planner", remote="vehicle")
    >>> frame = mavlink.MAVLink_heartbeat_message(10, 3, 0, 0, 0, 3).pack(mavlink.MAVLink(None, 1, 1))
    >>> rec.frame("vehicle", "in", frame)
    >>> rec.close()
    >>> rec.messages
    2
"""

from __future__ import annotations

import base64
import contextlib
import hashlib
import json
import os
import shutil
import sys
import threading
import time
from collections import deque
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from mcap.writer import CompressionType, Writer
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import LogFileError
from rover_planner.mavlink.mavlink_json import (
    UNKNOWN_SCHEMA,
    is_unknown,
    message_json,
    message_schema,
    schema_name,
    to_json,
)
from rover_planner.telemetry.foxglove_messages import FOXGLOVE_SCHEMAS, foxglove_schema
from rover_planner.telemetry.log_topics import EVENTS_SCHEMA, EVENTS_TOPIC, RAW_SCHEMA, RAW_TOPIC

if TYPE_CHECKING:
    from rover_planner.telemetry.live_view import LiveView

MIN_FREE_BYTES = 16 * 2**20
DEFAULT_MAX_BYTES = 1024 * 2**20  # per part of a log (--log-max-mb)
PENDING_MAX = 256  # frames and messages held for an idle moment of an attached link, at most
_RAW_JSON_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema", "title": RAW_SCHEMA,
    "description": "One MAVLink frame exactly as it crossed the link (header, payload, CRC, signature).",
    "type": "object", "properties": {"data": {"type": "string", "contentEncoding": "base64"}}, "required": ["data"],
}
_EVENTS_JSON_SCHEMA = {
    "$schema": "https://json-schema.org/draft/2020-12/schema", "title": EVENTS_SCHEMA,
    "description": "A planner event (plan, replan, upload, error) with its figures, for log analysis.",
    "type": "object", "properties": {"kind": {"type": "string"}}, "required": ["kind"],
}


def default_log_path(command: str, directory: str | Path = "logs") -> Path:
    """logs/<command>-YYYYmmdd-HHMMSS.mcap (local time), the default of `--log`; -2, -3... when two runs
    start in the same second (the recorder then creates it exclusively)."""
    stem = Path(directory) / f"{command}-{time.strftime('%Y%m%d-%H%M%S')}"
    path, n = stem.with_suffix(".mcap"), 1
    while path.exists():
        n += 1
        path = Path(f"{stem}-{n}.mcap")
    return path


def part_path(path: Path, part: int) -> Path:
    """The file of part `part` (1: `path` itself) of a log cut by size.

    >>> part_path(Path("logs/run-1.mcap"), 3).as_posix()
    'logs/run-1.3.mcap'
    """
    return path if part == 1 else path.with_name(f"{path.stem}.{part}{path.suffix}")


def topic_schema(topic: str) -> tuple[str, bytes]:
    """The schema name and JSON Schema of one of the topics `publish` takes (Foxglove's or /planner/events); a
    fleet's rover publishes the same topics under /fleet/<name>.

    >>> topic_schema("/vehicle/fix")[0], topic_schema("/fleet/r2/vehicle/pose")[0]
    ('foxglove.LocationFix', 'foxglove.PoseInFrame')
    """
    if topic == EVENTS_TOPIC:
        return EVENTS_SCHEMA, json.dumps(_EVENTS_JSON_SCHEMA).encode()
    if topic.startswith("/fleet/"):
        topic = "/" + topic.split("/", 3)[3]
    name = FOXGLOVE_SCHEMAS[topic]
    return name, foxglove_schema(name)


def advertise_run_topics(view: LiveView) -> None:
    """Declare every topic `publish` takes to a live view, so a viewer's panels find them before their first
    message (and a replay has topics to be subscribed to before it starts)."""
    for topic in (*FOXGLOVE_SCHEMAS, EVENTS_TOPIC):
        view.declare(topic, *topic_schema(topic))


def _warn(text: str) -> None:
    print(f"rover-planner: warning: {text}", file=sys.stderr, flush=True)


class Recorder:
    """An MCAP log being written to `path` (created with its folder; LogFileError if it cannot be;
    `exclusive`: LogFileError if it exists; `live`: a live view fed what is recorded, its topics advertised
    from the start)."""

    def __init__(self, path: str | Path, *, flush_s: float = 1.0, warn: Callable[[str], None] = _warn,
                 exclusive: bool = False, max_bytes: int | None = None, live: LiveView | None = None) -> None:
        self.path = Path(path)
        self.live = live
        if live is not None:
            advertise_run_topics(live)
        self.warn = warn
        self.failed: str | None = None
        self.messages = 0
        self.max_bytes = max_bytes
        self.parts = [self.path]  # the files written, in order
        self._exclusive = exclusive
        self._lock = threading.Lock()
        self._metadata: list[tuple[str, dict[str, str]]] = []  # repeated in every part
        try:
            if self.path.parent.exists() and not self.path.parent.is_dir():
                raise LogFileError(str(self.path), "--log", "", f"{self.path.parent} is not a folder")
            self.path.parent.mkdir(parents=True, exist_ok=True)
            if shutil.disk_usage(self.path.parent).free < MIN_FREE_BYTES:
                raise LogFileError(str(self.path), "--log", "", "less than 16 MiB free on its disk")
            self._open(self.path)
        except OSError as e:
            raise LogFileError(str(self.path), "--log", "", e.strerror or str(e)) from None
        self._links: dict[str, dict[str, str]] = {}
        self._parsers: dict[str, Any] = {}
        self._dirty = False
        self._autopilot_version = False
        self._pending: deque[Callable[[], None]] = deque()  # writes held until a link is idle
        self._deferred = False  # a link's idle hook drains them
        self._closed = threading.Event()
        self._flusher = threading.Thread(target=self._flush_loop, args=(flush_s,), name="mcap-flush", daemon=True)
        self._flusher.start()

    def _open(self, path: Path) -> None:
        # Closed by close(); the writer owns it meanwhile. Exclusive: a default name never overwrites.
        self._file = open(path, "xb" if self._exclusive else "wb")  # noqa: SIM115
        # zstd per chunk: MAVLink JSON shrinks ~10x; chunks close at 1 MiB or every flush_s.
        self._writer = Writer(self._file, compression=CompressionType.ZSTD)
        self._writer.start(profile="", library="rover-planner")
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple, int] = {}
        for name, data in self._metadata:
            self._writer.add_metadata(name, data)
        self._writer.flush()

    def _next_part(self) -> None:
        """Finish this part and go on in the next (under the lock)."""
        self._writer.finish()
        os.fsync(self._file.fileno())
        self._file.close()
        path = part_path(self.path, len(self.parts) + 1)
        self.parts.append(path)
        self._open(path)

    # --- links -------------------------------------------------------------------------

    def add_link(self, name: str, url: str, *, local: str, remote: str) -> None:
        """Declare a link: `local` is who records ('planner', 'vehicle'), `remote` who is at the other end."""
        self._links[name] = {"link": name, "url": url, "local": local, "remote": remote}

    def attach(self, conn: Any, name: str, url: str, *, local: str = "planner", remote: str = "vehicle") -> None:
        """Record everything a pymavlink connection receives (message hook) and writes (its write), written
        out when it has nothing to read (its idle hooks: attach after a LockStep, so that the grant goes
        out first and the vehicle runs while we write)."""
        self.add_link(name, url, local=local, remote=remote)
        conn.idle_hooks.append(lambda _conn: self.drain())
        self._deferred = True

        def received(_conn: Any, msg: Any) -> None:
            if msg.get_type() != "BAD_DATA":
                self.frame(name, "in", msg.get_msgbuf(), msg)

        conn.message_hooks.append(received)
        write = conn.write

        def recording_write(data: bytes) -> Any:
            result = write(data)
            self.frame(name, "out", bytes(data))
            return result

        conn.write = recording_write

    def frame(self, link: str, direction: str, data: bytes, msg: Any | None = None, t_ns: int | None = None) -> None:
        """Record the bytes of one or more frames that crossed `link` ('in' or 'out'); `msg` if already decoded."""
        if self.failed or self._closed.is_set():
            return
        t = time.time_ns() if t_ns is None else t_ns
        self._hold(lambda: self._write_frames(link, direction, data, msg, t))

    def _write_frames(self, link: str, direction: str, data: bytes, msg: Any | None, t: int) -> None:
        for m in [msg] if msg is not None else self._parse(link, direction, data):
            buf = m.get_msgbuf()
            seq = m.get_seq()
            raw = self._raw_channel(link, direction)
            self._writer.add_message(raw, t, b'{"data":"' + base64.b64encode(buf) + b'"}', t, seq)
            decoded = self._decoded_channel(link, direction, m)
            data = message_json(m)
            self._writer.add_message(decoded, t, data, t, seq)
            self.messages += 2
            if self.live is not None:
                self.live.publish(f"/mavlink/{m.get_type()}", data, t, source=(m.get_srcSystem(), m.get_srcComponent()))
            if m.get_msgId() == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION and not self._autopilot_version:
                self._autopilot_version = True
                self._add_metadata("autopilot_version", {
                    "sysid": str(m.get_srcSystem()), "link": link, **{
                        k: str(v) for k, v in json.loads(message_json(m)).items()}})

    def _hold(self, write: Callable[[], None]) -> None:
        """`write` now, or (an attached link's idle hook drains them) when the link is idle."""
        self._pending.append(write)
        if not self._deferred or len(self._pending) >= PENDING_MAX:
            self.drain()

    def drain(self) -> None:
        """Write what is held, in order."""
        if not self._pending:
            return
        with self._lock:
            while self._pending:
                write = self._pending.popleft()
                if self.failed or self._closed.is_set():
                    continue  # dropped, as anything recorded after a failure or close
                try:
                    write()
                    self._dirty = True
                except OSError as e:
                    self._fail(e)

    def _parse(self, link: str, direction: str, data: bytes) -> list[Any]:
        parser = self._parsers.get(link + direction)
        if parser is None:
            parser = self._parsers[link + direction] = mavlink.MAVLink(None)
            parser.robust_parsing = True
        try:
            return [m for m in parser.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]
        except Exception:  # bytes we send that pymavlink cannot parse are not a reason to stop the mission
            return []

    def _schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = self._schemas.get(name)
        if sid is None:
            sid = self._schemas[name] = self._writer.register_schema(name, encoding, data)
        return sid

    def _raw_channel(self, link: str, direction: str) -> int:
        key = (link, direction)
        cid = self._channels.get(key)
        if cid is None:
            sid = self._schema(RAW_SCHEMA, "jsonschema", json.dumps(_RAW_JSON_SCHEMA).encode())
            meta = {**self._links.get(link, {"link": link}), "direction": direction}
            cid = self._channels[key] = self._writer.register_channel(RAW_TOPIC, "json", sid, meta)
        return cid

    def _decoded_channel(self, link: str, direction: str, msg: Any) -> int:
        key = (link, direction, msg.get_srcSystem(), msg.get_srcComponent(), msg.get_type())
        cid = self._channels.get(key)
        if cid is None:
            if is_unknown(msg):  # an id the dialect lacks: its own topic, e.g. /mavlink/UNKNOWN_60000
                name, schema = "mavlink.UNKNOWN", json.dumps(UNKNOWN_SCHEMA).encode()
            else:
                name, schema = schema_name(type(msg)), json.dumps(message_schema(type(msg))).encode()
            meta = {**self._links.get(link, {"link": link}), "direction": direction,
                    "sysid": str(key[2]), "compid": str(key[3])}
            topic = f"/mavlink/{key[4]}"
            cid = self._channels[key] = self._writer.register_channel(topic, "json", self._schema(name, "jsonschema",
                                                                                                 schema), meta)
            if self.live is not None:
                self.live.declare(topic, name, schema)
        return cid

    # --- other topics ------------------------------------------------------------------

    def publish(self, topic: str, payload: dict[str, Any], t_ns: int | None = None) -> None:
        """A JSON message on a Foxglove topic (schema by FOXGLOVE_SCHEMAS) or on /planner/events. `payload` may
        be encoded later (see attach): a value nobody changes afterwards."""
        if self.failed or self._closed.is_set():
            return
        t = time.time_ns() if t_ns is None else t_ns
        self._hold(lambda: self._write_message(topic, payload, t))

    def _write_message(self, topic: str, payload: dict[str, Any], t: int) -> None:
        cid = self._channels.get(topic)
        if cid is None:
            name, schema = topic_schema(topic)
            cid = self._channels[topic] = self._writer.register_channel(topic, "json", self._schema(name, "jsonschema",
                                                                                                  schema))
        data = to_json(payload)
        self._writer.add_message(cid, t, data, t)
        self.messages += 1
        if self.live is not None:
            self.live.publish(topic, data, t)

    def metadata(self, name: str, data: dict[str, str]) -> None:
        """A metadata record (string keys and values)."""
        self._guarded(lambda: self._add_metadata(name, {k: str(v) for k, v in data.items()}))

    def _add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._metadata.append((name, data))
        self._writer.add_metadata(name, data)

    def attach_file(self, path: str | Path, media_type: str = "application/octet-stream") -> None:
        """The file's bytes as an attachment named by its path."""
        p = Path(path)
        data = p.read_bytes()
        t = time.time_ns()
        self._guarded(lambda: self._writer.add_attachment(t, int(p.stat().st_mtime * 1e9), str(p), media_type, data))

    def _guarded(self, action: Callable[[], None]) -> None:
        if self.failed or self._closed.is_set():
            return
        self.drain()  # after what came before it
        with self._lock:
            if self._closed.is_set():
                return
            try:
                action()
                self._dirty = True
            except OSError as e:
                self._fail(e)

    # --- durability --------------------------------------------------------------------

    def _fail(self, e: OSError) -> None:
        self.failed = e.strerror or str(e)
        self.warn(f"{self.parts[-1]}: recording stopped: {self.failed}; the mission goes on")

    def _flush_loop(self, every_s: float) -> None:
        while not self._closed.wait(every_s):
            self.flush()

    def flush(self) -> None:
        """Close the chunk in progress and push it to the disk (the file is readable up to here)."""
        self.drain()
        with self._lock:
            if not self._dirty or self.failed or self._closed.is_set():
                return
            try:
                self._writer.flush()
                self._dirty = False
                if self.max_bytes is not None and self._file.tell() >= self.max_bytes:
                    self._next_part()
            except OSError as e:
                self._fail(e)
                return
        try:  # the wait for the disk outside the lock: the link loop goes on recording meanwhile
            os.fsync(self._file.fileno())
        except (OSError, ValueError) as e:  # ValueError: closed meanwhile
            if isinstance(e, OSError):
                self._fail(e)

    def close(self) -> None:
        """Write the summary and index and close the file (idempotent)."""
        if self._closed.is_set():
            return
        self.drain()
        self._closed.set()
        self._flusher.join(timeout=5)
        with self._lock:
            try:
                if not self.failed:
                    self._writer.finish()
            except OSError as e:
                self._fail(e)
            finally:
                with contextlib.suppress(OSError):
                    self._file.close()


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()
