"""`rover-planner serve`: the planner beside a ground station, between it and the vehicle.

Every MAVLink frame is routed unchanged both ways (the bytes as they came, so the GCS
sees the vehicle as usual; one addressed to a ground station only to the link it was
seen on, as MAVLink routing has it), except a go-to: MAV_CMD_DO_REPOSITION (COMMAND_INT or
COMMAND_LONG) or SET_POSITION_TARGET_GLOBAL_INT. For those the service plans a route on
its map from the rover's position to that point, uploads it as the mission, switches
to AUTO, tells the GCS with STATUSTEXT ("route: 12 waypoints, 3 turns, 41.2 m") and
answers the command with COMMAND_ACK, both in the vehicle's name; then it keeps
replanning from the rover's lidar reports as `run` does. It speaks to the vehicle as
sysid 255, component 191 (onboard computer), so the vehicle's mission-protocol replies
to it are told apart from the GCS's and not forwarded.

The ground stations' side (their links, rate limits, routing back to them, what is said
in the vehicle's name) is ground_stations.py's, shared with a fleet's service. The ground
stations are served whatever the vehicle link waits for: a go-to's upload (or a
replan's) polls them from the vehicle link's hooks, so their heartbeats still reach the
vehicle (no GCS failsafe in a long lossy upload); a go-to arriving meanwhile waits
until the one in hand is done.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import PlanningError, RoverPlannerError
from rover_planner.mavlink.signing import sign_connection
from rover_planner.mavlink.vehicle_commands import Vehicle, connect, request_message, wait_vehicle
from rover_planner.mavlink.vehicle_status import status_watch
from rover_planner.mission.schema import Mission
from rover_planner.operations.ground_stations import (
    BATCH,
    SERVICE_COMPID,
    GroundStations,
    VehicleVoice,
    goto_cell,
    is_goto,
    to_vehicle,
)
from rover_planner.operations.mission_runner import MissionRun, known_grid
from rover_planner.planning.route import route_metrics
from rover_planner.telemetry.run_log import RunLog


class PlannerService:
    """Routes MAVLink between `vehicle_url` and `gcs_urls`, planning the go-tos it intercepts."""

    def __init__(self, mission: Mission, vehicle_url: str, gcs_urls: list[str], known: str = "map",
                 sysid: int = 255, wait_s: float = 10.0, log: RunLog | None = None,
                 signing_key: bytes | None = None, sign_gcs: bool = False,
                 allowed_gcs: frozenset[int] | None = None, ready_timeout_s: float = 60.0,
                 arm_timeout_s: float = 60.0) -> None:
        self.mission = mission
        self.signed = signing_key is not None
        log = log or RunLog(None, mission)
        self.vehicle_conn = connect(vehicle_url, sysid, SERVICE_COMPID, option="--vehicle")  # MAVLink 2 for all links
        if signing_key is not None:
            sign_connection(self.vehicle_conn, signing_key)
        self.stations = GroundStations(gcs_urls, self._from_gcs, lambda text, _msg: self._status(
            (mavlink.MAV_SEVERITY_WARNING, text)), sysid, log.recorder, signing_key if sign_gcs else None,
            allowed_gcs)
        if log.recorder is not None:
            log.recorder.attach(self.vehicle_conn, "vehicle", vehicle_url, remote="vehicle")
        self.vehicle_conn.message_hooks.append(self.stations.forward)
        self.gotos: list[Any] = []  # go-to requests, handled by the loop one at a time
        self._waiting = True  # the loop is not reading the GCS links itself: the hooks do (set up, uploads)
        self._served = 0.0  # when the GCS links were last read from a hook
        status_watch(self.vehicle_conn)
        self.vehicle: Vehicle = wait_vehicle(self.vehicle_conn, wait_s)
        request_message(self.vehicle_conn, self.vehicle, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        # What we say in the vehicle's name is signed as well when the GCS links are.
        self.voice = VehicleVoice(self.stations, self.vehicle.sysid, self.vehicle.compid,
                                  signing_key if sign_gcs else None)
        self.follower = MissionRun(self.vehicle_conn, self.vehicle, replace(mission, goals=[]), mission.planner,
                                   known_grid(mission, known), show=self._tell, log=log,
                                   ready_timeout_s=ready_timeout_s, arm_timeout_s=arm_timeout_s)
        log.grid(self.follower.known, now=True)
        # While an upload or a command waits on the vehicle link, the ground stations are read from its hooks.
        self.vehicle_conn.message_hooks.append(lambda conn, msg: self._serve_gcs_meanwhile())
        self.vehicle_conn.idle_hooks.append(lambda conn: self._serve_gcs_meanwhile())
        self.follower.prepare()
        self.stopped = False

    def stop(self) -> None:
        self.stopped = True

    def run(self) -> None:
        """Route and plan until `stop()`."""
        while not self.stopped:
            busy = False
            self._waiting = False  # the GCS links get their own turn below
            for _ in range(BATCH):
                if self.vehicle_conn.recv_msg() is None:  # each is observed by the follower's message hook
                    break
                busy = True
            self._waiting = True  # acting may upload or command: the hooks serve the GCS links meanwhile
            self.follower.act()
            while self.gotos:
                self._goto(self.gotos.pop(0))
            busy |= self.stations.serve()
            if not busy:
                time.sleep(0.002)

    def _serve_gcs_meanwhile(self) -> None:
        """From the vehicle link's hooks, while an upload or command waits: the GCS links every 10 ms."""
        now = time.monotonic()
        if self._waiting and now - self._served >= 0.01:
            self._served = now
            self.stations.serve()

    def _from_gcs(self, msg: Any) -> None:
        if getattr(msg, "target_system", 0) in (0, self.vehicle.sysid) and is_goto(msg):
            self.gotos.append(msg)
            return
        to_vehicle(self.vehicle_conn, msg, self.signed)

    def _goto(self, msg: Any) -> None:
        """Plan, upload and answer one go-to request."""
        command = msg.get_type() != "SET_POSITION_TARGET_GLOBAL_INT"
        if command and self.vehicle_conn.status_watch.of(self.vehicle.sysid).waiting_for(
                self.vehicle.ardupilot) is not None:
            # Planning waits for the vehicle to be ready: tell the GCS it is in hand, so it does not resend.
            self.voice.ack(msg, mavlink.MAV_RESULT_IN_PROGRESS)
        self.voice.reply(msg, *self.goto(msg))

    def goto(self, msg: Any) -> tuple[int, tuple[int, str]]:
        """Plan to where go-to `msg` asks, upload, AUTO: the MAV_RESULT for the GCS, and what to tell it."""
        warn = mavlink.MAV_SEVERITY_WARNING
        cell = goto_cell(self.mission, msg)
        if isinstance(cell, str):
            return mavlink.MAV_RESULT_DENIED, (warn, cell)
        f = self.follower
        try:
            f.go_to([cell])
        except PlanningError as err:
            return mavlink.MAV_RESULT_FAILED, (warn, f"no route: {err}")
        except RoverPlannerError as err:  # the vehicle's refusal, in its own words: the whole of it
            return mavlink.MAV_RESULT_FAILED, (warn, f"go-to failed: {err}")
        assert f.route is not None
        m = route_metrics(f.route.cells, self.mission.grid.resolution, 0.0, f.heading)
        text = f"route: {len(f.route.marks) - 1} waypoints, {m.turns} turns, {m.length_m:.1f} m"
        return mavlink.MAV_RESULT_ACCEPTED, (mavlink.MAV_SEVERITY_INFO, text)

    def _status(self, text: tuple[int, str]) -> None:
        self.voice.status(text)

    def _tell(self, text: str) -> None:
        """What the follower would show on a terminal goes to the ground stations (a long wait, a violation)."""
        self._status((mavlink.MAV_SEVERITY_INFO, text.strip()))

    def close(self) -> None:
        self.follower.log.grid(self.follower.known, now=True)
        self.vehicle_conn.close()
        self.stations.close()

