"""A fleet driven over MAVLink: every rover of a fleet mission on its own link, executed in the order of
the plan's action dependency graph rather than by its clock (planning/action_graph.py, Hönig et al. 2019).

Each rover has a MissionRun of its own (`FleetRover`), in a thread of its own, on a link of its own (the
simulated fleet: one UDP port per rover, as ArduPilot SITL's instances). Its mission goes up only as far
along its timed route as the graph lets it go now: to the cell before the first step that waits for an
arrival of another rover that has not happened. As the others arrive, the mission is extended (items
appended: the items the vehicle is driving keep their numbers, so ArduPilot's change detector restarts
the same command), once the rover is within its stopping distance and an upload's drive of the end of
what it holds; a rover that stopped at that end ("Mission Complete") is started again at the first new
item (HOLD, DO_SET_MISSION_CURRENT, AUTO). A rover has arrived in a cell of its route when its reported
position has passed the cell's centre (ARRIVE_M), in order.

What the rovers know of each other (`FleetBoard`) is the same on any machine when the links are
lock-stepped: each entry is stamped with its rover's link clock as it was handled, and a rover reads only
entries stamped before the grant answer it had before its last one. The simulator answers every rover's
grant at the same ticks and goes past one only when all have granted again, which each does only after
handling all its frames up to it; so every entry a read may see was written before it, and no read waits.
(A free-running or real fleet reads the latest.)

Rovers see each other: lidar points within another rover's footprint (and SEEN_MARGIN_M) of where it
was reported are not obstacles. The distance between every two rovers is watched from their reports,
whatever the autopilot: each spell closer than their radii is reported as it begins.

When a rover's route crosses an obstacle its lidar found (or it bumps into something), the fleet plans
again: every rover HOLDs (acknowledged) and reports where it stopped; once all have, the first rover
plans the fleet from there, on the union of what all of them have found, and every rover drives its new
route from its first item.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import (
    LinkError,
    LinkLostError,
    MissionTransferError,
    NoRouteError,
    PlanningError,
    RoverPlannerError,
)
from rover_planner.mavlink.lockstep import GRANT
from rover_planner.mavlink.vehicle_commands import ROVER_MODES, set_mode
from rover_planner.mavlink.vehicle_status import arm_when_ready, wait_ready
from rover_planner.mission.schema import Mission
from rover_planner.operations.drive import STARTED_SIMULATOR_WAIT_S, DriveOptions, vehicle_link
from rover_planner.operations.mission_runner import (
    ENDED_EARLY_LIMIT,
    MissionRoute,
    MissionRun,
    RunSummary,
    known_grid,
    progress_line,
)
from rover_planner.operations.sitl_process import SitlProcess
from rover_planner.planning.action_graph import ActionGraph, action_graph
from rover_planner.planning.fleet import FleetMember, FleetPlan, TimedRoute, conflict_cells, plan_fleet
from rover_planner.planning.grid import GridMap, inflate
from rover_planner.planning.moves import neighbourhood
from rover_planner.planning.planner import plan_route
from rover_planner.planning.route import route_metrics, turning_point_indices
from rover_planner.planning.settings import PlannerSettings, VehicleSettings
from rover_planner.telemetry.run_log import RunLog

GAP_M = 0.3  # clearance planned between two footprints (fleet.py's gap_m), for the vehicles' tracking error
SEEN_MARGIN_M = 0.15  # lidar points this far beyond another rover's footprint are still that rover
LOOKAHEAD = 8  # cells ahead of the last one reached where the next arrival is looked for
HISTORY = 64  # entries kept per rover and kind on the board (some 6 s of positions at the lidar's rate)
ARRIVE_M = 0.05  # a rover has arrived in a cell when its centre is no further than this short of the cell's
UPLOAD_S = 1.0  # what an extension's upload is reckoned to take (the rover drives on meanwhile)
STANDBY_S = 0.1  # a rover done (or waiting for the others) lets this much of its link's time pass per look


class FleetStopped(RoverPlannerError):
    """Another rover of the fleet failed: this one stops too."""

    exit_code = 4


@dataclass
class FleetBoard:
    """What the rovers of a fleet tell each other, stamped with the teller's link clock (module docstring).

    Attributes:
        names (list[str]): the rovers, in the mission's order.
        stepped (bool): the links are lock-stepped (reads filter by stamp).
    """

    names: list[str]
    stepped: bool
    lock: threading.Lock = field(default_factory=threading.Lock)
    entries: dict[tuple[int, str], deque[tuple[float, Any]]] = field(default_factory=dict)
    failed: str | None = None  # the first error: every rover stops
    failed_by: int | None = None  # the rover that had it (None: the run itself, e.g. Ctrl-C)
    finished: set[int] = field(default_factory=set)  # rovers done with their goals

    def post(self, rover: int, kind: str, stamp: float, value: Any) -> None:
        """Rover `rover` says `value` of `kind` at its link's time `stamp`."""
        with self.lock:
            # A read wants the latest entry stamped before the reader's previous grant answer, two windows back
            # at most: a short history per kind is enough, and a long drive's positions are not all kept.
            self.entries.setdefault((rover, kind), deque(maxlen=HISTORY)).append((stamp, value))

    def read(self, rover: int, kind: str, before: float, default: Any = None) -> Any:
        """What rover `rover` last said of `kind` with a stamp before `before` (the latest, when not stepped)."""
        with self.lock:
            said = self.entries.get((rover, kind), ())
            for stamp, value in reversed(said):
                if not self.stepped or stamp < before:
                    return value
        return default

    def fail(self, text: str, rover: int | None = None) -> None:
        with self.lock:
            if self.failed is None:
                self.failed, self.failed_by = text, rover


