"""MAVLink telemetry logs (.tlog), as MAVProxy and QGroundControl write them, to and from our MCAP logs.

A tlog has no header: it is records back to back, each an 8-byte big-endian count of
microseconds since the Unix epoch followed by one MAVLink frame exactly as it crossed
the link (v1 or v2, signature included), which is how pymavlink's `mavlogfile` reads it.
It says nothing about links or directions, so:

- `export_tlog` writes the raw frames of the vehicle's link, both directions, in log
  order, stamped with their log_time truncated to the microsecond;
- `import_tlog` records every frame on one link, "tlog" (local "gcs", remote "vehicle"),
  as "out" when its sender is a ground station (a HEARTBEAT of type MAV_TYPE_GCS, or
  sysid 255 and no heartbeat at all) and "in" otherwise.

Frames go through unchanged both ways, so export(import(tlog)) gives back the tlog's
bytes when every frame in it is one pymavlink can read. Import skips the frames pymavlink
cannot read (bad CRC, unknown message) and a last record cut short, and counts both in
the MCAP's "tlog" metadata record.

Example:
    >>> import tempfile, pathlib
    >>> from pymavlink.dialects.v20 import ardupilotmega as mavlink
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> beat = mavlink.MAVLink_heartbeat_message(10, 3, 0, 0, 0, 3).pack(mavlink.MAVLink(None, 1, 1))
    >>> _ = (d / "a.tlog").write_bytes(struct.pack(">Q", 1_700_000_000_000_000) + beat)
    >>> import_tlog(d / "a.tlog", d / "a.mcap"), export_tlog(d / "a.mcap", d / "b.tlog")
    (1, 1)
    >>> (d / "b.tlog").read_bytes() == (d / "a.tlog").read_bytes()
    True
"""

from __future__ import annotations

import contextlib
import errno
import mmap
import os
import secrets
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import LogFileError
from rover_planner.telemetry.log_reader import LogReader, from_vehicle, is_raw, raw_frame, to_vehicle
from rover_planner.telemetry.recorder import Recorder

LINK = "tlog"
_STAMP = struct.Struct(">Q")
# Same tolerance as pymavlink's mavlogfile.scan_timestamp when it looks for the next record after bad data.
_RESYNC_WINDOW_US = 3 * 24 * 3600 * 10**6
# MCAP times are uint64 nanoseconds: a larger stamp cannot be a real time, only bytes that are not a record.
_MAX_US = (2**64 - 1) // 1000


@dataclass
class _Scan:
    """What reading a tlog skipped, for the caller's counts."""

    frames: int = 0  # frames pymavlink decoded
    skipped: int = 0  # whole records whose frame pymavlink cannot decode (bad CRC, unknown message id)
    lost_bytes: int = 0  # bytes between records that lost their framing and the next record found
    truncated_bytes: int = 0  # the last record, cut short


def _frame_length(data: Any, at: int) -> int | None:
    """Length of the frame starting at `at` (0 if the data ends first), None if no frame starts there."""
    end = len(data)
    if at >= end:
        return 0
    marker = data[at]
    if marker not in (mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2):
        return None
    if at + 3 > end:  # the length and, in v2, the flags telling whether a signature follows
        return 0
    if marker == mavlink.PROTOCOL_MARKER_V1:
        length = mavlink.HEADER_LEN_V1 + data[at + 1] + 2
    else:
        signed = data[at + 2] & mavlink.MAVLINK_IFLAG_SIGNED
        length = mavlink.HEADER_LEN_V2 + data[at + 1] + 2 + (mavlink.MAVLINK_SIGNATURE_BLOCK_LEN if signed else 0)
    return length if at + length <= end else 0


def _records(data: Any, source: str, scan: _Scan) -> Iterator[tuple[int, bytes, Any]]:
    """(microseconds, frame bytes, decoded message or None) for each whole record, in file order."""
    parser = mavlink.MAVLink(None)
    at, last_us = 0, None
    while at < len(data):
        if at + _STAMP.size > len(data):
            scan.truncated_bytes = len(data) - at
            return
        (us,) = _STAMP.unpack_from(data, at)
        length = _frame_length(data, at + _STAMP.size) if us <= _MAX_US else None
        if length is None:
            if last_us is None:
                raise LogFileError(source, None, "", "not a tlog (no MAVLink frame after the first 8-byte timestamp)")
            found = _resync(data, at + 1, last_us)
            scan.lost_bytes += found - at
            at = found
            continue
        if length == 0:
            scan.truncated_bytes = len(data) - at
            return
        frame = bytes(data[at + _STAMP.size:at + _STAMP.size + length])  # a copy: the mmap closes after
        at += _STAMP.size + length
        last_us = us
        yield us, frame, _decode(parser, frame, scan)


def _resync(data: Any, start: int, last_us: int) -> int:
    """Offset of the next record whose time is within days of the last good one (as pymavlink does), or the end."""
    for at in range(start, len(data) - _STAMP.size):
        if data[at + _STAMP.size] in (mavlink.PROTOCOL_MARKER_V1, mavlink.PROTOCOL_MARKER_V2):
            (us,) = _STAMP.unpack_from(data, at)
            if abs(us - last_us) <= _RESYNC_WINDOW_US:
                return at
    return len(data)


