"""The ground-station side of `serve`, for one vehicle or a fleet: the GCS links, who may command, MAVLink
routing of what the vehicles say back to them, and what the service says in a vehicle's name.

Each GCS link gets at most BATCH messages per read, and at most PEER_RATE a second (rate_limit.py: the rest
is dropped, not forwarded, and reported once), so a flood from one station neither starves the vehicle
links nor reaches a vehicle. A frame addressed to a system goes only to the GCS link that system was last
seen on (broadcasts, and systems not seen yet, to all), as MAVLink routing has it, so one station's replies
do not flood the others. The links may be written from several threads (a fleet's rovers) while one
reads them: every read and write holds one lock (pymavlink's UDP links keep the set of peers they
write to, which a read may change).

Example (a station's frame reaches `route`):
    >>> got = []
    >>> stations = GroundStations(["udpin:127.0.0.1:0"], route=got.append, warn=print)
    >>> station = connect(f"udpout:127.0.0.1:{stations.links[0].port.getsockname()[1]}", 254)
    >>> station.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    >>> any(stations.serve() for _ in range(100)), [(m.get_type(), m.get_srcSystem()) for m in got]
    (True, [('HEARTBEAT', 254)])
    >>> station.close(); stations.close()
"""

from __future__ import annotations

import math
import threading
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.mavlink.rate_limit import RateLimit
from rover_planner.mavlink.signing import sign_connection, signing_timestamp
from rover_planner.mavlink.vehicle_commands import connect
from rover_planner.mavlink.vehicle_status import statustext_chunks
from rover_planner.mission.geo import GeoPoint, geo_to_enu
from rover_planner.mission.schema import Mission
from rover_planner.telemetry.recorder import Recorder

SERVICE_COMPID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
BATCH = 500  # messages read from one link before the next link's turn
# Frames a station may send whoever it is: they command nothing.
HARMLESS = ("HEARTBEAT", "RADIO_STATUS")


