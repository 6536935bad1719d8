"""`rover-planner serve FLEET.yaml`: the planner between ground stations and a fleet, each rover on its
own link, planning the go-tos addressed to any rover around the others.

Every frame is routed unchanged: what a rover says goes to the stations (to the one it is addressed to,
or to all: ground_stations.py), what a station says goes to the rover it is addressed to (target_system;
broadcasts and systems not in the fleet, to every rover whose link is up), except a go-to
(MAV_CMD_DO_REPOSITION or SET_POSITION_TARGET_GLOBAL_INT) addressed to a rover of the fleet. A go-to is
answered COMMAND_ACK IN_PROGRESS at once, in that rover's name (TEMPORARILY_REJECTED while its link is not
up; a resend of one waiting, from the same station to the same cell, is not taken twice); then the rover
takes it (fleet_drive.py's FleetRover, in its own thread, as `run` drives a fleet): FAILED at once when the
rover alone has no route there on what it knows; else every rover stops (HOLD, acknowledged) and the fleet
is planned again from where all stand, the others keeping their goals and the one asked given its new one
(a rover standing in the way may be moved, armed if it has not driven yet, and brought back); the fleet
drives the new plan in the order of its action dependency graph. The go-to is then answered ACCEPTED with
a STATUSTEXT of the route ("route: 6 waypoints, 2 turns, 14.5 m, 12.1 s with the fleet (1.3 s waiting for
others)"), or FAILED when the fleet has no plan with that goal (the fleet planned with the goals it had)
or the rover could not set off (it would not arm: its own words). A go-to with target_system 0 is
DENIED: a fleet's go-to names its rover. Lidar finds replan the fleet as in `run`.

Each vehicle link is written only by its rover's thread: the stations' frames for a rover wait in its
outbox (bounded; said once when it overflows), sent from its link's hooks. When the service stops, every
rover HOLDs (acknowledged): the fleet's order is the service's, and without it no rover may drive on; every
go-to not yet answered is answered FAILED. A rover's error (its link silent for the link timeout, a
vehicle that will not take its mission) stops the service the same way: the fleet's plan counts on every
rover.
"""

from __future__ import annotations

import time
from collections import deque
from collections.abc import Callable
from dataclasses import replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import LinkError, LinkLostError
from rover_planner.mavlink.vehicle_commands import Vehicle
from rover_planner.mission.schema import Mission
from rover_planner.operations.drive import vehicle_link
from rover_planner.operations.fleet_drive import Fleet, FleetCrew, FleetRover, GotoQueue
from rover_planner.operations.ground_stations import (
    SERVICE_COMPID,
    GroundStations,
    VehicleVoice,
    goto_cell,
    is_goto,
    to_vehicle,
)
from rover_planner.operations.mission_runner import known_grid
from rover_planner.telemetry.run_log import RunLog

OUTBOX = 10_000  # a rover's frames from the stations waiting for its thread (the oldest dropped beyond)
PLAN_BUDGET_S = 5.0  # seconds a fleet plan for a go-to may search (every rover HOLDs meanwhile)
STOPPED = "the service stopped"


