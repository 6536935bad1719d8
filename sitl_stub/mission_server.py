"""The vehicle side of the MAVLink mission protocol, as ArduPilot answers it, but atomic.

Upload (libraries/GCS_MAVLink/MissionItemProtocol.cpp): MISSION_COUNT, then the vehicle
requests every item in order with MISSION_REQUEST (not _INT: queued_request_send), takes
MISSION_ITEM_INT exactly and legacy MISSION_ITEM converted as ArduPilot converts it
(float32 degrees times 1e7f, AP_Mission::convert_MISSION_ITEM_to_MISSION_ITEM_INT) with
its warning, re-requests after 1 s of silence, cancels 8 s after the last item, answers an
item out of order with INVALID_SEQUENCE (the transfer goes on), and ends with MISSION_ACK
and "Flight plan received". Unlike ArduPilot the new mission replaces the old one only
when it is complete and valid: until then the vehicle keeps the old one. Download:
MISSION_REQUEST_LIST, then MISSION_REQUEST_INT or legacy MISSION_REQUEST per item.
Item 0 is home (ArduPilot's convention): an uploaded item 0 is stored as given but
the vehicle's home answers for it. One uploader at a time; others get DENIED.
Geofence and rally transfers are answered as empty.

Example:
    >>> sent = []
    >>> server = MissionServer(send=lambda msg, peer: sent.append(msg), home=lambda: home_item(-35.0, 149.0, 584.0))
    >>> server.handle(mavlink.MAVLink_mission_count_message(1, 1, 2, 0), "gcs")
    True
    >>> sent[-1].get_type(), sent[-1].seq
    ('MISSION_REQUEST', 0)
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

CAPACITY = 2000  # items, home included; more gets MAV_MISSION_NO_SPACE
RETRY_S = 1.0  # MissionItemProtocol::update(): wp_recv_timeout_ms = 1000 (+ stream slowdown, 0 here)
UPLOAD_TIMEOUT_S = 8.0  # MissionItemProtocol.h upload_timeout_ms: cancelled 8 s after the last item
MISSION = mavlink.MAV_MISSION_TYPE_MISSION

NAV_COMMANDS = {mavlink.MAV_CMD_NAV_WAYPOINT, mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH}
SUPPORTED_COMMANDS = NAV_COMMANDS | {mavlink.MAV_CMD_DO_CHANGE_SPEED, mavlink.MAV_CMD_DO_SET_REVERSE}
GLOBAL_FRAMES = {
    mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT,
    mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT,
}
FRAMES = GLOBAL_FRAMES | {mavlink.MAV_FRAME_MISSION}


@dataclass(frozen=True)
class Item:
    """One stored mission item, in MISSION_ITEM_INT's terms (x, y: degrees * 1e7)."""

    seq: int
    frame: int
    command: int
    param1: float
    param2: float
    param3: float
    param4: float
    x: int
    y: int
    z: float
    autocontinue: int = 1

    @property
    def lat(self) -> float:
        return self.x / 1e7

    @property
    def lon(self) -> float:
        return self.y / 1e7


def home_item(lat: float, lon: float, alt: float) -> Item:
    """Mission item 0 for a home position."""
    return Item(0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0,
                round(lat * 1e7), round(lon * 1e7), alt)


@dataclass
class _Upload:
    peer: Any
    count: int
    items: dict[int, Item]
    asked_at: float
    received_at: float


