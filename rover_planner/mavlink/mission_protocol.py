"""The MAVLink mission protocol, ground-station side: upload, verify, download, clear, set current.

Per the MAVLink mission protocol: MISSION_COUNT, then answer each MISSION_REQUEST_INT
(or legacy MISSION_REQUEST) with MISSION_ITEM_INT (frame GLOBAL_RELATIVE_ALT_INT,
lat/lon * 1e7) until the vehicle's MISSION_ACK; resend the last message after 1.5 s of
silence, 5 times at most; re-send an item the vehicle asks for again; ignore stale
duplicates; stop on a NAK and name it by its MAV_MISSION_RESULT. The autopilot decides
the numbering, as QGroundControl does it: ArduPilot keeps home at item 0 and the route
from 1; PX4 and others take the route from 0. Exactly one item carries current = 1.

Example:
    >>> items = mission_items(GeoPoint(-35.36, 149.16, 584.0), [GeoPoint(-35.3601, 149.16)], ardupilot=True)
    >>> [(i.seq, i.current, i.frame) for i in items]
    [(0, 1, 0), (1, 0, 6)]
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import MissionTransferError, VehicleError
from rover_planner.mavlink.lockstep import link_clock, pause, recv
from rover_planner.mavlink.vehicle_commands import CommandRefused, Vehicle, command, set_mode
from rover_planner.mission.geo import GeoPoint
from rover_planner.mission.reversing import gear_changes

TIMEOUT_S = 1.5
RETRIES = 5  # for MISSION_COUNT and the final ACK, as the protocol recommends
# Once items flow, the vehicle drives the re-requests (ours gives up after 15 s, ArduPilot
# after a few seconds more): wait as long as it might still be trying.
ITEM_PATIENCE = 12
# What a vehicle that is still starting answers an upload with: asked again while patience lasts.
NOT_READY = (mavlink.MAV_MISSION_NO_SPACE, mavlink.MAV_MISSION_DENIED)



@dataclass(frozen=True)
class MissionItem:
    """One MISSION_ITEM_INT's content."""

    seq: int
    frame: int
    command: int
    current: int
    x: int  # latitude * 1e7
    y: int  # longitude * 1e7
    z: float
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    autocontinue: int = 1


@dataclass(frozen=True)
class TransferReport:
    """What an upload or download took."""

    items: int
    bytes: int
    retries: int
    seconds: float


def mission_items(home: GeoPoint, route: list[GeoPoint], ardupilot: bool = True, backing: list[bool] | None = None,
                  cusp_hold_s: float = 0.0) -> list[MissionItem]:
    """NAV_WAYPOINT items for `route` (alt relative to home), with ArduPilot's home item 0 first.

    `backing[i]` (a car's route: None for a vehicle that pivots): the leg to route[i] is driven backing up;
    a MAV_CMD_DO_SET_REVERSE (param1 1: reverse, 0: forward) then goes before each stretch in one gear, the
    first included, and the waypoint where the gear changes holds `cusp_hold_s` (param1), as
    mission/reversing.py says.
    """
    items: list[MissionItem] = []
    if ardupilot:
        items.append(MissionItem(0, mavlink.MAV_FRAME_GLOBAL, mavlink.MAV_CMD_NAV_WAYPOINT, 1,
                                 round(home.lat * 1e7), round(home.lon * 1e7), home.alt))
    commands, cusps = gear_changes(backing)
    for i, p in enumerate(route):
        if i in commands:
            items.append(MissionItem(len(items), mavlink.MAV_FRAME_MISSION, mavlink.MAV_CMD_DO_SET_REVERSE,
                                     int(not items), 0, 0, 0.0, float(commands[i])))
        items.append(MissionItem(len(items), mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, mavlink.MAV_CMD_NAV_WAYPOINT,
                                 int(not items), round(p.lat * 1e7), round(p.lon * 1e7), p.alt,
                                 cusp_hold_s if i in cusps else 0.0))
    return items