class GroundStations:
    """The GCS links of a service: `serve()` reads them and hands each frame a station may send to
    `route(msg)`; `warn(text, msg)` is told of a station refused (not in `allowed`) or flooding.

    Args:
        urls (list[str]): the stations' connections (pymavlink strings).
        sysid (int, 255): what the service is to them, with component SERVICE_COMPID.
        recorder (Recorder | None, None): records each link as `gcs<i>`.
        signing_key (bytes | None, None): signs the GCS links (unsigned commands are then dropped).
        allowed (frozenset[int] | None, None): the stations' sysids that may command; None: every one.
    """

    def __init__(self, urls: list[str], route: Callable[[Any], None], warn: Callable[[str, Any], None],
                 sysid: int = 255, recorder: Recorder | None = None, signing_key: bytes | None = None,
                 allowed: frozenset[int] | None = None) -> None:
        self.links = [connect(url, sysid, SERVICE_COMPID, option="--gcs") for url in urls]
        if signing_key is not None:
            for g in self.links:
                sign_connection(g, signing_key)
        if recorder is not None:
            for i, (url, g) in enumerate(zip(urls, self.links, strict=True)):
                recorder.attach(g, f"gcs{i}", url, remote="gcs")
        self.route, self.warn = route, warn
        self.allowed = allowed
        self.ignored: dict[int, int] = {}  # refused station -> frames dropped
        self.limit = RateLimit()  # per GCS link
        self.seen_on: dict[int, int] = {}  # system -> the GCS link it was last seen on
        self._serving = False  # reading the links (never re-entered from a hook)
        self._lock = threading.RLock()

    def forward(self, conn: Any, msg: Any) -> None:
        """Message hook on a vehicle's link `conn`: its frame to the stations, but replies to the service."""
        if msg.get_type() != "BAD_DATA" and not for_service(conn, msg):
            self.send(msg.get_msgbuf(), getattr(msg, "target_system", 0))

    def send(self, data: bytes, target_system: int = 0) -> None:
        """To the station link `target_system` was last seen on, or to all (0, or a system not seen)."""
        with self._lock:
            link = self.seen_on.get(target_system or -1)
            for g in self.links if link is None else [self.links[link]]:
                g.write(data)

    def serve(self) -> bool:
        """Read each link (BATCH messages at most) and route what came; whether anything did."""
        if self._serving:
            return False
        self._serving = True
        busy = False
        try:
            for i, g in enumerate(self.links):
                for _ in range(BATCH):
                    with self._lock:
                        msg = g.recv_msg()
                    if msg is None:
                        break
                    busy = True
                    if self.limit.allow(i):
                        self.seen_on[msg.get_srcSystem()] = i
                        self._from_station(msg)
            while self.limit.new_offenders:
                self.warn(f"flood on gcs link {self.limit.new_offenders.pop(0)}: frames dropped", None)
        finally:
            self._serving = False
        return busy

    def _from_station(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        source = msg.get_srcSystem()
        if self.allowed is not None and source not in self.allowed and kind not in HARMLESS:
            if source not in self.ignored:
                self.warn(f"sysid {source} not allowed to command", msg)
            self.ignored[source] = self.ignored.get(source, 0) + 1
            return  # (still recorded: the recorder's hook saw it arrive)
        self.route(msg)

    def close(self) -> None:
        for g in self.links:
            g.close()


class VehicleVoice:
    """What the service says to the stations in one vehicle's name (its sysid and compid): a command's
    COMMAND_ACK, STATUSTEXT in chunks as MAVLink 2 joins them; signed when the GCS links are. Safe to use
    from several threads."""

    def __init__(self, stations: GroundStations, sysid: int, compid: int, signing_key: bytes | None = None) -> None:
        self.stations = stations
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        if signing_key is not None:
            sig = self.mav.signing
            sig.secret_key, sig.sign_outgoing, sig.timestamp = signing_key, True, signing_timestamp()
        self._texts = 0  # texts sent in chunks (each one's id)
        self._lock = threading.Lock()

    def say(self, msg: Any) -> None:
        """Send `msg` in the vehicle's name: to the station it is addressed to, or to all. Packed and sent
        under one lock, so frames leave in the order of their sequence numbers and signing timestamps."""
        with self._lock:
            data = msg.pack(self.mav)
            self.mav.seq = (self.mav.seq + 1) % 256
            self.stations.send(data, getattr(msg, "target_system", 0))

    def ack(self, command: Any, result: int) -> None:
        """Answer `command` (a COMMAND_LONG or COMMAND_INT) with `result`, as the vehicle would (IN_PROGRESS
        with progress 255: not known)."""
        progress = 255 if result == mavlink.MAV_RESULT_IN_PROGRESS else 0
        self.say(mavlink.MAVLink_command_ack_message(command.command, result, progress, 0, command.get_srcSystem(),
                                                     command.get_srcComponent()))

    def reply(self, msg: Any, result: int, text: tuple[int, str]) -> None:
        """What became of a go-to `msg`: its COMMAND_ACK first, as the vehicle would answer (a
        SET_POSITION_TARGET_GLOBAL_INT gets none), then (severity, words) of it."""
        if msg.get_type() != "SET_POSITION_TARGET_GLOBAL_INT":
            self.ack(msg, result)
        self.status(text)

    def status(self, text: tuple[int, str]) -> None:
        """(severity, words) as STATUSTEXT: a long text in chunks."""
        severity, words = text
        chunks = statustext_chunks(words)
        text_id = 0
        if len(chunks) > 1:
            with self._lock:
                self._texts = self._texts % 65535 + 1
                text_id = self._texts
        for seq, chunk in enumerate(chunks):
            self.say(mavlink.MAVLink_statustext_message(severity, chunk, text_id, seq))


def to_vehicle(conn: Any, msg: Any, signed: bool) -> None:
    """Forward a GCS frame to a vehicle: as it came, or, to a vehicle that wants signed frames, signed anew in
    the GCS's own name (its sysid and compid, so that the vehicle's answer still finds it). Only from the
    thread that owns `conn` (its sequence number and signing state)."""
    if not signed:
        conn.write(msg.get_msgbuf())
        return
    mav = conn.mav
    ours = mav.srcSystem, mav.srcComponent
    mav.srcSystem, mav.srcComponent = msg.get_srcSystem(), msg.get_srcComponent()
    try:
        data = msg.pack(mav)
    finally:
        mav.srcSystem, mav.srcComponent = ours
    mav.seq = (mav.seq + 1) % 256
    conn.write(data)


def for_service(conn: Any, msg: Any) -> bool:
    """Whether a vehicle's frame on `conn` is a reply to the service itself (its component), not to be
    forwarded to the stations."""
    return getattr(msg, "target_component", None) == SERVICE_COMPID and getattr(msg, "target_system", 0) in (
        0, conn.mav.srcSystem)


def is_goto(msg: Any) -> bool:
    """Whether a GCS frame is a go-to the service plans: MAV_CMD_DO_REPOSITION (COMMAND_INT or COMMAND_LONG)
    or SET_POSITION_TARGET_GLOBAL_INT."""
    kind = msg.get_type()
    return kind == "SET_POSITION_TARGET_GLOBAL_INT" or (
        kind in ("COMMAND_INT", "COMMAND_LONG") and msg.command == mavlink.MAV_CMD_DO_REPOSITION)


def goto_point(msg: Any) -> tuple[float, float]:
    """The (lat, lon) a go-to frame asks for (NaN where it gives none)."""
    kind = msg.get_type()
    if kind == "SET_POSITION_TARGET_GLOBAL_INT":
        return msg.lat_int / 1e7, msg.lon_int / 1e7
    return (msg.x / 1e7, msg.y / 1e7) if kind == "COMMAND_INT" else (msg.param5, msg.param6)


def goto_cell(mission: Mission, msg: Any) -> tuple[int, int] | str:
    """The map cell a go-to frame asks for, or why it is denied."""
    lat, lon = goto_point(msg)
    if not (math.isfinite(lat) and math.isfinite(lon)):
        return "go-to without a position"
    e, n, _ = geo_to_enu(mission.origin, GeoPoint(lat, lon, mission.origin.alt))
    res = mission.grid.resolution
    cell = (int(e // res), int(n // res))
    if not mission.grid.contains(*cell):
        return "go-to outside the planner's map"
    return cell