class MissionServer:
    """Stores the mission and answers transfers; `send(msg, peer)` replies to one peer."""

    def __init__(self, send: Callable[[Any, Any], None], home: Callable[[], Item],
                 clock: Callable[[], float] = time.monotonic,
                 on_change: Callable[[list[Item]], None] | None = None,
                 text: Callable[[int, str], None] | None = None) -> None:
        self.send = send
        self.home = home
        self.clock = clock
        self.on_change = on_change or (lambda old: None)  # called with the items replaced
        self.text = text or (lambda severity, text: None)  # STATUSTEXT to every ground station
        self.items: list[Item] = []  # seq 1..n; seq 0 is always `home()`
        self.upload: _Upload | None = None
        self.current = lambda: 0
        self.max_items = lambda: CAPACITY  # AP_Mission::num_commands_max(): 0 until AP_Mission::init()
        self.can_clear = lambda: True  # AP_Mission::clear() refuses while the mission runs
        # MissionItemProtocol's once-per-upload warnings (reset when an upload starts).
        self.item_warning_sent = False
        self.request_warning_sent = False

    @property
    def count(self) -> int:
        """Items including home."""
        return len(self.items) + 1

    def item(self, seq: int) -> Item:
        return self.home() if seq == 0 else self.items[seq - 1]

    def _ack(self, peer: Any, result: int, mission_type: int = MISSION) -> None:
        self.send(mavlink.MAVLink_mission_ack_message(0, 0, result, mission_type), peer)

    def _request(self, seq: int) -> None:
        # ArduPilot asks with MISSION_REQUEST, not MISSION_REQUEST_INT (MissionItemProtocol::queued_request_send);
        # a GCS may answer either item message.
        assert self.upload is not None
        self.upload.asked_at = self.clock()
        self.send(mavlink.MAVLink_mission_request_message(0, 0, seq, MISSION), self.upload.peer)

    def handle(self, msg: Any, peer: Any) -> bool:
        """Answer a mission-protocol message from `peer`; False if it is not one."""
        kind = msg.get_type()
        handler = _HANDLERS.get(kind)
        if handler is None:
            return False
        handler(self, msg, peer)
        return True

    def tick(self) -> None:
        """MissionItemProtocol::update(): cancel UPLOAD_TIMEOUT_S after the last item, else re-request the
        expected item after RETRY_S of silence."""
        up = self.upload
        if up is None:
            return
        now = self.clock()
        if now - up.received_at > UPLOAD_TIMEOUT_S:
            self.upload = None
            # MissionItemProtocol_Waypoints::timeout()
            self.text(mavlink.MAV_SEVERITY_WARNING, "Mission upload timeout")
            self._ack(up.peer, mavlink.MAV_MISSION_OPERATION_CANCELLED)
            return
        if now - up.asked_at > RETRY_S:
            self._request(self._missing())

    def _missing(self) -> int:
        """The item ArduPilot expects next (request_i): it takes items strictly in order."""
        assert self.upload is not None
        return len(self.upload.items)

    def _count(self, msg: Any, peer: Any) -> None:
        mission_type = getattr(msg, "mission_type", MISSION)
        if mission_type != MISSION:
            result = mavlink.MAV_MISSION_ACCEPTED if msg.count == 0 else mavlink.MAV_MISSION_UNSUPPORTED
            self._ack(peer, result, mission_type)
            return
        if self.upload is not None and self.upload.peer != peer:
            self._ack(peer, mavlink.MAV_MISSION_DENIED)
            return
        if msg.count > self.max_items():
            self.upload = None
            self._ack(peer, mavlink.MAV_MISSION_NO_SPACE)
            # MissionItemProtocol::handle_mission_count
            self.text(mavlink.MAV_SEVERITY_WARNING, f"Only {self.max_items()} items are supported")
            return
        if msg.count <= 1:  # nothing but (at most) home: clear the mission
            self.upload = None
            self._commit([])
            self._ack(peer, mavlink.MAV_MISSION_ACCEPTED)
            return
        self.upload = _Upload(peer, msg.count, {}, self.clock(), self.clock())
        self.item_warning_sent = self.request_warning_sent = False  # init_send_requests()
        self._request(0)

    def _item(self, msg: Any, peer: Any) -> None:
        """GCS_MAVLINK::handle_mission_item, then MissionItemProtocol::handle_mission_item."""
        up = self.upload
        if getattr(msg, "mission_type", MISSION) != MISSION:
            return
        if msg.get_type() == "MISSION_ITEM" and not self.item_warning_sent:
            # MissionItemProtocol::send_mission_item_warning: once per upload, even with no upload going on.
            self.item_warning_sent = True
            self.text(mavlink.MAV_SEVERITY_WARNING, "got MISSION_ITEM; GCS should send MISSION_ITEM_INT")
        if up is None:
            self._ack(peer, mavlink.MAV_MISSION_ERROR)  # "!prot->receiving": also a late copy of the last item
            return
        if msg.seq != self._missing():
            # Not the requested item (a duplicate, one out of order): NAK'd, and the transfer goes on.
            self._ack(peer, mavlink.MAV_MISSION_INVALID_SEQUENCE)
            return
        if up.peer != peer:
            self._ack(peer, mavlink.MAV_MISSION_DENIED)
            return
        item, error = _parse_item(msg)
        if error is not None:
            self.upload = None  # an error ends the transaction (the stub keeps the old mission)
            self._ack(peer, error)
            return
        up.items[msg.seq] = item
        up.received_at = self.clock()
        if len(up.items) == up.count:
            self.upload = None
            old = self.items
            self.items = [up.items[s] for s in range(1, up.count)]
            self.text(mavlink.MAV_SEVERITY_INFO, "Flight plan received")  # MissionItemProtocol_Waypoints::complete
            self._ack(peer, mavlink.MAV_MISSION_ACCEPTED)
            self.on_change(old)
        else:
            self._request(self._missing())

    def _commit(self, items: list[Item]) -> None:
        old, self.items = self.items, items
        self.on_change(old)

    def _request_list(self, msg: Any, peer: Any) -> None:
        mission_type = getattr(msg, "mission_type", MISSION)
        if mission_type == MISSION and self.upload is not None:
            self._ack(peer, mavlink.MAV_MISSION_DENIED)  # no downloads while someone uploads
            return
        count = self.count if mission_type == MISSION else 0
        self.send(mavlink.MAVLink_mission_count_message(0, 0, count, mission_type), peer)

    def _request_item(self, msg: Any, peer: Any) -> None:
        mission_type = getattr(msg, "mission_type", MISSION)
        if mission_type != MISSION:
            self._ack(peer, mavlink.MAV_MISSION_INVALID_SEQUENCE, mission_type)
            return
        if self.upload is not None:
            self._ack(peer, mavlink.MAV_MISSION_DENIED)
            return
        if msg.seq != 0 and msg.seq >= self.count:
            # MissionItemProtocol_Waypoints::get_item: "educate the GCS on the actual size", then the error.
            self.send(mavlink.MAVLink_mission_count_message(0, 0, self.count, MISSION), peer)
            self._ack(peer, mavlink.MAV_MISSION_ERROR)
            return
        it = self.item(msg.seq)
        # get_item sets current = 1 when `cmd.id == get_current_nav_cmd().index`: ArduPilot compares the
        # command id with the index (so it is rarely 1); reproduced, since a GCS may rely on either.
        current = int(it.command == self.current())
        if msg.get_type() == "MISSION_REQUEST" and not self.request_warning_sent:
            self.request_warning_sent = True
            self.text(mavlink.MAV_SEVERITY_WARNING, "got MISSION_REQUEST; use MISSION_REQUEST_INT!")
        if msg.get_type() == "MISSION_REQUEST_INT":
            self.send(mavlink.MAVLink_mission_item_int_message(
                0, 0, it.seq, it.frame, it.command, current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x, it.y, it.z, MISSION), peer)
        else:
            self.send(mavlink.MAVLink_mission_item_message(
                0, 0, it.seq, it.frame, it.command, current, it.autocontinue,
                it.param1, it.param2, it.param3, it.param4, it.x / 1e7, it.y / 1e7, it.z, MISSION), peer)

    def _clear(self, msg: Any, peer: Any) -> None:
        mission_type = getattr(msg, "mission_type", MISSION)
        if mission_type == MISSION:
            if self.upload is not None or not self.can_clear():
                # handle_mission_clear_all: refused while receiving, and AP_Mission::clear() while running
                self._ack(peer, mavlink.MAV_MISSION_ERROR)
                return
            self._commit([])
        self._ack(peer, mavlink.MAV_MISSION_ACCEPTED, mission_type)

    def _ack_from_gcs(self, msg: Any, peer: Any) -> None:
        """A GCS's MISSION_ACK ends its download (or cancels its upload)."""
        if self.upload is not None and self.upload.peer == peer and msg.type != mavlink.MAV_MISSION_ACCEPTED:
            self.upload = None


