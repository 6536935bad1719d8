"""The simulated rover: one loop in simulated time tying vehicle, world, link and services.

Physics runs at a fixed 50 Hz of simulated time. Free-running, the clock goes `speedup`
times faster than wall time (as fast as it can when the machine is slower), protocol
timeouts (mission retries, the GCS failsafe) count wall time as a ground station's do,
and what arrives over UDP, and when, is the only outside input. Lock-stepped
(`lockstep=True`, rover_planner/mavlink/lockstep.py), the clock advances only as far as
the controlling ground station grants, frames are handled at the start of a window, and
everything (latency, timeouts, the failsafe) counts simulated time: the same inputs give
the same drive on any machine.

A fleet (`run_vehicles`) is several Simulators on one clock in one world, each its own MAVLink system
on its own link (as ArduPilot SITL's `-I N` instances, each on its own port): every rover is an
obstacle of its footprint to the others' lidar, and a move that would bring two footprints into
contact is stopped, as one into a wall. Lock-stepped, the fleet's clock advances only as far as the
ground stations of all vehicles have granted (one each), and every grant is answered at the tick
where the window ended, so all of them see the same windows.
"""

from __future__ import annotations

import math
import select
import struct
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.mavlink.lockstep import LOOP_HZ, grant_ack, is_grant
from rover_planner.mission.geo import GeoPoint, enu_to_geo, geo_to_enu
from rover_planner.mission.schema import Mission
from sitl_stub.command_server import ACCEPTED, DENIED, FAILED, CommandServer
from sitl_stub.link import Link
from sitl_stub.mission_server import CAPACITY, NAV_COMMANDS, Item, MissionServer, home_item
from sitl_stub.param_server import ParamServer
from sitl_stub.params import Params
from sitl_stub.telemetry import Schedule
from sitl_stub.vehicle import Leg, VehicleState, bearing, course, leg_progress, step, wrap180
from sitl_stub.world import World, discs_in_view

MANUAL, HOLD, AUTO, RTL, GUIDED, INITIALISING = 0, 4, 10, 11, 15, 16
MODES = {MANUAL: "MANUAL", HOLD: "HOLD", AUTO: "AUTO", RTL: "RTL", GUIDED: "GUIDED"}
POSITION_MODES = {AUTO, RTL, GUIDED}  # Rover modes whose requires_position() is true
# AP_Mission's mission_state
STOPPED, RUNNING, COMPLETE = "stopped", "running", "complete"
BOOT_S = 2.0  # simulated seconds in INITIALISING (Rover's init_ardupilot)
READY_S = 5.0  # simulated seconds until the EKF has GPS, an origin and home
RATE_HZ = LOOP_HZ  # ArduPilot Rover's loop; lock-step grants count in its ticks
EKF_ALIGNING_FLAGS = 0xA7  # what ArduRover SITL's EKF_STATUS_REPORT says before it uses the GPS (seen, V4.7.0-dev)
EKF_READY_FLAGS = (mavlink.EKF_ATTITUDE | mavlink.EKF_VELOCITY_HORIZ | mavlink.EKF_VELOCITY_VERT
                   | mavlink.EKF_POS_HORIZ_REL | mavlink.EKF_POS_HORIZ_ABS | mavlink.EKF_POS_VERT_ABS
                   | mavlink.EKF_PRED_POS_HORIZ_REL | mavlink.EKF_PRED_POS_HORIZ_ABS)
LIDAR_SECTORS = 72  # 5 degrees each, as OBSTACLE_DISTANCE carries them
# One ray along each sector's centre line: the distance then belongs to the sector's own angle,
# so a planner that places the hit at that angle puts it in the right cell (a sector minimum
# over several rays would smear walls seen at grazing angles sideways by up to half a sector).
LIDAR_RAYS_PER_SECTOR = 1
LIDAR_MIN_CM = 10
MAX_SPEED_M_S = 50.0  # the stub's sanity bound on DO_CHANGE_SPEED / DO_REPOSITION speeds
FTP_NAK = 129
FTP_OPEN_FILE_RO = 4
FTP_ERR_UNKNOWN_COMMAND = 7
FTP_ERR_FILE_NOT_FOUND = 10


@dataclass(frozen=True)
class Requester:
    """Who asked: the UDP address, and the MAVLink system and component that sent it."""

    address: tuple[str, int]
    sysid: int
    compid: int


# What any system may send a vehicle with an allow-list: its presence, not a command.
PASSIVE = frozenset({"HEARTBEAT", "RADIO_STATUS"})


