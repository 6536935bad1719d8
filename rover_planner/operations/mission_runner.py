"""The main job: plan, upload, arm, AUTO, then follow the rover live and replan around what it sees.

The planner keeps its own occupancy grid (what it knows of the map, plus every cell a
lidar report hits). When the rest of the route crosses a newly blocked cell (after
inflation by the rover radius), it replans from the rover's cell and heading with the
same algorithm, uploads the new route (the vehicle swaps it in atomically and starts
it at item 1) and carries on. It ends when the last goal is reached, when no route is
left (NoRouteError), or when the vehicle stops answering (LinkLostError).

Every message from the vehicle is observed as it arrives, through pymavlink's message
hooks, whoever is waiting for what: a lidar report, a waypoint reached or a collision
that comes in during an upload or a command's wait is not lost to it. Observing only
updates state and raises flags; acting on them (replan, recover) happens between
messages in `act()`, never inside another transfer.

It beats a ground station's HEARTBEAT at 1 Hz, also while an upload or a command
waits (pymavlink's idle hooks). Every timeout counts the link's clock: the wall clock,
or the vehicle's simulated time when the link is lock-stepped (mavlink/lockstep.py).
Three seconds without the vehicle's is reported as a
lost link, and the run waits for it (up to `link_timeout_s`); an upload cut short by
the loss is not an error. When the vehicle is heard again, the mission it holds is
verified (re-planned from where the rover is and re-uploaded if it is not the one
meant) and AUTO resumed, since a GCS failsafe may have put the rover in HOLD meanwhile.
"""

from __future__ import annotations

import contextlib
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import LinkError, LinkLostError, MissionTransferError, RoverPlannerError, VehicleError
from rover_planner.mavlink.lockstep import link_clock, recv
from rover_planner.mavlink.mission_protocol import TIMEOUT_S, MissionClient, backed_into, mission_items, nav_points
from rover_planner.mavlink.param_client import read_params
from rover_planner.mavlink.vehicle_commands import ROVER_MODES, Vehicle, command, set_mode
from rover_planner.mavlink.vehicle_status import arm_when_ready, status_watch, wait_ready
from rover_planner.mission.geo import GeoPoint, cells_to_geo, geo_to_enu
from rover_planner.mission.plan import home_point
from rover_planner.mission.reversing import backing_phrase
from rover_planner.mission.schema import Mission
from rover_planner.planning.clearance import clearance, edge_clearance
from rover_planner.planning.grid import GridMap, inflate
from rover_planner.planning.obstacle_map import across_edges, cells_hit, obstacle_points, off_known
from rover_planner.planning.planner import plan_route, plans_for_a_car
from rover_planner.planning.route import route_metrics
from rover_planner.planning.settings import PlannerSettings
from rover_planner.planning.travel_time import CUSP_HOLD_S
from rover_planner.telemetry.run_log import RunLog

# Range in whole cm, position in 1e-7 deg, the pose carried forward between reports: a few cm.
SENSING_TOLERANCE_M = 0.05
# A reading this near a cell edge met the face there (whole-cm range, a pose a cm off): across_edges.
FACE_SNAP_M = 0.025
STALE_POSE_S = 0.25  # a lidar report is placed from a position at most this old: 10 Hz asked, one lost at most
# ... and from a heading at most this old (a loop of ArduPilot Rover's 50 Hz, and rounding). The position may be
# carried forward by its velocity (speed changes at most ATC_ACCEL_MAX: cm in a tenth of a second); the heading
# may not, since a pivot starts and stops at once: carried over one lost ATTITUDE, 60 deg/s put a wall 0.2 m
# off at 2 m, and false cells walled the rover in (paper set-up 3, 20% loss). The heading comes from ATTITUDE
# and from GLOBAL_POSITION_INT's hdg (ArduPilot's ahrs.yaw_sensor), so a report lacks one only if both are lost.
HEADING_MATCH_S = 0.025
UNKNOWN_HDG = 65535  # GLOBAL_POSITION_INT.hdg when the vehicle does not know its heading
LINK_LOST_S = 3.0  # heartbeats come at 1 Hz: three missed in a row is a lost link
GCS_HEARTBEAT_S = 1.0
# Stopping first: an obstacle on the route nearer than the rover drives while a replan is planned and
# uploaded (as long as the slowest of the last UPLOADS_SEEN took, or one lost frame's timeout on a link that
# loses frames; in the vehicle's time however fast its clock runs) plus its stopping distance gets a HOLD
# before the replan, resent every STOP_RESEND_S until acknowledged. On a clean link uploads take
# milliseconds and the rover replans on the move.
UPLOADS_SEEN = 5
LOSSY = 0.005  # a link losing more than this share of the vehicle's frames (pymavlink's sequence count)
STOP_RESEND_S = 0.1
STOP_RETRIES = 20
HOLD_RESEND_S = 0.2  # a HOLD on Ctrl-C or an error: resent this often until acknowledged ...
HOLD_RETRIES = 10  # ... for at most about 2 s
REST_M_S = 0.1  # a rover this slow has stopped
REST_WAIT_S = 10.0  # vehicle seconds a run waits, after its last goal, for the rover to stop
# A rover in AUTO with goals left that has neither moved STALL_MOVE_M nor turned STALL_TURN_DEG for STALL_S
# (its own time) is pushing against something nobody reported (a real autopilot never reports contact).
STALL_S = 3.0
STALL_MOVE_M = 0.05
STALL_TURN_DEG = 2.0
STOPPED_M_S = 0.05  # a car stopped to replan: slower than this
ALIVE_EVERY_S = 0.1  # wall seconds between looks at a child simulator (a system call), not at every message
ENDED_EARLY_LIMIT = 3  # missions the vehicle ends with goals left, in a row, before the run gives up
# Stalls in a row within a cell of the first, each replanned, before the run holds the rover and gives up: a
# rover pinned against what it knows of (its heading into a known wall) gets the same route every time.
STALL_LIMIT = 5
# ArduPilot's output functions (SERVOn_FUNCTION): what says how the frame steers.
SKID_FUNCTIONS = {73, 74}  # ThrottleLeft, ThrottleRight
STEERING_FUNCTION = 26  # GroundSteering
# What the vehicle's parameters say of how it drives, as the mission's vehicle settings name it, and the unit.
PLANNED_PARAMS = {"WP_RADIUS": ("wp_radius_m", " m"), "WP_PIVOT_ANGLE": ("pivot_angle_deg", " deg"),
                  "WP_SPEED": ("speed_m_s", " m/s"), "ATC_ACCEL_MAX": ("accel_m_s2", " m/s/s"),
                  "WP_PIVOT_RATE": ("pivot_rate_deg_s", " deg/s"), "WP_PIVOT_DELAY": ("pivot_delay_s", " s")}