@dataclass(frozen=True)
class RoverStop:
    """Where a rover stopped for a fleet plan (`epoch`), and what it brings to it.

    Attributes:
        epoch (int): the fleet plan it stopped for (0: the first).
        cell (tuple[int, int]): where it stands.
        heading (float | None): its compass heading there.
        goals (list[tuple[int, int]]): its goals left (a rover done: where it stands).
        known (np.ndarray): what it has found, blocked[y, x].
        vehicle (VehicleSettings): how it drives (as read from it).
        instead (list[tuple[int, int]] | None, None): a go-to asked for `goals`; these are its goals should
            the fleet find no plan with them (the go-to is refused, not the fleet stopped).
    """

    epoch: int
    cell: tuple[int, int]
    heading: float | None
    goals: list[tuple[int, int]]
    known: np.ndarray
    vehicle: VehicleSettings
    instead: list[tuple[int, int]] | None = None


class Replanned(NamedTuple):
    """A fleet plan as every rover takes it: the plan, its graph, what the fleet knows, and the go-tos it
    refused (rover indices, and why)."""

    plan: FleetPlan
    graph: ActionGraph
    known: np.ndarray
    refused: frozenset[int] = frozenset()
    why: str = ""


@dataclass
class FleetSummary:
    """The fleet's figures: one RunSummary per rover (in the mission's order) and the fleet's."""

    names: list[str]
    rovers: list[RunSummary]
    waits_s: list[float]  # per rover: seconds stopped at the end of its mission, waiting for others
    planned_sum_s: float  # the plan's sum of travel times, and its lower bound (each rover alone)
    lower_bound_s: float
    planning_ms: float  # the fleet plans (first and replans)
    fleet_replans: int
    rover_violations: int  # spells of two rovers closer than their radii
    min_rover_gap_m: float | None  # the least distance between two footprints seen, when under GAP_M
    wall_s: float = 0.0

    @property
    def makespan_s(self) -> float:
        return max(s.travel_s for s in self.rovers)

    @property
    def sum_s(self) -> float:
        return sum(s.travel_s for s in self.rovers)


Asked = tuple[Any, tuple[int, int]]  # a go-to frame and the cell it asks for


class GotoQueue:
    """The go-tos asked of one rover, put by the service's thread and taken by the rover's, one in hand at a
    time until it is answered: a station's resend of one waiting or in hand (the same sender and cell) is
    not put twice."""

    def __init__(self) -> None:
        self._items: deque[Asked] = deque()
        self._held: Asked | None = None
        self._lock = threading.Lock()

    def put(self, msg: Any, cell: tuple[int, int]) -> bool:
        """Whether it was put (not a resend)."""
        key = (msg.get_srcSystem(), msg.get_srcComponent(), cell)
        with self._lock:
            if any((m.get_srcSystem(), m.get_srcComponent(), c) == key for m, c in self._unanswered()):
                return False
            self._items.append((msg, cell))
            return True

    def take(self) -> Asked | None:
        """The next go-to, now in hand."""
        with self._lock:
            self._held = self._items.popleft() if self._items else None
            return self._held

    def answered(self) -> None:
        """The one in hand is answered."""
        with self._lock:
            self._held = None

    def drain(self) -> list[Any]:
        """Every go-to frame not answered (the one in hand first), taken."""
        with self._lock:
            items = [m for m, _ in self._unanswered()]
            self._items, self._held = deque(), None
            return items

    def _unanswered(self) -> list[Asked]:
        """The one in hand first, then those waiting (under the lock)."""
        return [*([self._held] if self._held else []), *self._items]