def _decode(parser: Any, frame: bytes, scan: _Scan) -> Any:
    # decode() checks length and CRC; the incompat-flags check is parse_char's, repeated here so that a frame
    # mavlogdump would show as BAD_DATA is skipped here too.
    if frame[0] == mavlink.PROTOCOL_MARKER_V2 and frame[2] & ~mavlink.MAVLINK_IFLAG_SIGNED:
        msg = None
    else:
        try:
            msg = parser.decode(bytearray(frame))
        except (mavlink.MAVError, ValueError, struct.error):
            msg = None
    if msg is None or isinstance(msg, mavlink.MAVLink_unknown):
        scan.skipped += 1
        return None
    scan.frames += 1
    return msg


def _ground_stations(data: Any, source: str) -> set[tuple[int, int]]:
    """The (sysid, compid) of every sender that is a ground station by the module docstring's rule."""
    gcs: set[tuple[int, int]] = set()
    beating: set[tuple[int, int]] = set()
    senders: set[tuple[int, int]] = set()
    for _us, _frame, msg in _records(data, source, _Scan()):
        if msg is None:
            continue
        sender = (msg.get_srcSystem(), msg.get_srcComponent())
        senders.add(sender)
        if msg.get_msgId() == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            beating.add(sender)
            if msg.type == mavlink.MAV_TYPE_GCS:
                gcs.add(sender)
    return gcs | {s for s in senders - beating if s[0] == 255}


def _temp_beside(path: Path) -> Path:
    # Same directory, so the final rename is atomic; the random part keeps two writers apart.
    return path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.part")


def _same_file(a: Path, b: Path) -> bool:
    with contextlib.suppress(OSError):
        return b.exists() and os.path.samefile(a, b)
    return False


def _os_reason(e: OSError) -> str:
    return e.strerror or str(e)


def export_tlog(log_path: str | Path, tlog_path: str | Path) -> int:
    """Write the raw frames of the vehicle's link in `log_path` (both directions, in log order) to `tlog_path`.

    Returns the number of frames written. The tlog appears whole or not at all (written
    beside it, then renamed); LogFileError if either file cannot be used.
    """
    log_path, tlog_path = Path(log_path), Path(tlog_path)
    if _same_file(log_path, tlog_path):
        raise LogFileError(str(tlog_path), None, "", "is the MCAP log being exported")
    reader = LogReader(log_path)
    tmp = _temp_beside(tlog_path)
    frames = 0
    try:
        # 0o666 and the umask, as for any file we create (mkstemp's 0600 would survive the rename).
        with os.fdopen(os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666), "wb") as out:
            for channel, message in reader.messages():
                if is_raw(channel) and (from_vehicle(channel) or to_vehicle(channel)):
                    out.write(_STAMP.pack(message.log_time // 1000) + raw_frame(log_path, message))
                    frames += 1
        os.replace(tmp, tlog_path)
    except OSError as e:
        raise LogFileError(str(tlog_path), None, "", _os_reason(e)) from None
    finally:
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
    return frames


def import_tlog(tlog_path: str | Path, mcap_path: str | Path) -> int:
    """Record every frame of `tlog_path` into a new MCAP log `mcap_path`, at its time, on link "tlog".

    Returns the number of frames recorded; the frames skipped and a last record cut short
    are counted in the log's "tlog" metadata. LogFileError if the file is not a tlog or
    either file cannot be used; the MCAP appears whole or not at all.
    """
    tlog_path, mcap_path = Path(tlog_path), Path(mcap_path)
    if _same_file(tlog_path, mcap_path):
        raise LogFileError(str(mcap_path), None, "", "is the tlog being imported")
    try:
        with open(tlog_path, "rb") as f:
            size = os.fstat(f.fileno()).st_size
            # mmap: a tlog can be larger than we want in memory, and is read twice.
            data = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) if size else b""
    except OSError as e:
        raise LogFileError(str(tlog_path), None, "", _os_reason(e)) from None
    try:
        return _import(data, tlog_path, mcap_path)
    finally:
        if isinstance(data, mmap.mmap):
            data.close()


def _import(data: Any, tlog_path: Path, mcap_path: Path) -> int:
    source = str(tlog_path)
    ground_stations = _ground_stations(data, source)
    if not mcap_path.parent.is_dir():  # as export does; Recorder would create the folder
        raise LogFileError(str(mcap_path), None, "", os.strerror(errno.ENOENT))
    tmp = _temp_beside(mcap_path)
    try:
        rec = Recorder(tmp, warn=lambda text: None)  # a write error shows as rec.failed, raised below as one line
    except LogFileError as e:
        raise LogFileError(str(mcap_path), None, "", e.reason) from None
    scan = _Scan()
    try:
        rec.add_link(LINK, source, local="gcs", remote="vehicle")
        for us, frame, msg in _records(data, source, scan):
            if msg is not None:
                out = (msg.get_srcSystem(), msg.get_srcComponent()) in ground_stations
                rec.frame(LINK, "out" if out else "in", frame, msg, t_ns=us * 1000)
        if len(data) and not scan.frames:
            raise LogFileError(source, None, "", "not a tlog (no MAVLink frame pymavlink can read)")
        rec.metadata("tlog", {"source": source, "frames": scan.frames, "skipped_frames": scan.skipped,
                              "lost_bytes": scan.lost_bytes, "truncated_bytes": scan.truncated_bytes})
        rec.close()
        if rec.failed:
            raise LogFileError(str(mcap_path), None, "", rec.failed)
        os.replace(tmp, mcap_path)
    except OSError as e:
        raise LogFileError(str(mcap_path), None, "", _os_reason(e)) from None
    finally:
        rec.close()
        with contextlib.suppress(OSError):
            tmp.unlink(missing_ok=True)
    return scan.frames