ZERO_IS_NO_LIMIT = ("ATC_ACCEL_MAX", "WP_PIVOT_RATE")  # 0 there means unlimited: planned with the mission's
VEHICLE_PARAMS = [*PLANNED_PARAMS, "CRUISE_SPEED", "TURN_RADIUS", *(f"SERVO{n}_FUNCTION" for n in range(1, 17))]


@dataclass
class RunSummary:
    """What the run did, for the closing summary."""

    travel_s: float = 0.0
    predicted_travel_s: float | None = None  # what the first plan predicted, from the start (travel_time.py)
    distance_m: float = 0.0
    turns: int = 0
    replans: int = 0
    collisions: int = 0
    planning_ms: float = 0.0
    uploads: int = 0
    waypoints_reached: list[tuple[int, int]] = field(default_factory=list)
    clearance_violations: int = 0  # spells of the rover's centre within its radius of a known blocked cell
    min_clearance_m: float | None = None  # the least seen, when it came within its radius (or a cell) of one
    wall_s: float = 0.0  # how long the drive took on this machine
    clock: str = "the vehicle's"  # what the vehicle's clock was: lock-step, free-running Nx, or its own

    @property
    def realtime_factor(self) -> float:
        """Simulated (vehicle) seconds driven per wall second."""
        return self.travel_s / self.wall_s if self.wall_s > 0 else 0.0


@dataclass
class MissionRoute:
    """The route the vehicle's mission follows: its cells and which of them are the mission's items."""

    cells: np.ndarray
    marks: np.ndarray  # marks[s]: index into cells of mission item s (marks[0]: the start, home's place)