class FleetService:
    """Routes MAVLink between the fleet's `vehicle_urls` (one per rover, in the mission's order) and
    `gcs_urls`, planning the go-tos addressed to any rover around the others (module docstring).

    Example (two stub rovers on ports P1 and P2, a station at S):
        service = FleetService(mission, ["udpout:127.0.0.1:P1", "udpout:127.0.0.1:P2"], ["udpin:127.0.0.1:S"])
        service.run()  # until service.stop(); then service.close()
    """

    def __init__(self, mission: Mission, vehicle_urls: list[str], gcs_urls: list[str], known: str = "map",
                 sysid: int = 255, wait_s: float = 10.0, log: RunLog | None = None,
                 signing_key: bytes | None = None, sign_gcs: bool = False,
                 allowed_gcs: frozenset[int] | None = None, ready_timeout_s: float = 60.0,
                 arm_timeout_s: float = 60.0) -> None:
        # Served, every rover stands where it is until a go-to gives it somewhere to go.
        self.mission = replace(mission, fleet=[replace(v, goals=[]) for v in mission.fleet])
        self.signed = signing_key is not None
        log = log or RunLog(None, mission)
        self.log = log
        gcs_key = signing_key if sign_gcs else None
        self.stations = GroundStations(gcs_urls, self._from_gcs, self._warn, sysid, log.recorder, gcs_key,
                                       allowed_gcs)
        self.voice = VehicleVoice(self.stations, sysid, SERVICE_COMPID, gcs_key)  # the service's own
        # Each rover's: its compid is its autopilot's until the vehicle says otherwise.
        self.voices = [VehicleVoice(self.stations, v.sysid, mavlink.MAV_COMP_ID_AUTOPILOT1, gcs_key)
                       for v in mission.fleet]
        self.by_sysid = {v.sysid: i for i, v in enumerate(mission.fleet)}
        self.outboxes: list[deque[Any]] = [deque(maxlen=OUTBOX) for _ in mission.fleet]
        self.overflowed: set[int] = set()  # rovers whose outbox was once full (said once)
        self.asked = [GotoQueue() for _ in mission.fleet]
        self.fleet = Fleet(self.mission, known_grid(mission, known), mission.planner, stepped=False)
        self.fleet.plan_budget_s = PLAN_BUDGET_S
        if log.recorder is not None:
            log.recorder.metadata("fleet", {v.name: f"vehicle{v.sysid}" for v in mission.fleet})

        def link(i: int) -> tuple[Any, Vehicle]:
            v = mission.fleet[i]
            try:
                conn, vehicle = vehicle_link(vehicle_urls[i], sysid, wait_s, log.recorder, signing_key,
                                             name=f"vehicle{v.sysid}", compid=SERVICE_COMPID, option="--vehicle")
            except LinkLostError as err:
                raise LinkLostError(f"--vehicle {vehicle_urls[i]} ({v.name}): {err}") from None
            if vehicle.sysid != v.sysid:
                conn.close()
                raise LinkError(f"--vehicle {vehicle_urls[i]}: vehicle {vehicle.sysid} answers, but {v.name} is "
                                f"sysid {v.sysid} (vehicles[{i}].sysid)")
            self.voices[i].mav.srcComponent = vehicle.compid
            conn.message_hooks.append(self.stations.forward)
            conn.message_hooks.append(lambda c, msg: self._flush(i, c))
            conn.idle_hooks.append(lambda c: self._flush(i, c))
            return conn, vehicle

        def make(i: int, conn: Any, vehicle: Vehicle) -> FleetRover:
            return FleetRover(i, self.fleet, conn, vehicle, self.mission.rover(i), mission.planner, self.asked[i],
                              self.voices[i].reply, show=self._teller(i),
                              log=RunLog(log.recorder, self.mission.rover(i), mission.fleet[i].name),
                              ready_timeout_s=ready_timeout_s, arm_timeout_s=arm_timeout_s)

        self.crew = FleetCrew(self.fleet, link, make, FleetRover.serve, lambda: True)
        self.crew.start()
        self.stopped = False

    @property
    def sysids(self) -> list[int]:
        return [v.sysid for v in self.mission.fleet]

    # --- the stations' side (the loop's thread) -------------------------------------------------------

    def _from_gcs(self, msg: Any) -> None:
        target = getattr(msg, "target_system", 0)
        i = self.by_sysid.get(target)
        if is_goto(msg) and target == 0:
            self.voice.reply(msg, mavlink.MAV_RESULT_DENIED, (mavlink.MAV_SEVERITY_WARNING,
                             f"a fleet go-to names its rover: {', '.join(map(str, self.sysids))}"))
            return
        warn = mavlink.MAV_SEVERITY_WARNING
        if is_goto(msg) and i is None:  # for no rover of ours: nobody else here would answer it
            self.voice.reply(msg, mavlink.MAV_RESULT_DENIED, (warn, f"no rover {target} in the fleet: "
                                                                    f"{', '.join(map(str, self.sysids))}"))
            return
        if is_goto(msg) and i is not None:
            cell = goto_cell(self.mission, msg)
            lost = [r.name for r in self.crew.rovers if r is not None and r.link_lost]
            if isinstance(cell, str):
                self.voices[i].reply(msg, mavlink.MAV_RESULT_DENIED, (warn, cell))
            elif self.crew.rovers[i] is None:
                self.voices[i].reply(msg, mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
                                     (warn, f"{self.mission.fleet[i].name} is not connected yet"))
            elif lost:  # the fleet is planned from where every rover stands: each must be heard
                self.voices[i].reply(msg, mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
                                     (warn, f"{', '.join(lost)}: link lost; the fleet waits for it"))
            elif self.asked[i].put(msg, cell) and msg.get_type() != "SET_POSITION_TARGET_GLOBAL_INT":
                self.voices[i].ack(msg, mavlink.MAV_RESULT_IN_PROGRESS)  # in hand: the fleet stops first
            return
        # Only to rovers whose link is up: what a station said before it could see a rover is not for it now.
        for j in [i] if i is not None else range(len(self.outboxes)):
            if self.crew.rovers[j] is None:
                continue
            box = self.outboxes[j]
            if len(box) == box.maxlen and j not in self.overflowed:
                self.overflowed.add(j)
                self.voices[j].status((warn, f"{self.mission.fleet[j].name}: frames from stations dropped, its "
                                             "link behind"))
            box.append(msg)

    def _warn(self, text: str, msg: Any) -> None:
        """A station refused or flooding: said in the name of the rover it addressed (the service's own else)."""
        i = self.by_sysid.get(getattr(msg, "target_system", 0) if msg is not None else 0)
        (self.voice if i is None else self.voices[i]).status((mavlink.MAV_SEVERITY_WARNING, text))

    def stop(self) -> None:
        self.stopped = True

    def run(self) -> None:
        """Route until `stop()` or a rover's error (`error()`); then every rover HOLDs."""
        board = self.fleet.board
        try:
            while not self.stopped and board.failed is None:
                if not self.stations.serve():
                    time.sleep(0.002)
        finally:
            board.fail(STOPPED)
            self.crew.join(15.0)
            # Every go-to asked gets its final answer (the command protocol's): those not done, FAILED.
            why = f"go-to not done: {board.failed if board.failed_by is not None else STOPPED}"
            for rover, voice in zip(self.crew.rovers, self.voices, strict=True):
                for msg in [] if rover is None else rover.asked.drain():
                    voice.reply(msg, mavlink.MAV_RESULT_FAILED, (mavlink.MAV_SEVERITY_WARNING, why))

    def error(self) -> BaseException | None:
        """The error that stopped the fleet, when a rover had one (not the service stopped)."""
        return self.crew.first_error() if self.fleet.board.failed_by is not None else None

    # --- each rover's side (its thread) -------------------------------------------------------------

    def _flush(self, i: int, conn: Any) -> None:
        box = self.outboxes[i]
        while box:
            to_vehicle(conn, box.popleft(), self.signed)

    def _teller(self, i: int) -> Callable[[str], None]:
        """What rover i would show on a terminal goes there with its name, and to the stations in its name (its
        progress line does not)."""
        name = self.mission.fleet[i].name

        def tell(text: str) -> None:
            if text.endswith("\n"):
                print(f"{name}: {text.strip()}", flush=True)
                self.voices[i].status((mavlink.MAV_SEVERITY_INFO, text.strip()))
        return tell

    def close(self) -> None:
        self.log.grid(self.fleet.known_now, now=True)
        self.stations.close()
