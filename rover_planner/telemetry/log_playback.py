"""Playing a recorded log back: the vehicle's frames re-sent bit for bit, at their recorded pace, to a MAVLink link.

Like pymavlink's mavplayback.py, but from our MCAP logs: the raw frames the vehicle sent
(never the ground station's or the planner's) go out one `write` each, in log order, so a
ground station or a Foxglove bridge listening on the URL sees the vehicle again. Frame i
is due `(log_time[i] - log_time[0]) / rate` seconds after the first, on the monotonic
clock, so pacing does not drift over a long log; a frame already late goes at once.
`rate=None` sends as fast as the link takes them.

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
from collections.abc import Callable
from pathlib import Path
from typing import Any

from pymavlink import mavutil

from rover_planner.common.errors import InputError, VehicleError
from rover_planner.telemetry.log_reader import LogReader, from_vehicle, is_raw, raw_frame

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
    if rate is not None and not (math.isfinite(rate) and rate > 0):
        raise InputError("play", "rate", rate, "must be a positive number (None: as fast as possible)")
    reader = LogReader(log_path)
    conn = _open(url)
    sent = 0
    try:
        start, first_ns = 0.0, None
        for channel, message in reader.messages():
            if not (is_raw(channel) and from_vehicle(channel)):
                continue
            frame = raw_frame(reader.path, message)
            if first_ns is None:
                start, first_ns = time.monotonic(), message.log_time
            log_s = (message.log_time - first_ns) / 1e9
            if rate is not None:
                # One sleep up to the frame's due time: the wait is bounded by the log's own span.
                delay = start + log_s / rate - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            try:
                conn.write(frame)
            except OSError as e:
                raise VehicleError(f"{url}: {e.strerror or e}") from None
            sent += 1
            if on_progress is not None:
                on_progress(sent, log_s)
    finally:
        conn.close()
    return sent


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