class Simulator:
    """An ArduPilot-Rover-like vehicle on `link`, driving in `mission.world`."""

    def __init__(self, mission: Mission, link: Link, *, sysid: int = 1, speedup: float = 1.0,
                 gcs_sysids: frozenset[int] | None = None, lockstep: bool = False, boot_s: float = BOOT_S,
                 ready_s: float = READY_S, frame: str | None = None, report_collisions: bool = False) -> None:
        self.boot_s = boot_s
        self.ready_s = max(ready_s, boot_s)  # the EKF cannot be ready before the autopilot has booted
        self.report_collisions = report_collisions
        self.link = link
        self.lockstep = lockstep
        self.tick = 0  # loop ticks run (lock-step grants count in them)
        # What timeouts count: the simulation's own time when lock-stepped, else the wall clock.
        self.clock = (lambda: self.t) if lockstep else time.monotonic
        if lockstep:
            link.lock_step(self.clock)
        self.gcs_sysids = gcs_sysids  # None: anyone may command; else only these (others still heard)
        self.ignored: dict[int, int] = {}  # sysid -> control messages ignored (not on the allow-list)
        self.gcs_heard: float | None = None  # `clock()` of SYSID_MYGCS's last HEARTBEAT
        self.gcs_failsafe = False
        self.sysid = sysid
        self.speedup = speedup
        self.world = World(mission.world.blocked, mission.world.resolution)
        # Load the compiled footprint and lidar kernels now, not at the first step: a vehicle that is
        # already talking must not fall silent for the moment that takes.
        self.world.collides(0.0, 0.0, 0.0)
        self.world.scan(0.0, 0.0, 0.0, 0.0, np.zeros(1))
        self.origin = mission.origin
        res = mission.grid.resolution
        self.vehicle = VehicleState((mission.start[0] + 0.5) * res, (mission.start[1] + 0.5) * res,
                                    mission.start_heading or 0.0)
        home = enu_to_geo(mission.origin, self.vehicle.x, self.vehicle.y)
        self.home = GeoPoint(home.lat, home.lon, mission.origin.alt)
        self.params = Params.for_mission(mission, sysid, frame)
        self.missions = MissionServer(self.reply, lambda: home_item(self.home.lat, self.home.lon, self.home.alt),
                                      clock=self.clock, on_change=self._mission_changed, text=self.statustext)
        self.missions.current = lambda: self.current
        self.missions.max_items = lambda: 0 if self.booting else CAPACITY
        self.missions.can_clear = lambda: self.mission_state != RUNNING
        self.param_server = ParamServer(self.params, self.reply)
        self.commands = CommandServer(self, self.reply)
        self.schedule = Schedule()
        lidar = np.arange(LIDAR_SECTORS) * (360.0 / LIDAR_SECTORS)
        half = 360.0 / LIDAR_SECTORS / 2
        offsets = (np.arange(LIDAR_RAYS_PER_SECTOR) + 0.5) / LIDAR_RAYS_PER_SECTOR * 2 * half - half
        self.lidar_angles = (lidar[:, None] + offsets[None, :]).ravel()
        self.t = 0.0
        self.mode = INITIALISING if boot_s > 0 else HOLD
        self.internal_error = False  # latched, as ArduPilot's AP_InternalError, until a reboot
        self.ready = self.ready_s <= 0  # EKF using GPS, origin and home set
        self.armed = False
        # AP_Mission's state: _nav_cmd.index (0 = none), whether that command is loaded, a copy of it (the
        # vehicle drives to the copy: a new upload changes it only when the command is restarted), the state.
        self.current = 0
        self.nav_loaded = False
        self.nav_item: Item | None = None
        self.mission_state = STOPPED
        self.waiting_to_start = False  # ModeAuto: entered, the mission starts on the next update
        self.reached_wp = False  # ModeAuto::previously_reached_wp
        self.leg_origin = (self.vehicle.x, self.vehicle.y)
        self.hold_until: float | None = None
        self.speed_override: float | None = None
        self.reversed = False  # AR_WPNav's _reversed: MAV_CMD_DO_SET_REVERSE in a mission
        self.do_loaded: int | None = None  # AP_Mission's _do_cmd loaded by set_current_cmd while not running
        self.guided: tuple[float, float] | None = None
        self.collisions = 0
        self.others: list[Simulator] = []  # the fleet's other rovers, in the same world (run_vehicles)
        self.touching: set[int] = set()  # sysids of the rovers this one is in contact with
        self.rover_collisions = 0  # contacts with another rover (each counted once, as it begins)
        self.rtl_done = False
        self.reached: list[int] = []
        self.requested: list[tuple[str, Requester]] = []  # REQUEST_MESSAGE answers, sent after the ACK
        self.stopped = False
        # Per-step caches: geodetic conversions and the lidar scan cost more than the physics.
        self._local_cache: dict[tuple[float, float], tuple[float, float]] = {}
        self._home_local = geo_to_enu(self.origin, self.home)[:2]
        self._geo_at: tuple[float, GeoPoint] | None = None
        self._scan_at: tuple[float, np.ndarray] | None = None
        self._ranges_at: tuple[float, int, list[int]] | None = None  # (t, max cm, OBSTACLE_DISTANCE's distances)
        # (mission, inputs, answer) of _stop_after, asked every step of a leg; the mission by identity: an
        # upload stores a new list
        self._stops: tuple[list[Item], tuple[Any, ...], float] | None = None

    # --- sending -------------------------------------------------------------------------

    def reply(self, msg: Any, to: Requester | None) -> None:
        """Send `msg` to one requester (addressed to its sysid/compid) or to everyone."""
        if to is not None:
            if hasattr(msg, "target_system"):
                msg.target_system, msg.target_component = to.sysid, to.compid
            self.link.send(msg, to.address)
        else:
            self.link.send(msg)

    @property
    def booting(self) -> bool:
        return self.mode == INITIALISING

    @property
    def mission_complete(self) -> bool:
        return self.mission_state == COMPLETE

    def statustext(self, severity: int, text: str) -> None:
        self.reply(mavlink.MAVLink_statustext_message(severity, text.encode()[:50]), None)

    # --- the loop ------------------------------------------------------------------------

    def run(self, duration: float | None = None) -> None:
        """Run until `stop()` or `duration` simulated seconds."""
        run_vehicles([self], duration)

    def _report_offenders(self) -> None:
        while self.link.new_offenders:
            host, port = self.link.new_offenders.pop(0)
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"unsigned frames from {host}:{port} refused")
        while self.link.limit.new_offenders:
            host, port = self.link.limit.new_offenders.pop(0)
            self.statustext(mavlink.MAV_SEVERITY_WARNING, f"flood from {host}:{port}: frames dropped")

    def _housekeeping(self) -> None:
        self._check_gcs_failsafe()
        self._report_offenders()

    def _check_gcs_failsafe(self) -> None:
        """ArduPilot Rover's GCS failsafe: no heartbeat from SYSID_MYGCS for FS_TIMEOUT (once one was heard)
        while armed, with FS_GCS_ENABLE set: FS_ACTION (RTL or Hold), unless FS_GCS_ENABLE is 2 and the
        rover is in AUTO. Counted in wall seconds (the GCS beats in wall time however fast the simulation),
        or in simulated seconds when lock-stepped."""
        if self.gcs_heard is None or not self.params["FS_GCS_ENABLE"]:
            return
        silent = self.clock() - self.gcs_heard > self.params["FS_TIMEOUT"]
        if silent and not self.gcs_failsafe and self.armed:
            self.gcs_failsafe = True
            self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Failsafe: GCS")
            keep_auto = self.params["FS_GCS_ENABLE"] == 2 and self.mode == AUTO
            action = int(self.params["FS_ACTION"])
            if not keep_auto and action in (1, 2):
                self.set_mode(RTL if action == 1 else HOLD)
        elif not silent and self.gcs_failsafe:
            self.gcs_failsafe = False  # the mode stays what the failsafe made it, as in ArduPilot
            self.statustext(mavlink.MAV_SEVERITY_INFO, "Failsafe cleared: GCS")

    def stop(self) -> None:
        self.stopped = True

    def _for_us(self, msg: Any) -> bool:
        return getattr(msg, "target_system", 0) in (0, self.sysid)

    def dispatch(self, msg: Any, address: tuple[str, int]) -> None:
        """Hand one received message to the service it belongs to."""
        if not self._for_us(msg):
            return  # for another vehicle
        who = Requester(address, msg.get_srcSystem(), msg.get_srcComponent())
        kind = msg.get_type()
        if kind == "HEARTBEAT" and msg.type == mavlink.MAV_TYPE_GCS and who.sysid == self.params["SYSID_MYGCS"]:
            self.gcs_heard = self.clock()
        if self.gcs_sysids is not None and who.sysid not in self.gcs_sysids and kind not in PASSIVE:
            if who.sysid not in self.ignored:
                self.statustext(mavlink.MAV_SEVERITY_WARNING, f"sysid {who.sysid} not allowed to command")
            self.ignored[who.sysid] = self.ignored.get(who.sysid, 0) + 1
            return
        if kind == "MISSION_SET_CURRENT":
            self.set_current(msg.seq)
        elif kind == "FILE_TRANSFER_PROTOCOL":
            self._refuse_ftp(msg, who)
        elif not (self.missions.handle(msg, who) or self.param_server.handle(msg, who)):
            self.commands.handle(msg, who)

    def step(self, dt: float) -> None:
        """Advance the simulation by `dt` seconds: drive, check collisions, send what is due."""
        self.t += dt
        self._boot()
        v = self.vehicle
        before = (v.x, v.y)
        self._drive(dt)
        hit = self._path_collides(before[0], before[1], v.x, v.y) if (v.x, v.y) != before else None
        if hit is not None:
            # The world stops the rover at the last free place: it never passes through an obstacle (or
            # another rover). It keeps its new heading (a disc turns freely where it stands), so steering can
            # take it off the wall, as a real rover scrapes off one; one that could not turn would stay pinned
            # for good. The autopilot has no idea it hit something (ArduPilot has no collision sensor): by
            # default it says nothing and keeps its mode; --report-collisions restores the stub's own report
            # and HOLD.
            v.x, v.y = before
            v.speed = 0.0
            if hit is self:
                self.collisions += 1
                if self.report_collisions:
                    self._set_mode(HOLD)
                    self.statustext(mavlink.MAV_SEVERITY_CRITICAL, f"collision at {v.x:.2f},{v.y:.2f}")
            elif hit.sysid not in self.touching:
                self.rover_collisions += 1
                if self.report_collisions:
                    self._set_mode(HOLD)
                    self.statustext(mavlink.MAV_SEVERITY_CRITICAL,
                                    f"collision at {v.x:.2f},{v.y:.2f} with vehicle {hit.sysid}")
        self.touching = {o.sysid for o in self.others if self._gap_m(o, v.x, v.y) <= 1e-9}
        for name, who in self.requested:
            self._stream(name, who)
        self.requested.clear()
        for name in self.schedule.due(self.t):
            self._stream(name)
        self.missions.tick()
        self.param_server.tick()

    def _boot(self) -> None:
        """INITIALISING for `boot_s`, then HOLD; at `ready_s` the EKF has GPS and home is set."""
        if self.booting and self.t >= self.boot_s:
            self._set_mode(HOLD)
        if not self.ready and self.t >= self.ready_s:
            self.ready = True
            # AP_NavEKF3_Control.cpp: the core announces its GPS aiding; then home is set and sent to all.
            self.statustext(mavlink.MAV_SEVERITY_INFO, "EKF3 IMU0 is using GPS")
            self._stream("GPS_RAW_INT")
            self._stream("HOME_POSITION")

    def _path_collides(self, x0: float, y0: float, x1: float, y1: float) -> Simulator | None:
        """What the footprint touches first on the step from (x0, y0) to (x1, y1): an obstacle (`self`), another
        rover it closes on (that one), or nothing (None); checked every quarter cell, so no speed lets the rover
        tunnel through a thin wall. A rover already in contact may move away."""
        radius = self.params["SIM_FOOTPRINT"]
        n = max(1, math.ceil(math.hypot(x1 - x0, y1 - y0) / (self.world.resolution / 4)))
        gaps = [self._gap_m(o, x0, y0) for o in self.others]
        for i in range(1, n + 1):
            x, y = x0 + (x1 - x0) * i / n, y0 + (y1 - y0) * i / n
            if self.world.collides(x, y, radius):
                return self
            for o, gap in zip(self.others, gaps, strict=True):
                now = self._gap_m(o, x, y)
                if now <= 0.0 and now < gap:
                    return o
        return None

    def _gap_m(self, other: Simulator, x: float, y: float) -> float:
        """Metres between this rover's footprint at (x, y) and `other`'s where it is (negative: overlapping)."""
        o = other.vehicle
        return math.hypot(o.x - x, o.y - y) - self.params["SIM_FOOTPRINT"] - other.params["SIM_FOOTPRINT"]

    # --- driving -------------------------------------------------------------------------

    def _local(self, item: Item) -> tuple[float, float]:
        """Metres east/north of the map corner of a mission item (the conversion kept per lat/lon, as it is
        asked for every step)."""
        key = (item.lat, item.lon)
        if key not in self._local_cache:
            e, n, _ = geo_to_enu(self.origin, GeoPoint(item.lat, item.lon, self.origin.alt))
            self._local_cache[key] = (e, n)
        return self._local_cache[key]

    def position(self) -> GeoPoint:
        """The rover's geodetic position now (computed once per step)."""
        if self._geo_at is None or self._geo_at[0] != self.t:
            self._geo_at = (self.t, enu_to_geo(self.origin, self.vehicle.x, self.vehicle.y))
        return self._geo_at[1]

    def _drive(self, dt: float) -> None:
        v = self.vehicle
        if not self.armed or self.mode in (HOLD, MANUAL):
            step(v, None, self.params, dt)
        elif self.mode == AUTO:
            self._auto(dt)
        elif self.mode == RTL:
            if self.rtl_done:
                step(v, None, self.params, dt)
            elif step(v, Leg(self.leg_origin, self._home_local), self.params, dt, self.speed_override):
                self.rtl_done = True  # ArduPilot's RTL stays in RTL, stopped at home
                self.statustext(mavlink.MAV_SEVERITY_INFO, "Reached destination")
        elif self.mode == GUIDED and self.guided is not None:
            if step(v, Leg(self.leg_origin, self.guided), self.params, dt, self.speed_override):
                self.leg_origin = self.guided
                self.guided = None
        else:
            step(v, None, self.params, dt)

    def _auto(self, dt: float) -> None:
        """ModeAuto::update(): start or resume the mission once there is an origin, watch for a changed
        mission, then AP_Mission::update() (verify the loaded command, advance) and drive."""
        v = self.vehicle
        if self.waiting_to_start:
            if self.ready:  # "don't start the mission until we have an origin"
                self.waiting_to_start = False
                self._resume()  # start_or_resume() with MIS_RESTART 0
            step(v, None, self.params, dt)
            return
        if self.mission_state != RUNNING or self.missions.count <= 1 or not self.nav_loaded:
            if self.mission_state == RUNNING and self.missions.count > 1 and not self._advance():
                self._complete()
            step(v, None, self.params, dt)  # SubMode::Stop
            return
        item = self.nav_item
        assert item is not None
        if self.hold_until is not None:
            step(v, None, self.params, dt)
            if self.t >= self.hold_until:
                self.hold_until = None
                self._verified()
            return
        target = self._home_local if item.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH else self._target(item)
        leg = Leg(self.leg_origin, target, self._stop_after(self.current, target))
        if not step(v, leg, self.params, dt, self.speed_override, self.reversed):
            return
        self.leg_origin = target
        if item.command == mavlink.MAV_CMD_NAV_WAYPOINT and not self.reached_wp:
            # ModeAuto::verify_nav_wp: the first time the waypoint is reached
            self.reached_wp = True
            hold = int(item.param1) if item.param1 > 0 else 0  # p1 is stored as a uint16 of seconds
            if hold:
                self.statustext(mavlink.MAV_SEVERITY_INFO, f"Reached waypoint #{item.seq}. Loiter for {hold} seconds")
                self.hold_until = self.t + hold
                return
            self.statustext(mavlink.MAV_SEVERITY_INFO, f"Reached waypoint #{item.seq}")
        self._verified()

    def _verified(self) -> None:
        """The loaded navigation command is done (verify_command_callback): report it, advance or complete."""
        self.reached.append(self.current)
        self.reply(mavlink.MAVLink_mission_item_reached_message(self.current), None)
        self.nav_loaded = False
        if not self._advance():
            self._complete()

    def _target(self, item: Item) -> tuple[float, float]:
        """Where a (copied) navigation command goes, in metres: from the copy, not from storage."""
        return self._local(item)

    def _stop_after(self, seq: int, target: tuple[float, float]) -> float:
        """How far past `target` along the mission the rover stops next: 0 where it arrives stopped (the last
        item, a hold, or (skid steering) a turn sharp enough to pivot), inf where that is further than braking
        needs."""
        inputs = (seq, target, self.leg_origin, self.params.skid_steering, self.params["WP_PIVOT_ANGLE"])
        if self._stops is None or self._stops[0] is not self.missions.items or self._stops[1] != inputs:
            self._stops = (self.missions.items, inputs, self._stop_after_now(seq, target))
        return self._stops[2]

    def _stop_after_now(self, seq: int, target: tuple[float, float]) -> float:
        reach = self.params["WP_SPEED"] ** 2 / self.params["ATC_ACCEL_MAX"] + 1.0  # more than braking takes
        origin, room = self.leg_origin, 0.0
        while True:
            nxt = next((s for s in range(seq + 1, self.missions.count)
                        if self.missions.item(s).command in NAV_COMMANDS), None)
            if self._stops_there(seq, origin, target, nxt):
                return room
            assert nxt is not None
            after = self._local(self.missions.item(nxt))
            room += math.dist(target, after)
            if room > reach:
                return math.inf
            seq, origin, target = nxt, target, after

    def _stops_there(self, seq: int, origin: tuple[float, float], target: tuple[float, float],
                     nxt: int | None) -> bool:
        """Whether item `seq`, reached by the leg `origin` -> `target`, is where the rover stops; `nxt` the next
        navigation command's index."""
        item = self.missions.item(seq)
        if item.command == mavlink.MAV_CMD_NAV_WAYPOINT and int(item.param1) > 0:
            return True  # a hold time: ModeAuto::do_nav_wp's always_stop_at_destination
        if nxt is None or self.missions.item(nxt).command != mavlink.MAV_CMD_NAV_WAYPOINT:
            return True
        if not self.params.skid_steering:
            return False  # an Ackermann rover cannot pivot: it drives through the corner
        nx, ny = self._local(self.missions.item(nxt))
        turn = wrap180(bearing(nx - target[0], ny - target[1]) - bearing(target[0] - origin[0], target[1] - origin[1]))
        return abs(turn) > self.params["WP_PIVOT_ANGLE"]

    # --- AP_Mission, as far as the stub's commands go -----------------------------------------

    def _reset(self) -> None:
        """AP_Mission::reset(): back to before the first command (the state stays)."""
        self.current = 0
        self.nav_loaded = False
        self.nav_item = None
        self.hold_until = None
        self.do_loaded = None

    def _start(self) -> None:
        """AP_Mission::start(): running, from the first command."""
        self.mission_state = RUNNING
        self._reset()
        if not self._advance():
            self._complete()

    def _resume(self) -> None:
        """AP_Mission::resume(): a complete mission starts again; a stopped one goes on at its current command,
        re-read from storage (the item now at that index: the old index into a new mission)."""
        if self.mission_state == COMPLETE:
            self._start()
            return
        if self.mission_state == STOPPED:
            self.mission_state = RUNNING
            if self.current == 0:
                self._start()
                return
        if not 1 <= self.current < self.missions.count:
            self._start()  # "illogical to ever resume flying to a command that has been excluded"
            return
        self.nav_item = self.missions.item(self.current)
        if self.do_loaded is not None:
            self._set_current_cmd(self.do_loaded)  # "restart the active do command, which will also load the nav"
        elif self.nav_loaded:
            self._set_current_cmd(self.current)
        self._send_mission_current(None)

    def _advance(self, start: int = 0) -> bool:
        """AP_Mission::advance_current_nav_cmd(): start the do-commands on the way and the next navigation
        command from `start` (default: after the current one); False at the end of the mission."""
        index = start or (1 if self.current == 0 else self.current + 1)
        self.do_loaded = None
        while index < self.missions.count:
            item = self.missions.item(index)
            self.statustext(mavlink.MAV_SEVERITY_INFO, f"Mission: {index} {_TYPE.get(item.command, 'Unknown')}")
            if item.command in NAV_COMMANDS:
                self.current, self.nav_item, self.nav_loaded = index, item, True
                self.reached_wp = False
                self.hold_until = None
                if item.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                    self.rtl_done = False
                self._send_mission_current(None)
                return True
            if item.command == mavlink.MAV_CMD_DO_CHANGE_SPEED and item.param2 > 0:
                self.speed_override = item.param2
            if item.command == mavlink.MAV_CMD_DO_SET_REVERSE:
                self.reversed = int(item.param1) == 1  # ModeAuto::do_set_reverse: cmd.p1 == 1
            # A do-command verifies at once (ModeAuto::verify_command) and is reported like any other.
            self.reply(mavlink.MAVLink_mission_item_reached_message(index), None)
            index += 1
        return False

    def _complete(self) -> None:
        """AP_Mission::complete() and ModeAuto::exit_mission(): the rover stops and STAYS IN AUTO (MIS_DONE_BEHAVE
        0); the current index stays at the last command, so AUTO selected again while in AUTO does nothing."""
        self.mission_state = COMPLETE
        self.nav_loaded = False
        self.statustext(mavlink.MAV_SEVERITY_NOTICE, "Mission Complete")
        self._send_mission_current(None)

    def _set_current_cmd(self, index: int) -> bool:
        """AP_Mission::set_current_cmd(index)."""
        if index >= self.missions.count or self.missions.count == 1:
            return False
        self.nav_loaded = False
        self.hold_until = None
        if index == 0:
            index = 1  # "the user wants to completely restart the mission"
        if self.mission_state != RUNNING:
            # Stopped or complete: point at the next navigation command and stop, so a resume begins there.
            nav = next((s for s in range(index, self.missions.count)
                        if self.missions.item(s).command in NAV_COMMANDS), None)
            if nav is None:
                self.current = 0
                return False
            # The first do-command on the way is loaded, not run: resume() restarts from it.
            self.do_loaded = index if index < nav else None
            self.current, self.nav_item, self.nav_loaded = nav, self.missions.item(nav), True
            self.reached_wp = False
            self.mission_state = STOPPED
            return True
        self.leg_origin = (self.vehicle.x, self.vehicle.y)
        if not self._advance(index):
            self._complete()
            return False
        return True

    def _mission_changed(self, old: list[Item]) -> None:
        """A new mission is stored. AP_Mission keeps its current index and state (truncate/replace touch
        neither); only a RUNNING mission in AUTO notices, through AP_Mission_ChangeDetector (the next few
        navigation commands from the current one changed), and restarts the current index of the new mission
        (ModeAuto::update, AP_Mission::restart_current_nav_cmd)."""
        running = self.mode == AUTO and not self.waiting_to_start and self.mission_state == RUNNING
        if running and _upcoming(old, self.current) != _upcoming(self.missions.items, self.current):
            if 1 <= self.current < self.missions.count and self._set_current_cmd(self.current):
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Auto mission changed, restarted command")
            else:
                self.statustext(mavlink.MAV_SEVERITY_CRITICAL, "Auto mission changed but failed to restart command")
        self._send_mission_current(None)

    # --- the controller the command server drives ------------------------------------------

    def _set_mode(self, mode: int) -> None:
        if mode != self.mode:
            if self.mode == AUTO and self.mission_state == RUNNING:
                self.mission_state = STOPPED  # ModeAuto::_exit()
            self.mode = mode
            self.leg_origin = (self.vehicle.x, self.vehicle.y)
            self.speed_override = None  # as ArduPilot: entering a mode starts from WP_SPEED
            # Mode::enter()'s init_reversed_flag(): forward on entering an autopilot mode, but for AUTO resuming a
            # stopped mission (ModeAuto's override: `if (!mission.is_resume())`); HOLD and MANUAL keep the gear.
            resuming = mode == AUTO and self.mission_state == STOPPED and self.current > 0
            if mode in (AUTO, GUIDED, RTL) and not resuming:
                self.reversed = False
            if mode != GUIDED:
                self.guided = None
            if mode == AUTO:
                self.waiting_to_start = True  # ModeAuto::_enter()
            self._stream("HEARTBEAT")

    def set_mode(self, mode: int) -> bool:
        """Rover::set_mode(): the same mode is a success that changes nothing; entering can fail."""
        if mode not in MODES:
            return False
        if mode == self.mode:
            return True  # "don't switch modes if we are already in the correct mode"
        failed = self.booting  # INITIALISING: the stub refuses every change until the boot is over
        if not failed and mode in POSITION_MODES and self.armed and not self.ready:
            failed = True  # Mode::enter(): armed, requires_position() and no position estimate
        if not failed and mode == AUTO and self.missions.count <= 1:
            self.statustext(mavlink.MAV_SEVERITY_NOTICE, "No Mission. Can't set AUTO.")  # ModeAuto::_enter
            failed = True
        if failed:
            self.statustext(mavlink.MAV_SEVERITY_WARNING, "Flight mode change failed")
            return False
        if mode == RTL:
            self.rtl_done = False
        self._set_mode(mode)
        return True

    def arm(self, armed: bool, force: bool) -> tuple[int, str]:
        """GCS_MAVLINK::handle_command_component_arm_disarm and AP_Arming_Rover: the same state is ACCEPTED;
        a refusal is FAILED with check_failed()'s "PreArm: " text."""
        if armed == self.armed:
            return ACCEPTED, ""
        if armed and not force:
            if self.internal_error:
                return FAILED, "Arm: Internal errors 0x100000 l:239 flow_of_ctrl"  # AP_Arming::system_checks
            if self.booting:
                return FAILED, "PreArm: Mode not armable"  # AP_Arming_Rover::mode_checks
            if not self.ready:
                return FAILED, "PreArm: Need Position Estimate"  # AP_Arming_Rover::gps_checks
            if self.world.collides(self.vehicle.x, self.vehicle.y, self.params["SIM_FOOTPRINT"]):
                return FAILED, "Arm: vehicle is touching an obstacle"  # the stub's own check
        self.armed = armed
        if armed:
            self.statustext(mavlink.MAV_SEVERITY_INFO, "Throttle armed")
        else:
            if self.mode != AUTO:
                self._reset()  # AP_Arming_Rover::disarm: "reset the mission on disarm if we are not in auto"
            self.statustext(mavlink.MAV_SEVERITY_INFO, "Throttle disarmed")
        self._stream("HEARTBEAT")
        return ACCEPTED, ""

    def mission_start(self, first: int, last: int = 0) -> int:
        """GCS_MAVLINK_Rover MAV_CMD_MISSION_START: first/last items unsupported, else set_mode(AUTO) (which
        is a no-op in AUTO: it neither restarts nor resumes)."""
        if first != 0 or last != 0:
            return DENIED
        return ACCEPTED if self.set_mode(AUTO) else FAILED

    def set_current(self, seq: int) -> bool:
        """MISSION_SET_CURRENT (GCS_MAVLINK::handle_mission_set_current): no answer on failure."""
        ok = self._set_current_cmd(seq)
        if ok:
            # "Some GCSs use the fact we return exactly the same mission sequence number": seq, not current.
            self.reply(self._mission_current(seq), None)
        return ok

    def do_set_mission_current(self, seq: int, reset: bool) -> int:
        """GCS_MAVLINK::handle_command_do_set_mission_current: param2 = 1 resets the mission and resumes it."""
        if not 0 <= seq < self.missions.count:
            return DENIED  # !is_valid_index
        if reset:
            self._reset()
            if not self.ready:
                # reset_and_restart resumes the mission at once, in any mode: AR_WPNav::set_desired_location
                # cannot place it without an EKF origin, and ArduPilot latches INTERNAL_ERROR(flow_of_control)
                # (AR_WPNav.cpp:239), after which every arming check fails until it reboots.
                self.internal_error = True
        if not self._set_current_cmd(seq):
            return FAILED
        if reset:
            self._resume()
        self._send_mission_current(None)
        return ACCEPTED

    def change_speed(self, speed: float, speed_type: float = 1.0) -> bool:
        if speed_type not in (0.0, 1.0):  # airspeed or ground speed; climb/descent rates mean nothing here
            return False
        if speed == -1:
            return True  # "no change"
        if not 0 < speed <= MAX_SPEED_M_S:
            return False
        self.speed_override = speed
        return True

    def reposition(self, lat: float, lon: float, speed: float = -1.0, change_mode: bool = True) -> bool:
        """DO_REPOSITION as ArduPilot Rover takes it: a go-to in GUIDED (switching only when asked)."""
        if (lat, lon) == (0.0, 0.0) or not (-90 <= lat <= 90 and -180 <= lon <= 180):
            return False
        if self.mode != GUIDED and not change_mode:
            return False
        e, n, _ = geo_to_enu(self.origin, GeoPoint(lat, lon, self.origin.alt))
        self._set_mode(GUIDED)
        self.guided = (e, n)
        self.leg_origin = (self.vehicle.x, self.vehicle.y)
        if 0 < speed <= MAX_SPEED_M_S:
            self.speed_override = speed
        return True

    def send_message(self, message_id: int, peer: Requester) -> bool:
        name = mavlink.mavlink_map.get(message_id)
        if name is None:
            return False
        kind = name.msgname
        if kind != "AUTOPILOT_VERSION" and kind not in self.schedule.interval:
            return False
        self.requested.append((kind, peer))  # as ArduPilot: the COMMAND_ACK first, the message after
        return True

    def set_interval(self, message_id: int, interval_us: float) -> bool:
        if message_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT and interval_us != 0:
            return False  # the heartbeat is what keeps every link alive
        return self.schedule.set_interval(message_id, interval_us)

    # --- telemetry -------------------------------------------------------------------------

    def _mission_current(self, seq: int | None = None) -> Any:
        """GCS_MAVLINK::send_mission_current: the current nav index, the items without home, mission_state
        from AP_Mission's state (there is no PAUSED), mission_mode 1 in AUTO."""
        if self.missions.count <= 1:
            state = mavlink.MISSION_STATE_NO_MISSION
        else:
            state = {STOPPED: mavlink.MISSION_STATE_NOT_STARTED, RUNNING: mavlink.MISSION_STATE_ACTIVE,
                     COMPLETE: mavlink.MISSION_STATE_COMPLETE}[self.mission_state]
        return mavlink.MAVLink_mission_current_message(self.current if seq is None else seq,
                                                       self.missions.count - 1, state, int(self.mode == AUTO))

    def _send_mission_current(self, to: Requester | None) -> None:
        self.reply(self._mission_current(), to)

    def _autopilot_version(self) -> Any:
        # What the stub really does: MISSION_ITEM_INT and MISSION_ITEM, COMMAND_INT, MAVLink 2.
        capabilities = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
                        | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2)
        version = (4 << 24) | (7 << 16) | (0 << 8) | mavlink.FIRMWARE_VERSION_TYPE_DEV  # V4.7.0-dev
        return mavlink.MAVLink_autopilot_version_message(capabilities, version, 0, 0, 0, [0] * 8, [0] * 8,
                                                         [0] * 8, 0, 0, self.sysid, [0] * 18)

    def _stream(self, name: str, to: Requester | None = None) -> None:
        msg = self._build(name)
        if msg is not None:
            self.reply(msg, to)

    def _build(self, name: str) -> Any:
        v, ms, usec = self.vehicle, int(self.t * 1000), int(self.t * 1e6)
        here = self.position()
        lat, lon = round(here.lat * 1e7), round(here.lon * 1e7)
        alt_mm = round(self.origin.alt * 1000)
        yaw = math.radians(wrap180(v.heading))
        vn, ve = v.speed * math.cos(math.radians(course(v))), v.speed * math.sin(math.radians(course(v)))
        if name == "HEARTBEAT":
            base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0)
            # GCS_MAVLINK_Rover::vehicle_system_status: by mode, not by arming
            status = (mavlink.MAV_STATE_CALIBRATING if self.booting else
                      mavlink.MAV_STATE_STANDBY if self.mode == HOLD else mavlink.MAV_STATE_ACTIVE)
            return mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                                     base, self.mode, status, 3)
        if not self.ready and name in ("LOCAL_POSITION_NED", "NAV_CONTROLLER_OUTPUT", "HOME_POSITION"):
            return None  # no EKF origin and no home yet: ArduPilot sends none of these
        if self.booting and name == "SYS_STATUS":
            return None  # "if (!gcs().vehicle_initialised()) return;"
        if not self.ready and name in ("GPS_RAW_INT", "GLOBAL_POSITION_INT"):
            lat = lon = 0  # no fix, no position estimate
        if name == "SYS_STATUS":
            # GEOFENCE reported healthy: MAVProxy reads a missing bit as a fence breach.
            sensors = (mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
                       | mavlink.MAV_SYS_STATUS_GEOFENCE)
            return mavlink.MAVLink_sys_status_message(sensors, sensors, sensors, 100, 12600, -1, 100, 0, 0, 0, 0, 0, 0)
        if name == "GPS_RAW_INT":
            fix = mavlink.GPS_FIX_TYPE_3D_FIX if self.ready else mavlink.GPS_FIX_TYPE_NO_GPS
            return mavlink.MAVLink_gps_raw_int_message(usec, fix, lat, lon, alt_mm, 100, 100, round(v.speed * 100),
                                                       round(v.heading * 100) % 36000, 12)
        if name == "GLOBAL_POSITION_INT":
            return mavlink.MAVLink_global_position_int_message(ms, lat, lon, alt_mm, 0, round(vn * 100),
                                                               round(ve * 100), 0, round(v.heading * 100) % 36000)
        if name == "LOCAL_POSITION_NED":
            he, hn = self._home_local
            return mavlink.MAVLink_local_position_ned_message(ms, v.y - hn, v.x - he, 0.0, vn, ve, 0.0)
        if name == "ATTITUDE":
            return mavlink.MAVLink_attitude_message(ms, 0.0, 0.0, yaw, 0.0, 0.0, math.radians(v.turn_rate))
        if name == "VFR_HUD":
            throttle = round(100 * v.speed / max(self.params["WP_SPEED"], 0.01))
            return mavlink.MAVLink_vfr_hud_message(v.speed, v.speed, round(v.heading) % 360, min(throttle, 100),
                                                   self.origin.alt, 0.0)
        if name == "NAV_CONTROLLER_OUTPUT":
            return self._nav_output()
        if name == "MISSION_CURRENT":
            return self._mission_current()
        if name == "SYSTEM_TIME":
            return mavlink.MAVLink_system_time_message(0, ms)  # no GPS time: the epoch is unknown
        if name == "HOME_POSITION":
            # Local x/y/z are relative to the local origin, which LOCAL_POSITION_NED puts at home.
            return mavlink.MAVLink_home_position_message(round(self.home.lat * 1e7), round(self.home.lon * 1e7),
                                                         alt_mm, 0.0, 0.0, 0.0, [1, 0, 0, 0], 0, 0, 0, usec)
        if name in ("OBSTACLE_DISTANCE", "DISTANCE_SENSOR"):
            return self._lidar(name, usec)
        if name == "AUTOPILOT_VERSION":
            return self._autopilot_version()
        if name == "EKF_STATUS_REPORT":
            # What ArduPilot's EKF3 reports while it aligns (0xa7: attitude, velocities, vertical position, and
            # constant-position mode) and once it uses the GPS (horizontal position absolute and relative).
            flags = EKF_READY_FLAGS if self.ready else EKF_ALIGNING_FLAGS
            return mavlink.MAVLink_ekf_status_report_message(flags, 0.01, 0.01, 0.01, 0.01, 0.0, 0.0)
        return None

    def _nav_target(self) -> tuple[float, float] | None:
        """Where the rover is being driven now, in this mode."""
        if self.mode == RTL:
            return self._home_local
        if self.mode == GUIDED:
            return self.guided
        if self.mode == AUTO and self.mission_state == RUNNING and self.nav_loaded and self.nav_item is not None:
            item = self.nav_item
            if item.command == mavlink.MAV_CMD_NAV_WAYPOINT:
                return self._target(item)
            if item.command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
                return self._home_local
        return None

    def _nav_output(self) -> Any:
        target = self._nav_target() if self.armed else None
        if target is None:
            return None
        v = self.vehicle
        tx, ty = target
        _, _, xtrack = leg_progress(v, Leg(self.leg_origin, (tx, ty)))
        target = round(bearing(tx - v.x, ty - v.y))
        return mavlink.MAVLink_nav_controller_output_message(0.0, 0.0, round(v.heading) % 360, target,
                                                             round(math.hypot(tx - v.x, ty - v.y)), 0.0, 0.0, xtrack)

    def lidar_scan(self) -> np.ndarray:
        """Per 5-degree sector, clockwise from the rover's nose: metres to the nearest obstacle (inf: none)."""
        if self._scan_at is None or self._scan_at[0] != self.t:
            v = self.vehicle
            d = self.world.scan(v.x, v.y, v.heading, self.params["SIM_LIDAR_RANGE"], self.lidar_angles)
            if self.others:
                discs = np.array([(o.vehicle.x, o.vehicle.y, o.params["SIM_FOOTPRINT"]) for o in self.others])
                d = np.minimum(d, discs_in_view(v.x, v.y, v.heading, self.params["SIM_LIDAR_RANGE"],
                                                self.lidar_angles, discs))
            self._scan_at = (self.t, d.reshape(LIDAR_SECTORS, LIDAR_RAYS_PER_SECTOR).min(axis=1))
        return self._scan_at[1]

    def _lidar(self, name: str, usec: int) -> Any:
        max_cm = round(self.params["SIM_LIDAR_RANGE"] * 100)
        if self._ranges_at is None or self._ranges_at[:2] != (self.t, max_cm):  # both messages of a scan share it
            sectors = self.lidar_scan()
            # OBSTACLE_DISTANCE: max_distance + 1 means "nothing in range"; UINT16_MAX "no reading".
            cm = np.where(np.isfinite(sectors), np.clip(np.round(sectors * 100), LIDAR_MIN_CM, max_cm), max_cm + 1)
            self._ranges_at = (self.t, max_cm, cm.astype(np.int64).tolist())
        cm_list = self._ranges_at[2]
        if name == "DISTANCE_SENSOR":
            return mavlink.MAVLink_distance_sensor_message(usec // 1000, LIDAR_MIN_CM, max_cm, cm_list[0],
                                                           mavlink.MAV_DISTANCE_SENSOR_LASER, 0,
                                                           mavlink.MAV_SENSOR_ROTATION_NONE, 0)
        return mavlink.MAVLink_obstacle_distance_message(
            usec, mavlink.MAV_DISTANCE_SENSOR_LASER, cm_list, 360 // LIDAR_SECTORS, LIDAR_MIN_CM,
            max_cm, 360.0 / LIDAR_SECTORS, 0.0, mavlink.MAV_FRAME_BODY_FRD)

    def _refuse_ftp(self, msg: Any, who: Requester) -> None:
        """MAVFTP: NAK at once, so ground stations fall back to the parameter protocol."""
        payload = bytes(msg.payload)
        seq, session, opcode = struct.unpack_from("<HBB", payload)
        error = FTP_ERR_FILE_NOT_FOUND if opcode == FTP_OPEN_FILE_RO else FTP_ERR_UNKNOWN_COMMAND
        reply = struct.pack("<HBBBBBBI", (seq + 1) % 65536, session, FTP_NAK, 1, opcode, 0, 0, 0) + bytes([error])
        self.reply(mavlink.MAVLink_file_transfer_protocol_message(0, who.sysid, who.compid,
                                                                  list(reply.ljust(251, b"\0"))), who)