class MissionRun:
    """One mission, driven on `vehicle` over `conn`; `alive()` says whether a child simulator still runs."""

    def __init__(self, conn: Any, vehicle: Vehicle, mission: Mission, settings: PlannerSettings, known: np.ndarray,
                 *, link_timeout_s: float = 60.0, timeout_s: float = 600.0,
                 alive: Callable[[], bool] = lambda: True, show: Callable[[str], None] | None = None,
                 log: RunLog | None = None, ready_timeout_s: float = 60.0, arm_timeout_s: float = 60.0) -> None:
        self.conn = conn
        self.clock = link_clock(conn)  # what the link's timeouts count: wall or simulated seconds
        self.vehicle = vehicle
        self.mission = mission
        self.settings = settings
        self.known = known.copy()
        # Kept up to date around each new obstacle, not recomputed for the whole map per report.
        self.inflated = inflate(self.known, mission.vehicle.radius_m / mission.grid.resolution)
        self.link_timeout_s = link_timeout_s  # give up after this long without the vehicle
        self.link_lost = False
        self.items: list[Any] = []  # the mission as last uploaded
        self.armed = False  # as the vehicle's HEARTBEAT says
        self.mode: int | None = None  # the vehicle's custom mode, as its HEARTBEAT says
        self.boot_offset_s = 0.0  # vehicle time before its last reboot, so that travel time adds up
        self.timeout_s = timeout_s
        self.ready_timeout_s = ready_timeout_s  # for the vehicle to boot and find its position
        self.arm_timeout_s = arm_timeout_s  # for its arming checks to pass
        self.alive = alive
        self.show = show or progress_line
        self.log = log or RunLog(None, mission)
        self.log.use_clock(self.clock)
        self.client = MissionClient(conn, vehicle.sysid, vehicle.compid)
        self.summary = RunSummary()
        self.goals = list(mission.goals)
        self.res = mission.grid.resolution
        self.position: tuple[float, float] | None = None
        self.velocity = (0.0, 0.0)  # m/s east, north
        self.position_t = 0.0  # simulated time of `position`
        self.heading = mission.start_heading
        self.yaw_rate = 0.0  # deg/s, clockwise
        self.heading_t = 0.0
        self.sim_time_s = 0.0
        self.started_s: float | None = None
        self.set_off_heading: float | None = mission.start_heading
        self.current = 0
        self.route: MissionRoute | None = None
        self.backed_into: set[int] = set()  # the route's items whose leg is driven backing up
        self.last_heartbeat = self.clock()
        self.last_beat = -math.inf  # when we last sent our own
        self.positions_heard = self.attitudes_heard = 0
        self.clock_rate = 1.0  # vehicle seconds per clock second (a free-running simulator may run faster)
        self._clock_mark: tuple[float, float] | None = None  # (clock, vehicle) where the rate was last measured
        self.replan_s: list[float] = []  # clock seconds of the last plans with their uploads
        # Flags raised while observing, acted on by act():
        self.blocked = False  # the route crosses a newly seen obstacle
        self.collided = False
        self.ended = False  # the vehicle said its mission is complete, and goals are left
        self.complete = False  # the vehicle's mission state, as it last said (MISSION_CURRENT, "Mission Complete")
        self.ended_early = 0  # missions the vehicle ended with goals left, in a row
        self.recover_why: str | None = None  # "link back" or "vehicle rebooted"
        self.spell: list[Any] | None = None  # the clearance violation going on: [start s, least m, inside]
        self.still: tuple[float, float, float, float] | None = None  # (t, east, north, heading) last moved
        self.stalled_at: tuple[float, float] | None = None  # the first of the stalls in a row within a cell of it
        self.stalls = 0  # how many
        if conn is not None:
            status_watch(conn)
            conn.message_hooks.append(lambda _conn, msg: self._on_message(msg))
            conn.idle_hooks.append(lambda _conn: self._keep_link(self.clock()))

    # --- planning ----------------------------------------------------------------------

    def _here(self) -> tuple[int, int]:
        if self.position is None:
            return self.mission.start
        h, w = self.known.shape
        x = min(max(int(self.position[0] // self.res), 0), w - 1)
        y = min(max(int(self.position[1] // self.res), 0), h - 1)
        return x, y

    def plan_and_upload(self) -> None:
        """Plan from the rover's cell and heading to the remaining goals; upload it as the mission."""
        self.log.grid(self.known, now=True)
        t0, c0 = time.perf_counter(), self.clock()
        start = self._here()
        grid = GridMap(self.known, self.res)
        replan = self.route is not None
        try:
            plan = plan_route(grid, start, self.goals, self.heading, self.settings, self.mission.vehicle,
                              self.position)
        except RoverPlannerError as e:
            self.log.event("error", "error", f"{'replan' if replan else 'plan'} from {start}: {e}")
            raise
        ms = (time.perf_counter() - t0) * 1000.0
        self.summary.planning_ms += ms
        kind = "replan" if replan else "plan"
        cells, marks, metrics, drive = plan.cells, plan.marks, plan.metrics, plan.drive
        predicted = float(plan.arrivals_s[-1])
        if not replan:
            self.summary.predicted_travel_s = predicted
        mended = f", waypoints re-chosen {drive.repaired}x for the vehicle" if drive.repaired else ""
        self.log.event(kind, "info", f"{kind} from {start}: {len(marks) - 1} waypoints, {metrics.length_m:.1f} m, "
                       f"{metrics.turns} turns, {plan.expanded} expansions in {ms:.1f} ms, predicted travel "
                       f"{predicted:.1f} s{mended}", planning_ms=ms, predicted_travel_s=predicted,
                       expanded=plan.expanded, length_m=metrics.length_m, turns=metrics.turns,
                       waypoints=len(marks) - 1, start=list(start), **drive.figures())
        if drive.faults:
            self._notice("route_not_clear", f"{kind} from {start}: {drive.warning()}", **drive.figures())
        self.items = self.mission_items(cells[marks[1:]], plan.backing)
        # A do-command (a change of gear) stands where the waypoint before it is: item s is at cells[marks[s]].
        # (A vehicle without ArduPilot's home item keeps marks as they are: item s is waypoint s + 1 there, and
        # the rest of the run counts on len(marks) - 1 items.)
        points = nav_points(self.items) if self.vehicle.ardupilot else list(range(len(marks)))
        self.route = MissionRoute(cells, marks[points])
        self.backed_into = backed_into(self.items)
        self.current = 1  # the old mission's progress, reported while this one goes up, is not this route's
        self.log.route(cells, cells[marks])
        if backing := backing_phrase(plan.backing):
            text = f"{kind} from {start} {backing}, MAV_CMD_DO_SET_REVERSE before each change of gear"
            self._line(text)
            self.log.event("reverse", "info", text)
        self.upload_items(patience_s=0.0 if replan else self.ready_timeout_s)
        self.replan_s = [*self.replan_s[1 - UPLOADS_SEEN:], self.clock() - c0]
        self.current = 1

    def mission_items(self, waypoints: np.ndarray, backing: np.ndarray | None = None) -> list[Any]:
        """The mission for waypoint cells (after ArduPilot's home, item 0); `backing` per leg, as
        mission_items says (a car that backs up)."""
        points = cells_to_geo(self.mission.origin, waypoints, self.res)
        return mission_items(home_point(self.mission), [GeoPoint(p.lat, p.lon, 0.0) for p in points],
                             self.vehicle.ardupilot, None if backing is None else backing.tolist(), CUSP_HOLD_S)

    def upload_waypoints(self, waypoints: np.ndarray, patience_s: float, **figures: Any) -> None:
        """Upload waypoint cells as the vehicle's mission (`mission_items`), as upload_items does."""
        self.items = self.mission_items(waypoints)
        self.upload_items(patience_s, **figures)

    def upload_items(self, patience_s: float, **figures: Any) -> None:
        """Upload `items` (what the vehicle should hold: if the upload is cut short, recovery sees it does not)
        as the vehicle's mission, counted and logged (`figures`: more for the log's upload event); `patience_s`
        for a vehicle not ready to take it yet."""
        report = self.client.upload(self.items, patience_s=patience_s)
        self.summary.uploads += 1
        self.log.event("upload", "info", f"uploaded {report.items} items ({report.retries} retries) in "
                       f"{report.seconds:.2f} s", items=report.items, retries=report.retries, seconds=report.seconds,
                       bytes=report.bytes, **figures)

    # --- following ---------------------------------------------------------------------

    def start(self) -> None:
        """Wait until the vehicle has booted and knows where it is, ask for telemetry at the lidar's rate,
        plan, upload, start the mission from its first item, arm (waiting out its arming checks) and AUTO."""
        wait_ready(self.conn, self.vehicle, self.ready_timeout_s, show=self._line)
        self.prepare()
        self.plan_and_upload()
        self._start_route(fresh=True)
        arm_when_ready(self.conn, self.vehicle, self.arm_timeout_s, show=self._line)
        set_mode(self.conn, self.vehicle, "AUTO")
        self.set_off()

    def set_off(self) -> None:
        """Travel counts from now (the first AUTO), not from the first position heard (booting), and its turns
        from the heading the rover has now."""
        self.started_s = self.sim_time_s
        self.set_off_heading = self.heading

    def go_to(self, goals: list[tuple[int, int]]) -> None:
        """New goals: once the vehicle is ready, plan from where the rover is, upload, start the route at
        item 1, arm if it is not, AUTO. Goals at the front that are the rover's own cell are reached as they are."""
        self.goals = list(goals)
        try:
            wait_ready(self.conn, self.vehicle, self.ready_timeout_s, show=self._line)
            if self._reached_where_it_stands():
                return
            self.plan_and_upload()
            self._start_route()
            if not self.armed:
                arm_when_ready(self.conn, self.vehicle, self.arm_timeout_s, show=self._line)
            set_mode(self.conn, self.vehicle, "AUTO")
        except RoverPlannerError:
            self.goals = []
            raise

    @property
    def pose_heard(self) -> bool:
        """Whether a position and an attitude have both been heard."""
        return min(self.positions_heard, self.attitudes_heard) > 0

    @property
    def done(self) -> bool:
        return not self.goals

    def run(self) -> RunSummary:
        """Drive the mission to the last goal; raises NoRouteError, LinkLostError or MissionTransferError."""
        wall0 = time.monotonic()
        self.start()
        self.last_heartbeat = self.clock()
        if not self.follow(self.timeout_s):
            raise LinkLostError(f"the mission did not finish within {self.timeout_s:g} s")
        self.finish(wall0)
        self.come_to_rest()
        self.show(self._status() + "\n")
        return self.summary

    def finish(self, wall0: float) -> None:
        """The summary's travel, wall time and turns, once the last goal is reached (`wall0`: when it began)."""
        self.summary.travel_s = self.sim_time_s - (self.started_s or 0.0)
        self.summary.wall_s = time.monotonic() - wall0
        # Turns as driven: the first counted from the heading it set off with, as `replay` counts them.
        self.summary.turns = route_metrics(np.array([self.mission.start, *self.summary.waypoints_reached]),
                                           self.res, 0.0, self.set_off_heading).turns \
            if self.summary.waypoints_reached else 0

    def come_to_rest(self) -> None:
        """After the last goal the vehicle may still be rolling (it counts a waypoint passed at speed as
        reached): follow it, clearance and collisions still counted, until it has stopped, REST_WAIT_S of its
        time at most, so that the next mission starts from where it stands and nothing it hits goes unsaid."""
        sim0, wall0 = self.sim_time_s, time.monotonic()
        while math.hypot(*self.velocity) > REST_M_S and self.sim_time_s - sim0 < REST_WAIT_S and \
                time.monotonic() - wall0 < REST_WAIT_S + self.link_timeout_s and self.alive():
            self.conn.recv_match(blocking=True, timeout=0.1)  # observed by the message hook

    def follow(self, timeout_s: float, vehicle_s: float | None = None) -> bool:
        """Follow the rover, replanning as it goes, until the last goal (True) or `timeout_s` wall seconds or
        `vehicle_s` of the vehicle's own time (False); beats the GCS heartbeat and watches the vehicle's.
        (A simulated drive's limit is `vehicle_s`: it expires at the same simulated instant on any machine.)"""
        wall0 = time.monotonic()
        sim0 = self.sim_time_s
        last_show = last_alive = 0.0
        while not self.done:
            now = time.monotonic()
            if now - wall0 > timeout_s or (vehicle_s is not None and self.sim_time_s - sim0 > vehicle_s):
                return False
            if now - last_alive > ALIVE_EVERY_S:
                last_alive = now
                if not self.alive():
                    raise LinkLostError("the simulator exited")
            if self.clock() - self.last_heartbeat > self.link_timeout_s:
                raise LinkLostError(f"no heartbeat from vehicle {self.vehicle.sysid} for {self.link_timeout_s:g} s")
            self.conn.recv_match(blocking=True, timeout=0.1)  # what arrives is observed by the message hook
            self.act()
            if now - last_show > 0.5:
                last_show = now
                self.show(self._status())
        return True

    def _on_message(self, msg: Any) -> None:
        if msg.get_type() != "BAD_DATA":
            self.observe(msg)
        self._keep_link(self.clock())

    def observe(self, msg: Any) -> None:
        """Take one message from the vehicle into account (others are ignored): state, flags and log
        entries only, never a MAVLink exchange, since it runs inside whatever transfer is receiving."""
        if msg.get_srcSystem() != self.vehicle.sysid:
            return
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self.last_heartbeat = self.clock()
            self.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = msg.custom_mode
            if self.link_lost:
                self.link_lost = False
                self.recover_why = "link back"
        elif kind == "GLOBAL_POSITION_INT":
            self._position(msg)
        elif kind == "ATTITUDE":
            self.heading = math.degrees(msg.yaw) % 360.0
            self.yaw_rate = math.degrees(msg.yawspeed)
            self.heading_t = msg.time_boot_ms / 1000.0
            self.attitudes_heard += 1
        elif kind == "OBSTACLE_DISTANCE" and self.pose_heard:  # placed only from a pose heard
            self._obstacles(msg)
        elif kind == "MISSION_CURRENT":
            if self._ours(msg):
                self.current = msg.seq
            self._passed(msg)
        elif kind == "MISSION_ITEM_REACHED":
            self._reached(msg.seq)
        elif kind == "STATUSTEXT" and msg.text.lower().startswith("mission complete"):
            # ArduPilot Rover's "Mission Complete": it stops, and stays in AUTO (MIS_DONE_BEHAVE 0, "Hold in Auto")
            self.complete = True
            self.ended = not self.done
        elif kind == "STATUSTEXT" and msg.text.startswith("collision at") and not self.done:
            self.summary.collisions += 1
            self.log.event("collision", "error", msg.text)
            self._bumped()
            self.collided = True

    def act(self) -> None:
        """Do what the messages observed call for: recover once the vehicle is back (or has rebooted),
        replan after a collision or when the route crosses a new obstacle. A transfer cut short by a lost
        link is retried when the link is back."""
        if self.link_lost:
            return
        if self.done:
            self.blocked = self.collided = False
            self.recover_why = None
            return
        try:
            if self.recover_why is not None:
                why, self.recover_why = self.recover_why, None
                self.blocked = self.collided = False  # recovery plans afresh if the mission must change
                self._recover(why)
            elif self.ended:
                self.ended = False
                if self.complete:  # still: not a report from before the route was started again
                    self._ended_early()
            elif self.collided or self.blocked:
                resume = self.collided
                car = self.mission.vehicle.steering == "ackermann"
                if car or (self.blocked and self._blocked_ahead_m() < self._stop_horizon_m()):
                    why = "a car cannot turn onto a route planned from where it was: it stops first" if car else \
                        "an obstacle on the route is nearer than the rover would drive before the replan is in"
                    self.log.event("stop", "info", f"HOLD: {why}")
                    set_mode(self.conn, self.vehicle, "HOLD", timeout_s=STOP_RESEND_S, retries=STOP_RETRIES)
                    self.mode, resume = ROVER_MODES["HOLD"], True
                    if car:
                        self._stand_still()
                self.blocked = self.collided = False
                self._replan(resume)
        except LinkError:
            self.transfer_cut()

    def transfer_cut(self) -> None:
        """In an `except LinkError`: a transfer cut short by the lost link is retried once it is back (recovery
        verifies what the vehicle holds); any other link error is raised again."""
        if not (self.link_lost or self.recover_why):
            raise
        self.log.event("transfer_cut", "warning", "a transfer cut short by the lost link: retried when it is back")
        self.recover_why = self.recover_why or "link back"

    def _start_route(self, fresh: bool = False) -> None:
        """The route just uploaded, from its item 1 (MissionClient.start_over): out of AUTO first for a `fresh`
        start or a completed mission. `or_later` for a vehicle without DO_SET_MISSION_CURRENT: a resend never
        drags a rover that has driven on back along the route."""
        leave = self.mode == ROVER_MODES["AUTO"] and (fresh or self.complete)
        self.client.start_over(leave, or_later=True)
        if leave:
            self.mode = ROVER_MODES["HOLD"]
        self.complete = False

    def _ended_early(self) -> None:
        """The vehicle finished its mission short of a goal (its WP_RADIUS passed over it, or it resumed an old
        item): plan the rest from where it stands, a few times at most."""
        self.ended_early += 1
        if self.ended_early > ENDED_EARLY_LIMIT:
            raise MissionTransferError(f"vehicle {self.vehicle.sysid} ended {ENDED_EARLY_LIMIT + 1} missions in a row "
                                       f"short of goal {self.goals[0]}")
        self._notice("mission_ended", f"vehicle {self.vehicle.sysid} ended its mission with {len(self.goals)} "
                     f"goal(s) left (next {self.goals[0]}): replanning from where it is")
        self._replan(True)

    def _bumped(self) -> None:
        """A collision is an obstacle report too: what the rover ran into lies just ahead of its footprint,
        unseen by the lidar (between two rays, or its reports lost). Without this the replan drives into it
        again."""
        if self.position is None:
            return
        # Backing up, what it ran into is behind it.
        h = math.radians((self.heading or 0.0) + 180.0 * (self.current in self.backed_into))
        here = self._here()
        cells = []
        for reach in (self.mission.vehicle.radius_m + 0.5 * self.res, self.mission.vehicle.radius_m + self.res):
            point = np.array([[self.position[0] + reach * math.sin(h), self.position[1] + reach * math.cos(h)]])
            cells += [c for c in cells_hit(point, self.res, self.known.shape).tolist() if tuple(c) != here]
        if cells:
            new = np.unique(np.array(cells), axis=0)
            self.known[new[:, 1], new[:, 0]] = True
            self._inflate_around(new)
            self.log.grid(self.known)

    # --- the link --------------------------------------------------------------------------

    def _keep_link(self, now: float) -> None:
        """Beat our HEARTBEAT at 1 Hz (the vehicle's GCS failsafe counts on it) and report the vehicle's
        silence after LINK_LOST_S: from the hooks, so that both go on during every blocking wait."""
        if now - self.last_beat >= GCS_HEARTBEAT_S:
            self.last_beat = now
            with contextlib.suppress(OSError):
                self.conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0,
                                             mavlink.MAV_STATE_ACTIVE)
        if now - self.last_heartbeat > LINK_LOST_S and not self.link_lost:
            self.link_lost = True
            text = f"link lost: no heartbeat from vehicle {self.vehicle.sysid} for {LINK_LOST_S:g} s; waiting"
            self.log.event("link_lost", "warning", text)
            self._line(text)

    def ask_telemetry(self) -> None:
        """Position and attitude as often as the lidar, so that each report is placed from a pose
        of (nearly) the same instant, and extrapolated over the rest by speed and turn rate; no
        DISTANCE_SENSOR."""
        for msg_id in (mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, mavlink.MAVLINK_MSG_ID_ATTITUDE):
            command(self.conn, self.vehicle, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, msg_id, 100_000)
        # The lidar's forward sector again, at its rate, as DISTANCE_SENSOR: the planner reads the whole scan
        # (OBSTACLE_DISTANCE), so that stream is only load, on a radio and in a simulated drive (a seventh of
        # its frames). Interval -1 stops it, on this link only (ArduPilot keeps intervals per channel).
        with contextlib.suppress(VehicleError):  # a vehicle that will not stop it sends it on: only load
            command(self.conn, self.vehicle, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                    mavlink.MAVLINK_MSG_ID_DISTANCE_SENSOR, -1)

    def prepare(self) -> None:
        """Before the first plan: telemetry at the lidar's rate, and the vehicle's own waypoint parameters."""
        self.ask_telemetry()
        self.read_vehicle_params()

    def read_vehicle_params(self) -> None:
        """Plan for the vehicle as it is set up, and say so: its WP_RADIUS and WP_PIVOT_ANGLE decide which legs
        it passes over and which corners it cuts (driven_route.py), its WP_SPEED (CRUISE_SPEED when 0),
        ATC_ACCEL_MAX, WP_PIVOT_RATE and WP_PIVOT_DELAY what a turn costs and how long the route takes
        (turn_cost.py, travel_time.py), whatever the mission file says; its SERVOn_FUNCTIONs whether it can
        pivot at all. An ATC_ACCEL_MAX or WP_PIVOT_RATE of 0 (no limit) leaves the mission's figure."""
        got = read_params(self.conn, self.vehicle, VEHICLE_PARAMS)
        v = self.mission.vehicle
        said = {name: getattr(v, attr) for name, (attr, _) in PLANNED_PARAMS.items()}
        said["WP_RADIUS"] = v.acceptance_radius_m(self.res)
        heard = {name: got.get(name) for name in PLANNED_PARAMS}
        heard["WP_SPEED"] = got.get("WP_SPEED") or got.get("CRUISE_SPEED")
        heard = {k: x for k, x in heard.items() if x is not None and (x > 0 or k not in ZERO_IS_NO_LIMIT)}
        differ = {k: x for k, x in heard.items() if abs(x - said[k]) > 1e-4 * max(abs(said[k]), 1.0)}
        if differ:
            self.mission = replace(self.mission, vehicle=replace(
                v, **{PLANNED_PARAMS[k][0]: x for k, x in differ.items()}))
        functions = {int(x) for k, x in got.items() if k.startswith("SERVO")}
        frame = ("skid-steer" if functions >= SKID_FUNCTIONS else
                 "Ackermann (car) steering" if STEERING_FUNCTION in functions else None)
        figures = ", ".join(f"{k} {x:g}{PLANNED_PARAMS[k][1]}" for k, x in heard.items())
        mission_says = ", ".join(f"{k} {said[k]:g}" for k in differ)
        if heard or frame:
            self._notice("vehicle_params", f"vehicle {self.vehicle.sysid}: {frame or 'frame unknown'}"
                         f"{', ' + figures if figures else ''}; planning for these"
                         f"{f' (the mission says {mission_says})' if differ else ''}",
                         "warning" if differ else "info", frame=frame or "", **heard)
        if frame is not None:
            self._plan_for_frame("skid" if frame == "skid-steer" else "ackermann", got.get("TURN_RADIUS"))

    def _plan_for_frame(self, steering: str, turn_radius_m: float | None) -> None:
        """Plan for how the vehicle steers, whatever the mission says: a car (Ackermann) over the car lattice,
        arcs of at least its TURN_RADIUS (planner.py); say so, and warn when the algorithm plans pivots it
        cannot make."""
        v = self.mission.vehicle
        radius = turn_radius_m if turn_radius_m is not None else v.turn_radius_m
        if (steering, radius) != (v.steering, v.turn_radius_m):
            self.mission = replace(self.mission, vehicle=replace(v, steering=steering, turn_radius_m=radius))
        if steering == "skid":
            return
        who = f"vehicle {self.vehicle.sysid} steers like a car (TURN_RADIUS {radius:g} m)"
        if plans_for_a_car(self.settings, self.mission.vehicle):
            self._notice("vehicle_frame", f"{who}: planning routes it can drive, arcs no tighter than {radius:g} m "
                         "and no turning on the spot", "info", steering=steering, turn_radius_m=radius)
        else:
            self._notice("vehicle_frame", f"{who}: it cannot pivot, so it swings wide of the route's sharp corners "
                         f"({self.settings.algorithm} plans pivot turns; amended plans for a car); clearance is "
                         "watched and every violation reported", steering=steering, turn_radius_m=radius)

    def _line(self, text: str) -> None:
        """One line on the terminal."""
        self.show(text + "\n")

    def _notice(self, kind: str, text: str, severity: str = "warning", **fields: Any) -> None:
        """Something the user should know now: on the terminal as well as in the log."""
        self.log.event(kind, severity, text, **fields)
        self._line(text)

    def _recover(self, what: str) -> None:
        """The vehicle is heard again, or has rebooted: from where it is now, check it still holds our
        mission (re-plan and re-upload if not), arm it if it is not, and resume AUTO. The message rates
        are asked for again: a vehicle that restarted has forgotten them. A vehicle that restarted also boots
        and finds its position again first: it is waited for, and armed once its checks pass, as at the start."""
        self.ask_telemetry()
        wait_ready(self.conn, self.vehicle, self.ready_timeout_s, show=self._line)
        self._fresh_position()
        try:
            self.client.verify(self.items)
            verdict = "mission verified"
        except MissionTransferError as e:
            self.log.event("verify", "warning", f"{what}: {e}")
            self.plan_and_upload()
            self._start_route()
            verdict = "mission re-uploaded"
        if not self.armed:
            arm_when_ready(self.conn, self.vehicle, self.arm_timeout_s, show=self._line)
            self.armed = True
            verdict += ", armed"
        set_mode(self.conn, self.vehicle, "AUTO")
        text = f"{what}: {verdict}, AUTO"
        self.log.event("link_back" if what == "link back" else "recovered", "info", text)
        self._line(text)

    def _stand_still(self) -> None:
        """Wait (at most as long as braking from cruise speed takes, and a second) until the vehicle has
        stopped, so that a car's replan starts where it stands: moving on while the route is planned and
        uploaded, it would start the new route from behind its first waypoint and circle back to it."""
        v = self.mission.vehicle
        deadline = self.clock() + (v.speed_m_s / v.accel_m_s2 + 1.0) / max(self.clock_rate, 1e-3)
        while math.hypot(*self.velocity) > STOPPED_M_S and self.clock() < deadline:
            recv(self.conn, ["GLOBAL_POSITION_INT"], deadline - self.clock())
        self._fresh_position()

    def _fresh_position(self, timeout_s: float = 2.0) -> None:
        """Wait (briefly) for the vehicle's position and attitude as they are now, to plan from there."""
        heard = (self.positions_heard, self.attitudes_heard)
        deadline = self.clock() + timeout_s
        while (self.positions_heard <= heard[0] or self.attitudes_heard <= heard[1]) and self.clock() < deadline:
            recv(self.conn, ["GLOBAL_POSITION_INT", "ATTITUDE"], deadline - self.clock())

    def _position(self, msg: Any) -> None:
        if (msg.lat, msg.lon) == (0, 0):
            return  # no fix yet: ArduPilot reports lat/lon 0 until its EKF has one (neither pose nor log sample)
        e, n, _ = geo_to_enu(self.mission.origin, GeoPoint(msg.lat / 1e7, msg.lon / 1e7, self.mission.origin.alt))
        rebooted = self.started_s is not None and self.boot_offset_s + msg.time_boot_ms / 1000.0 < self.sim_time_s - 1.0
        if rebooted:  # its clock went back: the vehicle restarted (and lost its mission, maybe its arming)
            self.boot_offset_s = self.sim_time_s
            self.log.event("reboot", "warning", f"vehicle {self.vehicle.sysid} rebooted (time_boot_ms went back)")
        elif self.position is not None:
            self.summary.distance_m += math.hypot(e - self.position[0], n - self.position[1])
        self.position = (e, n)
        self.positions_heard += 1
        self.log.position(msg.lat / 1e7, msg.lon / 1e7, msg.alt / 1000.0, e, n, self.heading or 0.0)
        self.velocity = (msg.vy / 100.0, msg.vx / 100.0)
        self.position_t = msg.time_boot_ms / 1000.0
        if msg.hdg != UNKNOWN_HDG and self.position_t > self.heading_t:  # newer than ATTITUDE's (or it was lost)
            self.heading, self.heading_t = msg.hdg / 100.0, self.position_t
        self.sim_time_s = self.boot_offset_s + msg.time_boot_ms / 1000.0
        self._measure_clock()
        if self.started_s is None:
            self.started_s = self.sim_time_s
        if rebooted:
            self.recover_why = "vehicle rebooted"
        self._watch_clearance()
        self._watch_stall()

    def _watch_clearance(self) -> None:
        """Safety whatever the autopilot (ArduPilot knows nothing of our map): the rover's centre within its
        radius of a cell known blocked is a clearance violation, inside one a collision; each spell is
        reported as it begins, on the terminal and in the log, and counted once."""
        assert self.position is not None
        e, n = self.position
        r = self.mission.vehicle.radius_m
        d = clearance(np.array([[e, n]]), self.known, self.res, max(r, self.res))
        edge = float(edge_clearance(np.array([[e, n]]), self.known.shape, self.res)[0])
        what = "the map's edge" if edge < d else "a blocked cell"
        d = min(d, edge)
        x, y = int(e // self.res), int(n // self.res)
        on_map = 0 <= y < self.known.shape[0] and 0 <= x < self.known.shape[1]
        inside = not on_map or bool(self.known[y, x])
        if not (inside or d < r):
            if self.spell is not None:
                self.log.event("clearance", "info", f"clear again after {self.sim_time_s - self.spell[0]:.1f} s "
                               f"(closest {self.spell[1]:.2f} m)", clearance_m=self.spell[1], inside=False)
                self.spell = None
            return
        self.summary.min_clearance_m = min(self.summary.min_clearance_m if self.summary.min_clearance_m is not None
                                           else math.inf, d)
        new = self.spell is None
        if new:
            self.spell = [self.sim_time_s, d, False]
            self.summary.clearance_violations += 1
        self.spell[1] = min(self.spell[1], d)
        if inside and not self.spell[2]:
            self.spell[2] = True
            self.summary.collisions += 1
            where = f"inside blocked cell ({x}, {y})" if on_map else "off the map"
            self._notice("clearance", f"collision: the rover's centre is {where} at ({e:.2f}, {n:.2f})", "error",
                         clearance_m=0.0, inside=True, east=e, north=n)
        elif new:
            self._notice("clearance", f"clearance violation: the rover at ({e:.2f}, {n:.2f}) m has its centre "
                         f"{d:.2f} m from {what}, within its radius {r:g} m", clearance_m=d, inside=False,
                         east=e, north=n)

    def _watch_stall(self) -> None:
        """A rover driving its mission that has stopped moving and turning is up against something unseen
        (between two lidar rays, or lower than the lidar): a collision, marked ahead of it, and a replan."""
        assert self.position is not None
        here = (self.sim_time_s, *self.position, self.heading or 0.0)
        if self.stalled_at is not None and math.dist(self.stalled_at, here[1:3]) > self.res:
            self.stalled_at, self.stalls = None, 0  # it got away
        moving = self.still is not None and (math.dist(here[1:3], self.still[1:3]) > STALL_MOVE_M or
                                            abs((here[3] - self.still[3] + 180.0) % 360.0 - 180.0) > STALL_TURN_DEG)
        # A completed mission holds the rover still in AUTO until the next one is uploaded and started (an
        # upload over a lossy link takes seconds): waiting, not stalled.
        if self.still is None or moving or self.mode != ROVER_MODES["AUTO"] or not self.armed or self.done or \
                self.complete:
            self.still = here
            return
        if here[0] - self.still[0] >= STALL_S and not self.collided:
            self.summary.collisions += 1
            self._notice("collision", f"stalled: the rover has not moved for {here[0] - self.still[0]:.1f} s in "
                         f"AUTO at ({here[1]:.2f}, {here[2]:.2f}); something unseen is in the way: replanning",
                         "error", east=here[1], north=here[2])
            self.stalled_at = self.stalled_at or here[1:3]
            self.stalls += 1
            if self.stalls > STALL_LIMIT:
                raise VehicleError(f"vehicle {self.vehicle.sysid} is stuck at ({here[1]:.2f}, {here[2]:.2f}): it "
                                   f"stalled {self.stalls} times in a row there, and replanning did not free it")
            self._bumped()
            self.collided = True
            self.still = here

    def _measure_clock(self) -> None:
        """The vehicle's clock rate against ours, over windows of two seconds or more (1 when lock-stepped)."""
        now = self.clock()
        if self._clock_mark is None or self.sim_time_s < self._clock_mark[1]:  # first, or a reboot
            self._clock_mark = (now, self.sim_time_s)
        elif now - self._clock_mark[0] >= 2.0:
            self.clock_rate = min(max((self.sim_time_s - self._clock_mark[1]) / (now - self._clock_mark[0]), 0.1),
                                  1000.0)
            self._clock_mark = (now, self.sim_time_s)

    def _obstacles(self, msg: Any) -> None:
        assert self.position is not None
        t = msg.time_usec / 1e6
        if abs(t - self.position_t) > STALE_POSE_S or abs(t - self.heading_t) > HEADING_MATCH_S:
            return  # no pose of that moment (lost, or a vehicle that just rebooted, its clock restarted): not placed
        x = self.position[0] + self.velocity[0] * (t - self.position_t)
        y = self.position[1] + self.velocity[1] * (t - self.position_t)
        heading = (self.heading or 0.0) + self.yaw_rate * (t - self.heading_t)
        body = msg.frame == mavlink.MAV_FRAME_BODY_FRD
        increment = msg.increment_f if msg.increment_f > 0 else float(msg.increment)
        points = obstacle_points(x, y, heading, np.array(msg.distances), increment, msg.angle_offset,
                                 msg.min_distance, msg.max_distance, body)
        points = points[~self._on_others(points, t)]
        self.log.obstacles(points)
        seen = across_edges(points[off_known(points, self.known, self.res, SENSING_TOLERANCE_M)], (x, y), self.res,
                            FACE_SNAP_M)
        cells = cells_hit(seen, self.res, self.known.shape)
        if len(cells) == 0:
            return
        new = cells[~self.known[cells[:, 1], cells[:, 0]]]
        here = self._here()
        new = new[~((new[:, 0] == here[0]) & (new[:, 1] == here[1]))]
        if len(new) == 0:
            return
        self.known[new[:, 1], new[:, 0]] = True
        self.log.grid(self.known)
        self._inflate_around(new)
        if not self.done and self._blocked_ahead_m() < math.inf:
            self.blocked = True

    def _on_others(self, points: np.ndarray, t: float) -> np.ndarray:
        """Which lidar points (east, north; seen at the vehicle's time `t`) are other vehicles rather than
        obstacles: none of a rover alone (a fleet's rover knows where the others are)."""
        return np.zeros(len(points), dtype=bool)

    def _inflate_around(self, cells: np.ndarray) -> None:
        """Update the inflated grid only in a window around new obstacle cells: inflation reaches
        r cells, and a window's inflation never exceeds the whole map's, so OR-ing it is exact."""
        r = int(np.ceil(self.mission.vehicle.radius_m / self.res)) + 1
        h, w = self.known.shape
        x0, y0 = max(int(cells[:, 0].min()) - r, 0), max(int(cells[:, 1].min()) - r, 0)
        x1, y1 = min(int(cells[:, 0].max()) + r, w - 1), min(int(cells[:, 1].max()) + r, h - 1)
        box = (slice(y0, y1 + 1), slice(x0, x1 + 1))
        self.inflated[box] |= inflate(self.known[box], self.mission.vehicle.radius_m / self.res, edge=False)

    def _blocked_ahead_m(self) -> float:
        """Distance along the rest of the route (from the start of the leg being driven, whose first cell
        does not count) to its first cell blocked after inflation; inf if none."""
        if self.route is None:
            return math.inf
        leg = min(max(self.current - 1, 0), max(len(self.route.marks) - 2, 0))  # past the end: the last leg
        first = self.route.marks[leg]
        rest = self.route.cells[first:]
        hit = np.flatnonzero(self.inflated[rest[1:, 1], rest[1:, 0]])
        if len(hit) == 0:
            return math.inf
        along = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(rest, axis=0).T))]) * self.res
        here = int(np.argmin(np.abs(rest - np.array(self._here())).sum(axis=1)))  # the rover's place on it
        return float(along[hit[0] + 1] - along[here])

    def _stop_horizon_m(self) -> float:
        """How far the rover goes before a replan takes over: at speed while planning and uploading take as
        long as the slowest recent ones (in the vehicle's time), then braking, plus its radius."""
        v = self.mission.vehicle
        speed = max(math.hypot(*self.velocity), v.speed_m_s)
        replan_s = max(self.replan_s, default=0.0)
        lost, got = getattr(self.conn, "mav_loss", 0), getattr(self.conn, "mav_count", 0)
        if lost > LOSSY * max(lost + got, 1):
            replan_s = max(replan_s, TIMEOUT_S)
        return speed * replan_s * self.clock_rate + speed ** 2 / (2 * v.accel_m_s2) + v.radius_m

    def _replan(self, resume: bool) -> None:
        """Replan and upload; AUTO again after a collision (the vehicle holds), or if the old route ran out
        while the new one was on its way (the vehicle ended its mission in HOLD)."""
        if self._reached_where_it_stands():
            return
        self.summary.replans += 1
        self.plan_and_upload()
        self._start_route()
        if self.done:
            return  # the new route was driven to its goal meanwhile: AUTO again would start it over
        if resume or self.mode != ROVER_MODES["AUTO"]:
            set_mode(self.conn, self.vehicle, "AUTO")
            self.mode = ROVER_MODES["AUTO"]

    def _reached_where_it_stands(self) -> bool:
        """Goals at the front that are the rover's own cell are reached as they are (a route there has no
        waypoints to upload); whether none are left."""
        here = self._here()
        while self.goals and self.goals[0] == here:
            self.summary.waypoints_reached.append(self.goals.pop(0))
        return self.done

    def _ours(self, msg: Any) -> bool:
        """Whether a MISSION_CURRENT is this route's progress: its item count is the route's (or the vehicle
        does not say; MAVLink 1's MISSION_CURRENT has no count)."""
        total = getattr(msg, "total", 0)
        return self.route is not None and total in (0, len(self.route.marks) - 1)

    def _passed(self, msg: Any) -> None:
        """A lost MISSION_ITEM_REACHED must not lose a goal: the vehicle's MISSION_CURRENT past a goal's
        item (or its mission complete), with the rover within WP_RADIUS of it, counts as reaching it."""
        complete = getattr(msg, "mission_state", 0) == mavlink.MISSION_STATE_COMPLETE
        if self.route is None or not self.goals or getattr(msg, "total", 0) != len(self.route.marks) - 1:
            # Another mission's progress (or a vehicle that does not say how many items it holds); complete,
            # it holds the rover still in AUTO (the last run's, while this one's first route goes up).
            self.complete = self.complete or complete
            return
        self.complete = complete
        last = len(self.route.marks) - 1 if complete else min(msg.seq - 1, len(self.route.marks) - 1)
        radius = self.mission.vehicle.acceptance_radius_m(self.res)
        for seq in range(1, last + 1):
            cell = self.route.cells[self.route.marks[seq]]
            if self.goals and tuple(int(v) for v in cell) == self.goals[0] and self._visits_goal(seq) and \
                    self.position is not None and \
                    math.dist(((cell + 0.5) * self.res).tolist(), self.position) <= radius + self.res:
                self._reached(seq)
        if complete and self.goals:
            self.ended = True

    def _visits_goal(self, seq: int) -> bool:
        """Whether item `seq`, on the next goal's cell, is the route's visit of it (a route alone visits a goal
        the first time it gets there)."""
        return True

    def _reached(self, seq: int) -> None:
        if self.route is None or not 1 <= seq < len(self.route.marks):
            return
        if seq < len(self.items) and self.items[seq].command != mavlink.MAV_CMD_NAV_WAYPOINT:
            return  # a do-command (a change of gear) reached is no place: the waypoint before it was
        cell = tuple(int(v) for v in self.route.cells[self.route.marks[seq]])
        if seq == len(self.route.marks) - 1:
            # Its last item reached, the vehicle's mission is complete (ArduPilot says so in MISSION_CURRENT
            # a moment later, or never if that is lost): the next route must take it out of AUTO to start.
            self.complete = True
        if not self.summary.waypoints_reached or self.summary.waypoints_reached[-1] != cell:
            self.summary.waypoints_reached.append(cell)
        if self.goals and cell == self.goals[0] and self._visits_goal(seq):
            self.goals.pop(0)
            self.ended_early = 0
            self.log.event("goal", "info", f"goal {cell} reached", goal=list(cell))

    def _status(self) -> str:
        n = len(self.route.marks) - 1 if self.route is not None else 0
        to_goal = "-"
        if self.position is not None and self.goals:
            # The next goal, the one being driven to (the last of a tour may lie beside the start).
            gx, gy = ((c + 0.5) * self.res for c in self.goals[0])
            to_goal = f"{math.hypot(gx - self.position[0], gy - self.position[1]):.1f} m ({len(self.goals)} left)"
        return (f"waypoint {min(self.current, n)}/{n}  to goal {to_goal}  replans {self.summary.replans}  "
                f"collisions {self.summary.collisions}  sim {self.sim_time_s - (self.started_s or 0.0):.1f} s")

    def hold(self) -> bool:
        """Stop the rover (Ctrl-C, SIGTERM, an error): HOLD, resent until the vehicle acknowledges it (or its
        HEARTBEAT shows HOLD), for about two seconds at most; says on the terminal whether it took."""
        try:
            set_mode(self.conn, self.vehicle, "HOLD", timeout_s=HOLD_RESEND_S, retries=HOLD_RETRIES)
        except (LinkError, OSError) as e:
            self._notice("hold", f"HOLD not confirmed by vehicle {self.vehicle.sysid}: {e}", "error")
            return False
        self._notice("hold", f"vehicle {self.vehicle.sysid} in HOLD (acknowledged)", "info")
        return True


def progress_line(text: str) -> None:
    end = "" if text.endswith("\n") else ("\r" if sys.stdout.isatty() else "\n")
    sys.stdout.write(text.rstrip("\n") + (" " * 4 if end == "\r" else "") + (end or "\n"))
    sys.stdout.flush()


def known_grid(mission: Mission, known: str) -> np.ndarray:
    """What the planner starts from: the mission's map, nothing (the paper's unknown environment), or the world."""
    if known == "none":
        return np.zeros_like(mission.grid.blocked)
    if known == "world":
        return mission.world.blocked.copy()
    return mission.grid.blocked.copy()