def nav_points(items: list[MissionItem], ardupilot: bool = True) -> list[int]:
    """For each item, the index into the route (0: the start, home's place, ArduPilot's item 0) of the
    waypoint the vehicle has reached once that item is done: its own for a NAV_WAYPOINT, the one before
    it for a do-command (run once that one is reached).

    Example:
        >>> home, a, b = GeoPoint(52.0, 4.0, 0.0), GeoPoint(52.0001, 4.0), GeoPoint(52.0, 4.0)
        >>> nav_points(mission_items(home, [a, b], backing=[False, True], cusp_hold_s=1.0))
        [0, 0, 1, 1, 2]
    """
    out, last = [], 0
    for i, item in enumerate(items):
        if item.command == mavlink.MAV_CMD_NAV_WAYPOINT and (i > 0 or not ardupilot):
            last += 1
        out.append(last)
    return out


def backed_into(items: list[MissionItem]) -> set[int]:
    """The NAV_WAYPOINT items a vehicle driving `items` backs into: those after a MAV_CMD_DO_SET_REVERSE 1 and
    before the next 0 (param1, as ModeAuto::do_set_reverse reads it).

    Example:
        >>> home, a, b = GeoPoint(52.0, 4.0, 0.0), GeoPoint(52.0001, 4.0), GeoPoint(52.0, 4.0)
        >>> backed_into(mission_items(home, [a, b], backing=[False, True], cusp_hold_s=1.0))
        {4}
    """
    out, reverse = set(), False
    for i, item in enumerate(items):
        if item.command == mavlink.MAV_CMD_DO_SET_REVERSE:
            reverse = int(item.param1) == 1
        elif reverse and item.command == mavlink.MAV_CMD_NAV_WAYPOINT:
            out.add(i)
    return out


def result_name(result: int) -> str:
    """MAV_MISSION_RESULT name of a MISSION_ACK type, e.g. 'MAV_MISSION_NO_SPACE'."""
    entry = mavlink.enums["MAV_MISSION_RESULT"].get(result)
    return entry.name if entry is not None else f"MAV_MISSION_RESULT {result}"