def run_vehicles(sims: list[Simulator], duration: float | None = None) -> None:
    """Run the vehicles of one world on one clock until any is stopped (`stop()`) or `duration` simulated
    seconds: free-running at the first one's speed-up, or lock-stepped (all or none are)."""
    if sims[0].lockstep:
        _run_lockstep(sims, duration)
    else:
        _run_free(sims, duration)


def _running(sims: list[Simulator], duration: float | None) -> bool:
    return not any(s.stopped for s in sims) and (duration is None or sims[0].t < duration)


def _run_free(sims: list[Simulator], duration: float | None) -> None:
    dt = 1.0 / RATE_HZ
    speedup = sims[0].speedup
    wall0 = time.monotonic()
    while _running(sims, duration):
        due = wall0 + (sims[0].t + dt) / speedup if math.isfinite(speedup) else 0.0
        for s in sims:
            s.link.flush()
        select.select([s.link.sock for s in sims], [], [], min(max(due - time.monotonic(), 0.0), 0.05))
        for s in sims:
            for msg, address in s.link.poll():
                s.dispatch(msg, address)
            s._housekeeping()
        if time.monotonic() >= due:
            for s in sims:
                s.step(dt)


def _run_lockstep(sims: list[Simulator], duration: float | None) -> None:
    """Windows of simulated time as the ground stations grant them (each vehicle's own; the window ends at
    the least granted tick): what reached a vehicle before its grant is handled at the window's first tick
    (what came after it waits for the next window); a window that handled anything ends after that tick, so
    each request and answer costs one loop. Every grant is answered where the window ended."""
    dt = 1.0 / RATE_HZ
    backlogs: list[list[tuple[Any, tuple[str, int]]]] = [[] for _ in sims]
    grantors: list[tuple[str, int] | None] = [None] * len(sims)  # who granted each vehicle's last window
    used = [0] * len(sims)  # the tick each vehicle's last window was granted to
    while _running(sims, duration):
        grants: list[int | None] = []
        for i, s in enumerate(sims):
            # A ground station that was not the last to grant starts a session of its own (a second `run` on
            # the same vehicle): it counts ticks from 0, so it is told the clock (an answer, no window).
            for m, a in backlogs[i]:
                if is_grant(m) and s._for_us(m) and grantors[i] is not None and a != grantors[i] \
                        and int(m.param1) <= s.tick:
                    grantors[i], used[i] = a, 0
                    s.link.send_control(grant_ack(s.tick, m.get_srcSystem(), m.get_srcComponent()), a)
            # A grant for a tick we stand at or beyond, or for the one the last window had, is a copy (sent again
            # while we were starting, and a window that handled frames ended short of it): no window.
            grants.append(next((k for k, (m, _) in enumerate(backlogs[i])
                                if is_grant(m) and s._for_us(m) and int(m.param1) > max(s.tick, used[i])), None))
        if any(g is None for g in grants):
            for s in sims:
                s.link.flush()
            select.select([s.link.sock for s in sims], [], [], 0.05)
            for i, s in enumerate(sims):
                s.link.read()
                backlogs[i] += s.link.due()
            continue
        granted = []
        handled = False
        for i, s in enumerate(sims):
            k = grants[i]
            assert k is not None
            before, (msg, address), backlogs[i] = backlogs[i][:k], backlogs[i][k], backlogs[i][k + 1:]
            grantors[i] = address
            used[i] = int(msg.param1)
            granted.append((msg, address))
            before = [(m, a) for m, a in before if not is_grant(m)]  # (the link hears nothing before the first)
            for m, a in before:
                s.dispatch(m, a)
            handled = handled or bool(before)
        until, ran = min(int(m.param1) for m, _ in granted), 0
        while sims[0].tick < until and not (handled and ran):
            for s in sims:
                s._housekeeping()
                s.step(dt)
                s.tick += 1
            ran += 1
            for s in sims:
                for m, a in s.link.due():  # what a latency held back comes in at its tick (grants never wait)
                    s.dispatch(m, a)
                    handled = True
        for s, (msg, address) in zip(sims, granted, strict=True):
            s.link.flush()
            s.link.send_control(grant_ack(s.tick, msg.get_srcSystem(), msg.get_srcComponent()), address)


# AP_Mission::Mission_Command::type(), for the "Mission: %u %s" STATUSTEXT of AP_Mission::start_command
_TYPE = {mavlink.MAV_CMD_NAV_WAYPOINT: "WP", mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH: "RTL",
         mavlink.MAV_CMD_DO_CHANGE_SPEED: "ChangeSpeed", mavlink.MAV_CMD_DO_SET_REVERSE: "SetReverse"}


def _upcoming(items: list[Item], current: int, n: int = 3) -> list[tuple[int, int, int, float]]:
    """The next `n` navigation commands from `current` (AP_Mission_ChangeDetector's comparison)."""
    out: list[tuple[int, int, int, float]] = []
    for it in items[max(current, 1) - 1:]:
        if it.command in NAV_COMMANDS:
            out.append((it.command, it.x, it.y, it.param1))
            if len(out) == n:
                break
    return out