class FleetRover(MissionRun):
    """One rover of a fleet: a MissionRun whose route is its part of the fleet plan, uploaded as far as the
    action dependency graph lets it go, and whose replans are the fleet's (module docstring)."""

    def __init__(self, index: int, fleet: Fleet, conn: Any, vehicle: Any, mission: Mission,
                 settings: PlannerSettings, asked: GotoQueue | None = None,
                 answer: Callable[[Any, int, tuple[int, str]], None] | None = None, **options: Any) -> None:
        super().__init__(conn, vehicle, mission, settings, fleet.known.copy(), **options)
        self.index, self.fleet, self.board = index, fleet, fleet.board
        self.name = fleet.board.names[index]
        self.epoch = 0  # the fleet plan this rover drives
        self.acks: list[float] = [0.0, 0.0]  # its link's last two grant answers (seconds)
        self.waits_s = 0.0
        self._wait_mark: float | None = None  # when it last stood waiting at the end of its mission
        self.spells: dict[int, list[float]] = {}  # other rover -> [start s, least gap m] while too close
        self.replan_asked = False
        # Served (fleet_service.py): the go-tos to take, and how each is answered (MAV_RESULT, STATUSTEXT).
        self.asked = asked or GotoQueue()
        self._answer = answer or (lambda msg, result, text: None)
        self.goto: tuple[Any, list[tuple[int, int]]] | None = None  # the go-to in hand, and the goals before it
        self.serving = False  # stands by for go-tos until the service stops, rather than until all are done
        self.gone = False  # it has been sent off once (travel counts from then)
        self._take(fleet.plan.routes[index], fleet.graph)  # until the vehicles have said how they drive (start)

    # --- the route and its mission ------------------------------------------------------------

    def _take(self, route: TimedRoute, graph: ActionGraph) -> None:
        """Drive `route` (of the fleet plan `graph` came from) from its start."""
        self.cells = np.asarray(route.cells, dtype=np.int64)
        self.graph = graph
        self.at = 0  # index of the last cell of the route it has arrived in
        self.stopped_end: int | None = None  # the end of its mission when the vehicle said it was complete
        self._ended_at = -1  # where it stood when its mission last ended short of what it holds
        self.limit = 0  # the last cell its mission reaches
        self.turns = set(turning_point_indices(self.cells).tolist())
        # Where the route visits each goal: the first time after the one before, and the last at its end (a route
        # may pass over its last goal and come back to it, having made way for another).
        self.goal_cells = {len(self.cells) - 1}
        k = 0
        for goal in self.goals[:-1]:
            hits = np.nonzero((self.cells[k:] == np.array(goal)).all(axis=1))[0]
            if len(hits):
                k += int(hits[0])
                self.goal_cells.add(k)
        self.route = None

    def _before(self) -> float:
        """Entries of the others this rover may read: those stamped before this (module docstring); a vehicle
        that turned lock-step down runs in wall time, and the latest is read."""
        lock = getattr(self.conn, "lockstep", None)
        return self.acks[0] if lock is not None and lock.stepped else math.inf

    def _shared(self, vehicle_t: float) -> float:
        """The vehicle's time `vehicle_t` on a clock all rovers share: itself in the simulated fleet (their
        clocks are one), else the link clock now (real vehicles' boot clocks differ)."""
        return vehicle_t if math.isfinite(self._before()) else self.clock()

    def _centre(self, k: int) -> list[float]:
        """Metres east, north of the centre of its route's cell k."""
        return ((self.cells[k] + 0.5) * self.res).tolist()

    def _reached(self, seq: int) -> None:
        # A goal counts only where the rover is: item numbers outlive an end moved on, so a report of the old
        # item (late, over a lossy link) must not pop the goal now there.
        far = self.route is not None and 1 <= seq < len(self.route.marks) and self.position is not None and \
            math.dist(self._centre(self.route.marks[seq]), self.position) > \
            self.mission.vehicle.acceptance_radius_m(self.res) + self.res
        if not far:
            super()._reached(seq)

    def _visits_goal(self, seq: int) -> bool:
        return self.route is not None and int(self.route.marks[seq]) in self.goal_cells

    def _open_limit(self) -> int:
        """The last cell of its route the graph lets this rover reach now."""
        reached = [self.at if a == self.index else self._at_of(a) for a in range(len(self.board.names))]
        k = self.limit
        while k + 1 < len(self.cells) and self.graph.ready(self.index, k + 1, reached):
            k += 1
        return k

    def _at_of(self, rover: int) -> int:
        """The last cell of its route another rover has arrived in, of the plan this one drives (0: it has not
        said so yet, so it stands at that plan's start)."""
        epoch, at = self.board.read(rover, "at", self._before(), (self.epoch, 0))
        return at if epoch == self.epoch else 0

    def plan_and_upload(self) -> None:
        """Upload the route as far as the graph lets it go (at the start, on a new fleet plan, and when the
        vehicle is found not to hold what it should)."""
        self._upload_to(self._open_limit(), again=True)

    def _upload_to(self, limit: int, again: bool = False) -> None:
        """Upload the mission to cell `limit` (items appended to what the vehicle holds); `again`: also when
        that adds no item."""
        marks = [0] if self.route is None else list(self.route.marks)
        if len(marks) > 1 and marks[-1] not in self.turns | self.goal_cells and not self.complete:
            # The end it drives to is only where the graph stopped it: moved on along the same line, not a new
            # item behind it, since a chain of short legs lets no autopilot see the stop coming (AR_WPNav looks
            # one leg ahead) and it overshoots into cells not yet free.
            marks.pop()
        last = self.cells[marks[-1]]
        for k in sorted({*(t for t in self.turns if marks[-1] < t <= limit),
                         *(g for g in self.goal_cells if marks[-1] < g <= limit), limit}):
            if k > marks[-1] and not (self.cells[k] == last).all():
                marks.append(k)
                last = self.cells[k]
        if len(marks) == 1:
            # A rover that may not move yet gets its own cell as its one waypoint: reached at once, its mission is
            # complete, and it stands in AUTO until the graph lets it go on (home alone cannot be AUTO).
            marks.append(0)
        if self.route is not None and marks == list(self.route.marks) and not again:
            self.limit = limit
            return
        self.upload_waypoints(self.cells[marks[1:]], self.ready_timeout_s if self.summary.uploads == 0 else 0.0,
                              limit=limit)
        # Only now the route and its end are the vehicle's: what it said meanwhile was of the old ones.
        self.limit = limit
        self.route = MissionRoute(self.cells, np.array(marks))
        self.log.route(self.cells, self.cells[marks])

    def _start_route(self, fresh: bool = False) -> None:
        """The mission from its first item not yet reached (item 1 on a new route)."""
        self._resume_at(self._next_item(), fresh)

    def _next_item(self) -> int:
        assert self.route is not None
        later = np.nonzero(self.route.marks > self.at)[0]
        return int(later[0]) if len(later) else len(self.route.marks) - 1

    def _resume_at(self, seq: int, leave_auto: bool = True) -> None:
        """Drive on from item `seq`: out of AUTO first where the vehicle stands at the end of its mission (AUTO
        again would change nothing), the item made current, AUTO."""
        leave = self.mode == ROVER_MODES["AUTO"] and (leave_auto or self.complete)
        if leave:
            set_mode(self.conn, self.vehicle, "HOLD")
            self.mode = ROVER_MODES["HOLD"]
        self.client.set_current(seq)
        self.complete, self.stopped_end = False, None
        if self.started_s is not None and self.armed:
            set_mode(self.conn, self.vehicle, "AUTO")
            self.mode = ROVER_MODES["AUTO"]

    def _ended_early(self) -> None:
        """The vehicle stopped at the end of its mission: the end of what the graph let it have (it waits), or
        short of what the mission now holds: it goes on at the first item it has not arrived at. That is the
        next item when the mission was extended after it stopped; the same one again when it stopped at an
        end since moved on, or short of the end (an autopilot counts a waypoint reached once past the line
        through it square to the leg, and a leg restarted from where the rover stood can have that line
        behind it), a few times at most."""
        assert self.route is not None
        if self.position is not None:
            self.at = max(self.at, self._arrived())
        seq = self._next_item()
        if self.route.marks[seq] <= self.at:
            return
        if self.at > self._ended_at:  # it got further since the last time: a gate, not a vehicle that will not go
            self.ended_early, self._ended_at = 0, self.at
        if seq <= self.current:
            self.ended_early += 1
            if self.ended_early > ENDED_EARLY_LIMIT:
                raise MissionTransferError(f"vehicle {self.vehicle.sysid} ended its mission "
                                           f"{ENDED_EARLY_LIMIT + 1} times short of item {seq}")
        self._resume_at(seq)

    def _extend(self) -> None:
        """Extend the mission when the graph lets the rover go further and it is near the end of what it holds
        (or the rest of the route is open)."""
        if self.route is None or self.limit >= len(self.cells) - 1:
            return
        limit = self._open_limit()
        if limit <= self.limit:
            return
        v = self.mission.vehicle
        if limit < len(self.cells) - 1 and self.position is not None:
            near = v.speed_m_s ** 2 / (2 * v.accel_m_s2) + v.speed_m_s * UPLOAD_S + v.radius_m
            if math.dist(self._centre(self.limit), self.position) > near and not self.complete:
                return
        self._upload_to(limit)
        if self.complete:
            self._ended_early()

    # --- following -----------------------------------------------------------------------------

    def observe(self, msg: Any) -> None:
        if msg.get_srcSystem() == self.vehicle.sysid:
            kind = msg.get_type()
            if kind == "COMMAND_ACK" and msg.command == GRANT and getattr(self.conn, "lockstep", None) is not None:
                self.acks = [self.acks[1], self.clock()]
            elif kind == "STATUSTEXT" and msg.text.startswith("collision at") and " with vehicle " in msg.text:
                # Another rover, not an obstacle: nothing to mark on the map; the fleet plans again.
                self.summary.collisions += 1
                self.log.event("collision", "error", msg.text, with_rover=True)
                self.collided = not self.done
                return
        super().observe(msg)
        if self.complete and self.stopped_end is None:
            self.stopped_end = self.limit  # (the limit moves on only once an upload is in)

    def _position(self, msg: Any) -> None:
        super()._position(msg)
        if self.position is None:
            return
        now = self.clock()
        self.board.post(self.index, "pos", now, (*self.position, *self.velocity, self._shared(self.position_t)))
        self.at = max(self.at, self._arrived())
        self.board.post(self.index, "at", now, (self.epoch, self.at))
        waiting = self.complete and not self.done
        if waiting and self._wait_mark is not None:
            self.waits_s += max(self.sim_time_s - self._wait_mark, 0.0)
        self._wait_mark = self.sim_time_s if waiting else None
        self._watch_others()

    def _arrived(self) -> int:
        """The last cell of the route the rover has arrived in: in order, each passed (its centre no more than
        ARRIVE_M ahead along the move into it, within a cell of the line) or, where the mission ends, reached
        (WP_RADIUS, where ArduPilot stops)."""
        assert self.position is not None
        p = np.array(self.position)
        at = self.at
        for j in range(self.at + 1, min(self.at + LOOKAHEAD, len(self.cells))):
            centre = np.array(self._centre(j))
            move = (self.cells[j] - self.cells[j - 1]).astype(float)
            move /= np.hypot(*move)
            off = p - centre
            along, across = float(off @ move), abs(float(move[0] * off[1] - move[1] * off[0]))
            if along < -ARRIVE_M or across > self.res:
                break
            at = j
        end = self.stopped_end
        if self.complete and end is not None and math.dist(self._centre(end), self.position) <= \
                self.mission.vehicle.acceptance_radius_m(self.res) + ARRIVE_M:
            at = max(at, end)
        return at

    def _status(self) -> str:
        to_goal = "done" if self.done else "-"
        if self.position is not None and self.goals:
            gx, gy = ((c + 0.5) * self.res for c in self.goals[0])  # the next goal (a round trip ends at its start)
            to_goal = f"{math.hypot(gx - self.position[0], gy - self.position[1]):.0f} m"
        waiting = " waits" if self.complete and not self.done else ""
        return f"{self.name} {to_goal}{waiting}"

    def _watch_others(self) -> None:
        """Each spell of this rover and a later one of the fleet closer than their radii: reported as it begins
        (by the rover of the two first in the mission), whatever the autopilot."""
        assert self.position is not None
        for j in range(self.index + 1, len(self.board.names)):
            said = self.board.read(j, "pos", self._before())
            if said is None:
                continue
            there = _carried(said, self._shared(self.position_t))
            gap = math.dist(there, self.position) - self.mission.vehicle.radius_m - self.fleet.radii[j]
            if gap < GAP_M:
                self.fleet.least_gap(gap)
            spell = self.spells.get(j)
            if gap < 0 and spell is None:
                self.spells[j] = [self.sim_time_s, gap]
                self.fleet.count_violation()
                self._notice("rover_clearance", f"{self.name} and {self.board.names[j]} within {-gap:.2f} m of "
                             f"touching: {math.dist(there, self.position):.2f} m apart", "error", other=j, gap_m=gap)
            elif gap >= 0 and spell is not None:
                del self.spells[j]

    def _on_others(self, points: np.ndarray, t: float) -> np.ndarray:
        out = np.zeros(len(points), dtype=bool)
        for j in range(len(self.board.names)):
            if j == self.index or not len(points):
                continue
            said = self.board.read(j, "pos", self._before())
            if said is None:  # (where it is, not where the mission starts it: a fleet served may stand anywhere)
                return np.ones(len(points), dtype=bool)  # what it sees may be that rover: nothing taken yet
            x, y = _carried(said, self._shared(t))
            out |= np.hypot(points[:, 0] - x, points[:, 1] - y) < self.fleet.radii[j] + SEEN_MARGIN_M
        return out

    def act(self) -> None:
        if self.board.failed is not None:
            raise FleetStopped(f"{self.name} stops: {self.board.failed}")
        if self.link_lost:
            return
        if (self.blocked or self.collided) and not self.done:
            self.blocked = self.collided = False
            if not self.replan_asked:
                self.replan_asked = True
                self.board.post(self.index, "replan", self.clock(), self.epoch + 1)
                self._notice("fleet_replan", "its route crosses what it found: every rover stops and the fleet is "
                             "planned again", "info")
        if not self._replan_wanted():
            self._take_goto()
        if not self._replan_wanted():
            super().act()
        try:
            if self._replan_wanted():
                self._fleet_replan()
            elif not self.link_lost and self.recover_why is None:
                self._extend()
        except LinkError:
            self.transfer_cut()  # the replan (asked again) or the extension once the link is back

    # --- the fleet's replans -------------------------------------------------------------------

    def start(self) -> None:
        """As a rover alone (mission_runner.py), but the fleet is planned for the vehicles as they are: once
        every rover has read its parameters (speed, pivots, WP_RADIUS, footprint as the mission says), the first
        plans the fleet for them, and each drives its part."""
        wait_ready(self.conn, self.vehicle, self.ready_timeout_s, show=self._line)
        self.prepare()
        self._fresh_position()
        here = self._here() if self.position is not None else tuple(self.mission.start)
        if here != tuple(self.mission.start):
            self._notice("not_at_start", f"vehicle {self.vehicle.sysid} stands at {list(here)}, not at its start "
                         f"{list(self.mission.start)}: the fleet is planned from where it is")
        self.board.post(self.index, "stopped", self.clock(), RoverStop(0, here, self.heading, list(self.goals),
                                                                      self.known.copy(), self.mission.vehicle))
        made = self._await(lambda: self._new_plan(0))
        self._said_plan("plan", made.plan)
        self._take(made.plan.routes[self.index], made.graph)
        if len(self.cells) > 1 or self.goals:  # (a rover served stands where it is until a go-to)
            self.plan_and_upload()
            self._start_route(fresh=True)
            self._go()

    def _go(self) -> None:
        """Arm (waiting out its arming checks) and AUTO: travel counts from the first time."""
        if not self.armed:
            arm_when_ready(self.conn, self.vehicle, self.arm_timeout_s, show=self._line)
        set_mode(self.conn, self.vehicle, "AUTO")
        self.mode = ROVER_MODES["AUTO"]
        if not self.gone:
            self.gone = True
            self.set_off()

    def _replan_wanted(self) -> bool:
        return any(self.board.read(j, "replan", self._before(), 0) > self.epoch or
                   (j == self.index and self.replan_asked) for j in range(len(self.board.names)))

    def _fleet_replan(self) -> None:
        """Stop, say where, and drive the fleet's new plan once there is one (the first rover makes it)."""
        epoch = self.epoch + 1
        set_mode(self.conn, self.vehicle, "HOLD", timeout_s=0.1, retries=20)
        self.mode = ROVER_MODES["HOLD"]
        self._stand_still()  # the fleet is planned from where each rover stands, not from where it braked
        # A goal it stopped on is reached (its route from there would visit it at its start, never an item); a
        # rover done stays where it stands, unless the fleet needs it out of the way for a while.
        self._reached_where_it_stands()
        here = self._here()
        asked = self.goto[1] if self.goto is not None else None
        self.board.post(self.index, "stopped", self.clock(), RoverStop(
            epoch, here, self.heading, list(self.goals) or [here], self.known.copy(), self.mission.vehicle,
            None if asked is None else asked or [here]))
        made = self._await(lambda: self._new_plan(epoch))
        self.epoch, self.replan_asked = epoch, False
        self.summary.replans += 1
        self._said_plan("replan", made.plan)
        self.known |= made.known
        self.inflated = inflate(self.known, self.mission.vehicle.radius_m / self.res)
        route = made.plan.routes[self.index]
        goto, self.goto = self.goto, None
        if goto is not None and self.index in made.refused:
            self.goals = goto[1]
        if self.done and len(route.cells) > 1:
            self.goals = [tuple(int(c) for c in route.cells[-1])]  # it makes way, and comes back
            with self.board.lock:
                self.board.finished.discard(self.index)
            self.log.event("make_way", "info", "done, but in the way: it makes way and comes back")
        self._take(route, made.graph)
        try:
            if not self.done:
                self.plan_and_upload()
                self._start_route(fresh=True)
                # Armed to set off the first time (a rover served: its first go-to, or made to make way), and for
                # its own go-to; a rover disarmed since (by its operator, a failsafe) is not armed for others.
                if not self.gone or (goto is not None and not self.armed):
                    self._go()
        except RoverPlannerError as err:
            if goto is None:
                raise
            self._goto_failed(goto, err)
            return
        if goto is not None:
            self._answer_goto(goto[0], made)

    def _said_plan(self, kind: str, plan: FleetPlan) -> None:
        """This rover's part of a fleet plan, in the log as a rover alone's plans are (for `replay`)."""
        route = plan.routes[self.index]
        self.log.event(kind, "info", f"fleet {kind} ({plan.method}): {len(route.cells)} cells, {route.travel_s:.1f} s "
                       f"planned, {route.waits_s:.1f} s waiting for others", planning_ms=plan.planning_s * 1000.0,
                       predicted_travel_s=route.travel_s, cells=len(route.cells))

    def _new_plan(self, epoch: int) -> Replanned | None:
        """The fleet's plan for `epoch`, its graph and what the fleet knows, once made: the first rover makes
        it, when every rover has stopped."""
        if self.index == 0:
            stops = [self.board.read(j, "stopped", self._before()) for j in range(len(self.board.names))]
            if any(s is None or s.epoch != epoch for s in stops):
                return None
            made = self.fleet.replan(epoch, stops)
            self.board.post(0, "plan", self.clock(), (epoch, made))
            if epoch > 0 and not self.serving:  # (served, each go-to is answered with its own route)
                plan = made.plan
                self._line(f"fleet planned again ({plan.method}, {plan.planning_s * 1000:.0f} ms): sum "
                           f"{plan.sum_s:.1f} s, makespan {plan.makespan_s:.1f} s")
            return made
        said = self.board.read(0, "plan", self._before())
        return said[1] if said is not None and said[0] == epoch else None

    def _await(self, ready: Callable[[], Any], timeout_s: float | None = None) -> Any:
        """Let the link's time pass (granting it, handling what comes) until `ready()` gives something, for
        `timeout_s` wall seconds at most (default the run's timeout)."""
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        while time.monotonic() < deadline:
            if self.board.failed is not None:
                raise FleetStopped(f"{self.name} stops: {self.board.failed}")
            if not self.alive():
                raise LinkLostError("the simulator exited")
            if self.clock() - self.last_heartbeat > self.link_timeout_s:
                raise LinkLostError(f"no heartbeat from vehicle {self.vehicle.sysid} for {self.link_timeout_s:g} s")
            got = ready()
            if got is not None:
                return got
            # What comes is handled (and time granted) as in any wait, but a look at `ready` is due after at most
            # STANDBY_S wall seconds however the clock goes: a rover that has left stops granting, and the fleet's
            # clock with it, so a wait for it to move on (pause()) would stall.
            self.conn.recv_match(blocking=True, timeout=STANDBY_S)
        raise LinkLostError(f"the fleet did not go on within {self.timeout_s:g} s")

    # --- go-tos, when served ------------------------------------------------------------------

    def _take_goto(self) -> None:
        """The next go-to asked of this rover: refused at once when the rover alone has no route there on what
        it knows; else its goal, and the fleet stops and is planned again for it (answered in `_answer_goto`)."""
        asked = self.asked.take()
        if asked is None:
            return
        msg, cell = asked
        warn, info = mavlink.MAV_SEVERITY_WARNING, mavlink.MAV_SEVERITY_INFO
        here = self._here()
        if cell == here and self.done:
            self.answer(msg, mavlink.MAV_RESULT_ACCEPTED, (info, "route: there already"))
            return
        if self.goals == [cell]:  # a station's resend of the go-to it drives
            self.answer(msg, mavlink.MAV_RESULT_ACCEPTED, (info, "route: on its way there"))
            return
        try:
            plan_route(GridMap(self.known, self.res), here, [cell], self.heading, self.settings,
                       self.mission.vehicle, self.position)
        except PlanningError as err:
            self.answer(msg, mavlink.MAV_RESULT_FAILED, (warn, f"no route: {err}"))
            return
        clash = self.fleet.end_conflict(self.index, cell)
        if clash is not None:  # said at once: no plan of the fleet can have it, so none is made
            self.answer(msg, mavlink.MAV_RESULT_FAILED, (warn, f"no route for the fleet: {clash}"))
            return
        self.goto = (msg, list(self.goals))
        self.goals = [cell]
        with self.board.lock:
            self.board.finished.discard(self.index)
        self.replan_asked = True
        self.board.post(self.index, "replan", self.clock(), self.epoch + 1)
        self._notice("goto", f"go-to {list(cell)}: every rover stops and the fleet is planned again", "info")

    def _goto_failed(self, goto: tuple[Any, list[tuple[int, int]]], err: RoverPlannerError) -> None:
        """The go-to in hand could not be carried out (the vehicle would not arm, a transfer failed): it is
        answered so, the rover HOLDs with the goals it had, and the fleet is planned again without it."""
        self.hold()
        self.goals = goto[1]
        self.answer(goto[0], mavlink.MAV_RESULT_FAILED, (mavlink.MAV_SEVERITY_WARNING, f"go-to failed: {err}"))
        self.replan_asked = True
        self.board.post(self.index, "replan", self.clock(), self.epoch + 1)

    def answer(self, msg: Any, result: int, text: tuple[int, str]) -> None:
        """The go-to in hand answered: `result` (MAV_RESULT) and what to say of it."""
        self._answer(msg, result, text)
        self.asked.answered()

    def _answer_goto(self, msg: Any, made: Replanned) -> None:
        """What became of the go-to in hand once the fleet has its new plan (and this rover its mission)."""
        if self.index in made.refused:
            self.answer(msg, mavlink.MAV_RESULT_FAILED, (mavlink.MAV_SEVERITY_WARNING,
                                                          f"no route for the fleet: {made.why}"))
            return
        route = made.plan.routes[self.index]
        m = route_metrics(route.cells, self.res, 0.0, self.heading)
        items = len({k for k in self.turns | self.goal_cells if k > 0})
        self.answer(msg, mavlink.MAV_RESULT_ACCEPTED, (mavlink.MAV_SEVERITY_INFO, (
            f"route: {items} waypoints, {m.turns} turns, {m.length_m:.1f} m, {route.travel_s:.1f} s with the fleet "
            f"({route.waits_s:.1f} s waiting for others)")))

    def serve(self) -> None:
        """Served: stand where it is until a go-to (or the fleet, to make way) gives it somewhere to go, drive
        there, and again, until the service stops (FleetStopped)."""
        self.serving = True
        self.start()
        self.last_heartbeat = self.clock()
        while True:
            if self.done:
                self._await(self._standing_by, math.inf)
            if not self.follow(self.timeout_s):
                self._line(f"its goal {list(self.goals[0])} not reached in {self.timeout_s:g} s: it drives on")

    # --- the whole drive -----------------------------------------------------------------------

    def drive(self) -> RunSummary:
        """Start, drive its part of the plan to its last goal, then stand by (its link granted, replans
        joined) until every rover is done."""
        wall0 = time.monotonic()
        self.start()
        self.last_heartbeat = self.clock()
        while True:
            if not self.follow(self.timeout_s):
                raise LinkLostError(f"its goals not reached within {self.timeout_s:g} s")
            if not self.summary.wall_s:  # the first time its goals are done (not back from making way)
                self.finish(wall0)
                self._line(f"goals reached in {self.summary.travel_s:.1f} s, waited {self.waits_s:.1f} s")
            self.show(self._status())
            with self.board.lock:
                self.board.finished.add(self.index)
            if self._await(self._standing_by) == "all done":
                return self.summary

    def _standing_by(self) -> str | None:
        """Done: joins the fleet's replans; "all done" once every rover is, "again" when a replan has it make
        way for others."""
        if not self._replan_wanted():
            self._take_goto()
        if self._replan_wanted() and not self.link_lost:
            try:
                self._fleet_replan()
            except LinkError:
                self.transfer_cut()  # asked again once the link is back
        if not self.done:
            return "again"
        return "all done" if not self.serving and len(self.board.finished) == len(self.board.names) else None