class MissionClient:
    """Mission transfers with one vehicle over a pymavlink connection."""

    def __init__(self, conn: Any, target_system: int, target_component: int = 1,
                 progress: Callable[[int, int], None] | None = None, mission_int: bool | None = None) -> None:
        self.conn = conn
        self.clock = link_clock(conn)
        self.target = (target_system, target_component)
        self.progress = progress or (lambda done, total: None)
        self._mission_int = mission_int

    @property
    def mission_int(self) -> bool:
        """Whether items go as MISSION_ITEM_INT even when the vehicle asks with the legacy MISSION_REQUEST (as
        ArduPilot does): yes if its AUTOPILOT_VERSION has MISSION_INT, as the protocol asks, so that positions
        stay exact to 1e-7 degrees (a float MISSION_ITEM loses up to a metre)."""
        if self._mission_int is not None:
            return self._mission_int
        watch = getattr(self.conn, "status_watch", None)
        return watch is None or watch.of(self.target[0]).mission_int

    def _recv(self, kinds: list[str], timeout: float, accept: Callable[[Any], bool] = lambda msg: True) -> Any:
        """The next message of `kinds` from the target vehicle that `accept` takes, within `timeout` seconds
        (of the link's clock), or None."""
        return recv(self.conn, kinds, timeout,
                    lambda m: (m.get_srcSystem(), m.get_srcComponent()) == self.target and accept(m))

    def _send_item(self, item: MissionItem, legacy: bool) -> int:
        ts, tc = self.target
        if legacy:
            msg = self.conn.mav.mission_item_encode(ts, tc, item.seq, item.frame, item.command, item.current,
                                                    item.autocontinue, item.param1, item.param2, item.param3,
                                                    item.param4, item.x / 1e7, item.y / 1e7, item.z, 0)
        else:
            msg = self.conn.mav.mission_item_int_encode(ts, tc, item.seq, item.frame, item.command, item.current,
                                                        item.autocontinue, item.param1, item.param2, item.param3,
                                                        item.param4, item.x, item.y, item.z, 0)
        self.conn.mav.send(msg)
        return len(msg.get_msgbuf())

    def upload(self, items: list[MissionItem], patience_s: float = 0.0) -> TransferReport:
        """Upload `items`; raises MissionTransferError on a NAK or when the vehicle goes silent
        (5 timeouts of 1.5 s in a row). The vehicle keeps its old mission in either case.
        `patience_s`: a vehicle that is not ready yet (ArduPilot answers NO_SPACE while its mission storage
        starts, DENIED while it is busy) is asked again every second for that long."""
        give_up = self.clock() + patience_s
        while True:
            try:
                return self._upload(items)
            except MissionTransferError as e:
                if e.result not in NOT_READY or self.clock() + 1.0 > give_up:
                    raise
            pause(self.conn, 1.0)

    def _upload(self, items: list[MissionItem]) -> TransferReport:
        t0 = self.clock()
        vehicle = self.target[0]
        retries = silent = 0
        highest = -1
        last: MissionItem | None = None  # what to resend on silence: the COUNT, or the last item
        legacy = False
        sent = self._count(len(items))
        while True:
            msg = self._recv(["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], TIMEOUT_S)
            if msg is None:
                silent += 1
                retries += 1
                if silent > (RETRIES if highest < 0 or highest == len(items) - 1 else ITEM_PATIENCE):
                    raise MissionTransferError(
                        f"vehicle {vehicle} stopped answering the upload: items 0-{highest} of {len(items)} were "
                        f"sent, the rest were not; the vehicle keeps its old mission")
                sent += self._count(len(items)) if last is None else self._send_item(last, legacy)
                continue
            if getattr(msg, "mission_type", 0) != 0:
                continue
            if msg.get_type() == "MISSION_ACK":
                if msg.type == mavlink.MAV_MISSION_ACCEPTED and highest == len(items) - 1:
                    return TransferReport(len(items), sent, retries, self.clock() - t0)
                if msg.type == mavlink.MAV_MISSION_ACCEPTED:
                    continue  # a stale ACK of an earlier transfer
                if msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                    continue  # ArduPilot's answer to a duplicate item (our resend crossed its request): it asks again
                if msg.type == mavlink.MAV_MISSION_ERROR and highest == len(items) - 1 and self._holds(items):
                    # ArduPilot's answer to the last item resent after its final ACK was lost: it has them all.
                    return TransferReport(len(items), sent, retries, self.clock() - t0)
                raise MissionTransferError(f"vehicle {vehicle} rejected the mission at item {max(highest, 0)} of "
                                           f"{len(items)}: {result_name(msg.type)}", msg.type)
            if not 0 <= msg.seq < len(items):
                continue
            silent = 0
            last, legacy = items[msg.seq], msg.get_type() == "MISSION_REQUEST" and not self.mission_int
            sent += self._send_item(last, legacy)
            if msg.seq > highest:
                highest = msg.seq
                self.progress(highest + 1, len(items))

    def _holds(self, items: list[MissionItem]) -> bool:
        """Whether the vehicle's mission is `items` (downloaded and compared)."""
        try:
            self.verify(items)
        except MissionTransferError:
            return False
        return True

    def verify(self, items: list[MissionItem]) -> None:
        """Download the mission back and compare it with `items` (positions to 1e-7 degrees)."""
        got = self.download()
        if len(got) != len(items):
            raise MissionTransferError(f"verify: the vehicle holds {len(got)} items, {len(items)} were uploaded")
        for want, have in zip(items, got, strict=True):
            if want.seq == 0 and want.frame == mavlink.MAV_FRAME_GLOBAL:
                continue  # ArduPilot's home: the vehicle answers with its own
            if (have.command, have.x, have.y) != (want.command, want.x, want.y):
                raise MissionTransferError(f"verify: item {want.seq} differs: command {have.command} at "
                                           f"{have.x / 1e7:.7f},{have.y / 1e7:.7f}, uploaded {want.command} at "
                                           f"{want.x / 1e7:.7f},{want.y / 1e7:.7f}")

    def _count(self, n: int) -> int:
        msg = self.conn.mav.mission_count_encode(self.target[0], self.target[1], n, 0)
        self.conn.mav.send(msg)
        return len(msg.get_msgbuf())

    def clear(self) -> None:
        """MISSION_CLEAR_ALL, until the vehicle acknowledges it."""
        for _ in range(RETRIES + 1):
            self.conn.mav.mission_clear_all_send(*self.target, 0)
            ack = self._recv(["MISSION_ACK"], TIMEOUT_S)
            if ack is not None and getattr(ack, "mission_type", 0) == 0:
                if ack.type != mavlink.MAV_MISSION_ACCEPTED:
                    raise MissionTransferError(f"vehicle {self.target[0]} refused to clear: {result_name(ack.type)}")
                return
        raise MissionTransferError(f"vehicle {self.target[0]} did not acknowledge MISSION_CLEAR_ALL")

    def set_current(self, seq: int, or_later: bool = False) -> None:
        """Make item `seq` the one the vehicle executes: MAV_CMD_DO_SET_MISSION_CURRENT, acknowledged (ArduPilot
        4.3+, the stub); a vehicle without it gets MISSION_SET_CURRENT until its MISSION_CURRENT shows the item.
        Needed before every start: ArduPilot keeps its current item across uploads, so a new mission would
        resume where the last one stood. `or_later` (MISSION_SET_CURRENT only): a later item counts too, so
        that a resend never drags a rover that is already driving the mission back along it."""
        vehicle = Vehicle(self.target[0], self.target[1], 0, 0)
        try:
            # Without param2's reset: ArduPilot's reset also resumes the mission at once, in any mode, and a
            # mission started before its EKF has an origin ends in an internal error ("flow_of_ctrl") that
            # refuses arming until a reboot (GCS_Common handle_command_do_set_mission_current, AR_WPNav).
            command(self.conn, vehicle, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, seq, 0)
            return
        except CommandRefused as e:
            if e.result != mavlink.MAV_RESULT_UNSUPPORTED:
                raise MissionTransferError(f"vehicle {self.target[0]} did not make item {seq} current: {e}") from None
        except VehicleError:
            pass  # no answer at all: an autopilot that ignores the command
        for _ in range(RETRIES + 1):
            self.conn.mav.mission_set_current_send(*self.target, seq)
            if self._recv(["MISSION_CURRENT"], TIMEOUT_S,
                          lambda m: m.seq == seq or (or_later and m.seq > seq)) is not None:
                return
        raise MissionTransferError(f"vehicle {self.target[0]} did not make item {seq} current")

    def start_over(self, leave_auto: bool, or_later: bool = False) -> None:
        """Make the mission just uploaded start from item 1 at the next AUTO. ArduPilot keeps its current item
        (and a completed mission's state) across uploads, and stays in AUTO at "Mission Complete", where AUTO
        again changes nothing: `leave_auto` (the vehicle is in AUTO and must start afresh) puts it in HOLD
        first, so that entering AUTO resumes at item 1 (AP_Mission::start_or_resume)."""
        if leave_auto:
            set_mode(self.conn, Vehicle(self.target[0], self.target[1], 0, 0), "HOLD")
        self.set_current(1, or_later)

    def download(self) -> list[MissionItem]:
        """The vehicle's mission, item by item; raises MissionTransferError when it goes silent."""
        ts, tc = self.target
        count = None
        for _ in range(RETRIES + 1):
            self.conn.mav.mission_request_list_send(ts, tc, 0)
            msg = self._recv(["MISSION_COUNT"], TIMEOUT_S)
            if msg is not None and getattr(msg, "mission_type", 0) == 0:
                count = msg.count
                break
        if count is None:
            raise MissionTransferError(f"vehicle {ts} did not answer MISSION_REQUEST_LIST")
        items: dict[int, MissionItem] = {}
        misses = 0
        while len(items) < count:
            seq = next(s for s in range(count) if s not in items)
            self.conn.mav.mission_request_int_send(ts, tc, seq, 0)
            msg = self._recv(["MISSION_ITEM_INT"], TIMEOUT_S)
            if msg is None:
                misses += 1
                if misses > RETRIES * max(1, count):
                    raise MissionTransferError(f"vehicle {ts} stopped answering the download at item {seq} of "
                                               f"{count}")
                continue
            if getattr(msg, "mission_type", 0) == 0 and 0 <= msg.seq < count:
                items[msg.seq] = MissionItem(msg.seq, msg.frame, msg.command, msg.current, msg.x, msg.y, msg.z,
                                             msg.param1, msg.param2, msg.param3, msg.param4, msg.autocontinue)
                self.progress(len(items), count)
        self.conn.mav.mission_ack_send(ts, tc, mavlink.MAV_MISSION_ACCEPTED, 0)
        return [items[s] for s in range(count)]