def _parse_item(msg: Any) -> tuple[Item | None, int | None]:
    """The item a MISSION_ITEM(_INT) carries, or the MAV_MISSION_RESULT that rejects it."""
    if msg.frame not in FRAMES:
        return None, mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if msg.command not in SUPPORTED_COMMANDS:
        return None, mavlink.MAV_MISSION_UNSUPPORTED
    if msg.get_type() == "MISSION_ITEM":
        # AP_Mission::convert_MISSION_ITEM_to_MISSION_ITEM_INT: check_lat/check_lng on the float32, then
        # `packet.x * 1.0e7f` in float32, truncated into the int32 (so a float item loses what float32 loses).
        lat, lon = np.float32(msg.x), np.float32(msg.y)
        if not abs(lat) <= 90:
            return None, mavlink.MAV_MISSION_INVALID_PARAM5_X
        if not abs(lon) <= 180:
            return None, mavlink.MAV_MISSION_INVALID_PARAM6_Y
        x, y = int(lat * np.float32(1e7)), int(lon * np.float32(1e7))
    else:
        x, y = msg.x, msg.y
    needs_position = msg.command == mavlink.MAV_CMD_NAV_WAYPOINT
    if needs_position and msg.frame not in GLOBAL_FRAMES:
        return None, mavlink.MAV_MISSION_UNSUPPORTED_FRAME
    if needs_position and not -900_000_000 <= x <= 900_000_000:
        return None, mavlink.MAV_MISSION_INVALID_PARAM5_X
    if needs_position and not -1_800_000_000 <= y <= 1_800_000_000:
        return None, mavlink.MAV_MISSION_INVALID_PARAM6_Y
    if needs_position and not math.isfinite(msg.z):
        return None, mavlink.MAV_MISSION_INVALID_PARAM7
    # NaN in an unused param means "no change" in the spec; store it as 0.
    params = (p if math.isfinite(p) else 0.0 for p in (msg.param1, msg.param2, msg.param3, msg.param4))
    return Item(msg.seq, msg.frame, msg.command, *params, x, y, msg.z if math.isfinite(msg.z) else 0.0,
                msg.autocontinue), None


_HANDLERS: dict[str, Callable[[MissionServer, Any, Any], None]] = {
    "MISSION_COUNT": MissionServer._count,
    "MISSION_ITEM_INT": MissionServer._item,
    "MISSION_ITEM": MissionServer._item,
    "MISSION_REQUEST_LIST": MissionServer._request_list,
    "MISSION_REQUEST_INT": MissionServer._request_item,
    "MISSION_REQUEST": MissionServer._request_item,
    "MISSION_CLEAR_ALL": MissionServer._clear,
    "MISSION_ACK": MissionServer._ack_from_gcs,
}