def _carried(said: tuple[float, float, float, float, float], t: float) -> tuple[float, float]:
    """Where a rover that said (east, north, v east, v north, at time) is at time `t`, by its velocity."""
    x, y, vx, vy, t0 = said
    return x + vx * (t - t0), y + vy * (t - t0)


class Fleet:
    """The fleet's shared state: its plan and graph, what the planner knows, the board, the figures."""

    def __init__(self, mission: Mission, known: np.ndarray, settings: PlannerSettings, stepped: bool) -> None:
        self.mission = mission
        self.settings = settings
        self.known = known
        self.known_now = known.copy()
        self.radii = [v.vehicle.radius_m for v in mission.fleet]
        self.board = FleetBoard([v.name for v in mission.fleet], stepped)
        self.planning_ms = 0.0
        self.plan_budget_s = math.inf  # seconds a fleet plan may search (a service's: bounded, the fleet waits)
        self.violations = 0
        self.replans = 0
        self.min_gap: float | None = None
        self._gap_lock = threading.Lock()
        members = [FleetMember(v.name, v.start, tuple(v.goals), v.start_heading, v.vehicle) for v in mission.fleet]
        self.plan = self._plan(members)  # before any link: a fleet that cannot be planned is said so at once
        self.first = self.plan

    def _plan(self, members: list[FleetMember]) -> FleetPlan:
        plan = plan_fleet(self.known_now, self.mission.grid.resolution, members,
                          connectivity=self.settings.connectivity, gap_m=GAP_M, max_s=self.plan_budget_s)
        self.planning_ms += plan.planning_s * 1000.0
        self.graph = action_graph(plan, GAP_M)
        return plan

    def replan(self, epoch: int, stops: list[RoverStop]) -> Replanned:
        """The fleet planned again from where every rover stopped, on what all of them know. Epoch 0 is the
        start: planned again only where a vehicle drives otherwise than the mission says. When the goals of
        go-tos leave the fleet no plan, those go-tos are refused: planned with the goals the rovers had."""
        for stop in stops:
            self.known_now |= stop.known
        members = [FleetMember(v.name, s.cell, tuple(s.goals), s.heading, s.vehicle)
                   for v, s in zip(self.mission.fleet, stops, strict=True)]
        refused, why = frozenset[int](), ""
        if epoch > 0:
            self.replans += 1
            try:
                self.plan = self._plan(members)
            except NoRouteError as err:
                refused = frozenset(i for i, s in enumerate(stops) if s.instead is not None)
                if not refused:
                    raise
                why = str(err)
                self.plan = self._plan([m if s.instead is None else replace(m, goals=tuple(s.instead))
                                        for m, s in zip(members, stops, strict=True)])
        elif any(m.vehicle != v.vehicle or tuple(m.start) != tuple(v.start)
                 for m, v in zip(members, self.mission.fleet, strict=True)):
            self.plan = self.first = self._plan(members)
        return Replanned(self.plan, self.graph, self.known_now.copy(), refused, why)

    def end_conflict(self, rover: int, cell: tuple[int, int]) -> str | None:
        """Why `rover` cannot end at `cell` with the others where the fleet's plan leaves them, or None."""
        res = self.mission.grid.resolution
        moves = neighbourhood(self.settings.connectivity)
        for j, route in enumerate(self.plan.routes):
            end = route.cells[-1]
            need = conflict_cells(self.radii[rover] + self.radii[j], GAP_M, res, moves)
            if j != rover and math.dist(cell, end) < need:
                return (f"{self.board.names[j]} stays at {end.tolist()}, {math.dist(cell, end) * res:.2f} m from "
                        f"{list(cell)}: two rovers cannot both stay there (they need {need * res:.2f} m)")
        return None

    def count_violation(self) -> None:
        with self._gap_lock:
            self.violations += 1

    def least_gap(self, gap: float) -> None:
        with self._gap_lock:
            self.min_gap = gap if self.min_gap is None else min(self.min_gap, gap)


