"""Playing a recorded log back at its recorded pace: the vehicle's frames re-sent bit for bit to a MAVLink link
(`play`), or the log's topics streamed to Foxglove (`stream_live`, through telemetry/live_view.py).

Like pymavlink's mavplayback.py, but from our MCAP logs: the raw frames the vehicle sent
(never the ground station's or the planner's) go out one `write` each, in log order, so a
ground station or a Foxglove bridge listening on the URL sees the vehicle again. Frame i
is due `(log_time[i] - log_time[0]) / rate` seconds after the first, on the monotonic
clock, so pacing does not drift over a long log; a frame already late goes at once.
`rate=None` sends as fast as the link takes them. `stream_live` sends every decoded topic
(raw frames left out, as in a live run) with the schemas the log holds.

Example:
    >>> import socket, tempfile, pathlib
    >>> from pymavlink.dialects.v20 import ardupilotmega as mavlink
    >>> from rover_planner.telemetry.recorder import Recorder
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "x.mcap"
    >>> rec = Recorder(path)
    >>> rec.add_link("vehicle", "udpout:127.0.0.1:14550", local="planner", remote="vehicle")
    >>> frame = mavlink.MAVLink_heartbeat_message(10, 3, 0, 0, 0, 3).pack(mavlink.MAVLink(None, 1, 1))
    >>> rec.frame("vehicle", "in", frame); rec.close()
    >>> gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); gcs.bind(("127.0.0.1", 0)); gcs.settimeout(5)
    >>> play(path, f"udpout:127.0.0.1:{gcs.getsockname()[1]}", rate=None)
    1
    >>> gcs.recv(300) == frame
    True
    >>> gcs.close()
"""

from __future__ import annotations

import math
import os
import socket
import stat
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

from pymavlink import mavutil

from rover_planner.common.errors import InputError, VehicleError
from rover_planner.telemetry.log_reader import LogReader, Record, from_vehicle, is_raw, raw_frame

if TYPE_CHECKING:
    from mcap.records import Channel

    from rover_planner.telemetry.live_view import LiveView

# A TCP write waits at most this long for room in the socket (pymavlink's socket is non-blocking and drops it).
WRITE_TIMEOUT_S = 5.0
# pymavlink opens these as log files to read (or, for a file under /bin/, runs it), never as a link.
_FILE_SUFFIXES = (".tlog", ".mavlink", ".raw", ".log", ".bin", ".px4log", ".mcap")


def play(log_path: str | Path, url: str, rate: float | None = 1.0, *,
         on_progress: Callable[[int, float], None] | None = None) -> int:
    """Send the vehicle's recorded frames in `log_path` to `url`, `rate` times as fast as recorded (None: at once).

    `on_progress(frames_sent, log_seconds)` is called after each frame, with the log time
    of that frame since the first. Returns the number of frames sent. LogFileError if the
    log cannot be read, VehicleError if the URL cannot be opened or written.
    """
    _check_rate(rate)
    reader = LogReader(log_path)
    conn = _open(url)
    sent = 0
    try:
        for _channel, message, log_s in _paced(reader, lambda ch: is_raw(ch) and from_vehicle(ch), rate):
            try:
                conn.write(raw_frame(reader.path, message))
            except OSError as e:
                raise VehicleError(f"{url}: {e.strerror or e}") from None
            sent += 1
            if on_progress is not None:
                on_progress(sent, log_s)
    finally:
        conn.close()
    return sent


def stream_live(log_path: str | Path, view: LiveView, rate: float | None = 1.0, *,
                on_progress: Callable[[int, float], None] | None = None) -> int:
    """Stream the decoded topics of `log_path` (JSON with a JSON Schema; raw frames left out) to `view`,
    `rate` times as fast as recorded (None: at once, waiting for the live view's queue rather than
    dropping). `on_progress` as for `play`. Returns the number of messages handed to the view.

    Parameters:
        log_path (str | Path): the MCAP log; LogFileError if it cannot be read.
        view (LiveView): the running live view.
        rate (float | None, default 1.0): the pace, times the recorded one; None: as fast as possible.
        on_progress (callable or None, default None): called with (messages so far, log seconds).
    """
    _check_rate(rate)
    reader = LogReader(log_path)

    def streamed(channel: Channel) -> bool:
        schema = reader.schemas.get(channel.schema_id)
        return (not is_raw(channel) and channel.message_encoding == "json" and schema is not None
                and schema.encoding == "jsonschema")

    sent = 0
    for channel, message, log_s in _paced(reader, streamed, rate):
        schema = reader.schemas[channel.schema_id]
        view.declare(channel.topic, schema.name, schema.data)
        view.publish(channel.topic, message.data, message.log_time, wait=rate is None)
        sent += 1
        if on_progress is not None:
            on_progress(sent, log_s)
    return sent


def _check_rate(rate: float | None) -> None:
    if rate is not None and not (math.isfinite(rate) and rate > 0):
        raise InputError("play", "rate", rate, "must be a positive number (None: as fast as possible)")


def _paced(reader: LogReader, pick: Callable[[Channel], bool], rate: float | None
           ) -> Iterator[tuple[Channel, Record, float]]:
    """The messages of the channels `pick` chooses, each when it is due at `rate` (None: at once), with its log
    time in seconds since the first of them."""
    start, first_ns = 0.0, None
    for channel, message in reader.messages():
        if not pick(channel):
            continue
        if first_ns is None:
            start, first_ns = time.monotonic(), message.log_time
        log_s = (message.log_time - first_ns) / 1e9
        if rate is not None:
            # One sleep up to the message's due time: the wait is bounded by the log's own span.
            delay = start + log_s / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        yield channel, message, log_s


def _open(url: str) -> Any:
    """A pymavlink connection that sends to `url`; VehicleError (one line) if it is not a link or cannot be opened."""
    if url.lower().startswith("csv:") or url.lower().endswith(_FILE_SUFFIXES) or (
            os.path.exists(url) and not stat.S_ISCHR(os.stat(url).st_mode)):
        raise VehicleError(f"{url}: a file, not a MAVLink link (udpout:HOST:PORT, tcp:HOST:PORT or a serial port)")
    try:
        # input=False: a bare "udp:HOST:PORT" or "HOST:PORT" sends there, as mavplayback.py's --out does;
        # retries=0: one TCP connection attempt, not six a second apart.
        conn = mavutil.mavlink_connection(url, input=False, retries=0)
    except (OSError, ValueError, ImportError) as e:
        raise VehicleError(f"{url}: {getattr(e, 'strerror', None) or e}") from None
    try:
        if isinstance(conn, mavutil.mavudp) and not conn.udp_server:
            # pymavlink resolves the host at the first write and drops every frame silently if it cannot.
            socket.getaddrinfo(conn.destination_addr[0], conn.destination_addr[1])
        if isinstance(conn, mavutil.mavtcp):
            conn.port.settimeout(WRITE_TIMEOUT_S)
    except OSError as e:
        conn.close()
        raise VehicleError(f"{url}: {e.strerror or e}") from None
    return conn