class FleetCrew:
    """A thread per rover of `fleet`: each opens its link (`link(i)`: connection and vehicle), makes its
    FleetRover (`make(i, conn, vehicle)`) and runs `job` on it (its result kept in `results`). The first
    error stops every rover (each HOLDs) and is kept in `errors`; a rover stopped keeps its link's time
    granted until all have, else a lock-stepped fleet's clock would stop under the others."""

    def __init__(self, fleet: Fleet, link: Callable[[int], tuple[Any, Any]],
                 make: Callable[[int, Any, Any], FleetRover], job: Callable[[FleetRover], Any],
                 alive: Callable[[], bool]) -> None:
        self.fleet, self.link, self.make, self.job, self.alive = fleet, link, make, job, alive
        n = len(fleet.board.names)
        self.rovers: list[FleetRover | None] = [None] * n
        self.results: list[Any] = [None] * n
        self.errors: list[BaseException | None] = [None] * n
        self.threads = [threading.Thread(target=self._one, args=(i,), name=f"rover-{name}", daemon=True)
                        for i, name in enumerate(fleet.board.names)]

    def start(self) -> None:
        for t in self.threads:
            t.start()

    def running(self) -> bool:
        return any(t.is_alive() for t in self.threads)

    def join(self, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        for t in self.threads:
            t.join(max(deadline - time.monotonic(), 0.0))

    def first_error(self) -> BaseException | None:
        """The error that stopped the fleet: the rover's that had it first, else any."""
        by = self.fleet.board.failed_by
        return self.errors[by] if by is not None else next((e for e in self.errors if e is not None), None)

    def _one(self, i: int) -> None:
        board = self.fleet.board
        name = board.names[i]
        conn = None
        try:
            conn, vehicle = self.link(i)
            rover = self.rovers[i] = self.make(i, conn, vehicle)
            self.results[i] = self.job(rover)
        except BaseException as e:  # raised again by the caller, once every rover has stopped
            self.errors[i] = e
            if not isinstance(e, FleetStopped):
                board.fail(f"{name}: {e}", i)
            rover = self.rovers[i]
            if rover is not None and self.alive():  # (a simulator gone answers no HOLD)
                rover.hold()
            with board.lock:
                board.finished.add(i)
            while conn is not None and len(board.finished) < len(board.names) and self.alive():
                conn.recv_match(blocking=True, timeout=STANDBY_S)
        finally:
            if conn is not None:
                conn.close()


def drive_fleet(mission: Mission, mission_path: Path, settings: PlannerSettings, known: str, log: RunLog,
                options: DriveOptions = DriveOptions(), show: Callable[[str], None] | None = None) -> FleetSummary:
    """Plan the fleet, start the bundled simulator with every rover of it (or reach them at
    `options.connect_url`: one connection per rover in the mission's order, comma-separated), and drive each
    to its last goal in the order of the plan; raises the first rover's error (every rover is told to HOLD)."""
    wall0 = time.monotonic()
    urls = options.connect_url.split(",") if options.connect_url else []
    stepped = options.lockstep if urls else options.speedup is None
    fleet = Fleet(mission, known_grid(mission, known), settings, stepped)
    n = len(mission.fleet)
    log.event("fleet_plan", "info", f"fleet of {n} planned ({fleet.plan.method}) in {fleet.planning_ms:.0f} ms: sum "
              f"{fleet.plan.sum_s:.1f} s, makespan {fleet.plan.makespan_s:.1f} s, lower bound "
              f"{fleet.plan.lower_bound_s:.1f} s, {fleet.graph.edges} dependencies",
              sum_s=fleet.plan.sum_s, makespan_s=fleet.plan.makespan_s, lower_bound_s=fleet.plan.lower_bound_s)
    if log.recorder is not None:  # which link is whose, for `replay` to summarise each rover
        log.recorder.metadata("fleet", {v.name: f"vehicle{v.sysid}" for v in mission.fleet})
    sitl = None if urls else SitlProcess(mission_path, options.speedup, list(options.sitl_args),
                                         signing_key=options.signing_key, vehicles=n)
    wait_s = options.wait_s if sitl is None else max(options.wait_s, STARTED_SIMULATOR_WAIT_S)

    def alive() -> bool:
        return sitl is None or sitl.exited() is None

    out = show or progress_line
    status = [""] * n
    lock = threading.Lock()

    def shown(i: int) -> Callable[[str], None]:
        """Rover i's lines, each once and with its name; its progress goes into the fleet's one line."""
        def say(text: str) -> None:
            with lock:
                if text.endswith("\n"):
                    name = mission.fleet[i].name
                    out(text if text.startswith(f"{name}:") else f"{name}: {text}")
                else:
                    status[i] = text
        return say

    def link(i: int) -> tuple[Any, Any]:
        return vehicle_link(urls[i], options.gcs_sysid, wait_s, log.recorder, options.signing_key, stepped, alive,
                            name=f"vehicle{mission.fleet[i].sysid}")

    def make(i: int, conn: Any, vehicle: Any) -> FleetRover:
        return FleetRover(i, fleet, conn, vehicle, mission.rover(i), settings, timeout_s=options.timeout_s,
                          alive=alive, show=shown(i), log=RunLog(log.recorder, mission.rover(i), mission.fleet[i].name),
                          ready_timeout_s=options.ready_timeout_s, arm_timeout_s=options.arm_timeout_s)

    crew = FleetCrew(fleet, link, make, FleetRover.drive, alive)
    try:
        if sitl is not None:
            sitl.wait_ready()
            if len(sitl.urls) < n:
                sitl.stop()
                raise LinkLostError(f"the simulator did not start its {n} rovers: {sitl.error()}")
            urls = sitl.urls
        crew.start()
        while crew.running():
            crew.join(0.5)
            with lock:
                out("  ".join(x for x in status if x))
    except BaseException as e:  # Ctrl-C (or anything else here): every rover HOLDs before we go
        fleet.board.fail("interrupted (Ctrl-C)" if isinstance(e, KeyboardInterrupt) else str(e))
        crew.join(10.0)
        if not isinstance(e, KeyboardInterrupt):
            raise
        log.event("interrupted", "warning", "interrupted (Ctrl-C); every rover is told to HOLD")
        raise
    finally:
        if sitl is not None:
            sitl.stop()
    first = crew.first_error()
    if first is not None and sitl is not None and sitl.exited() not in (None, 0):
        first = LinkLostError(f"the simulator exited with code {sitl.exited()}: {sitl.error()}")
    if first is not None:
        log.event("error", "error", str(first))
        raise first
    done = [s for s in crew.results if s is not None]
    if len(done) < n:
        raise LinkLostError("the fleet's drive ended with rovers unaccounted for")
    result = FleetSummary([v.name for v in mission.fleet], done, [r.waits_s for r in crew.rovers if r is not None],
                          fleet.first.sum_s, fleet.first.lower_bound_s, fleet.planning_ms,
                          fleet.replans, fleet.violations, fleet.min_gap,
                          time.monotonic() - wall0)
    log.event("done", "info", f"fleet done: makespan {result.makespan_s:.1f} s, sum {result.sum_s:.1f} s")
    return result
