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

Each link gets at most BATCH messages per turn of the loop, and a ground station at most
PEER_RATE a second (the rest is dropped, not forwarded, and reported once), so a flood
from one station neither starves the vehicle link nor reaches the vehicle. The ground
stations are served whatever the vehicle link waits for: a go-to's upload (or a
replan's) polls them from the vehicle link's hooks, so their heartbeats still reach the
vehicle (no GCS failsafe in a long lossy upload); a go-to arriving meanwhile waits
until the one in hand is done.
"""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import PlanningError, RoverPlannerError
from rover_planner.mavlink.rate_limit import RateLimit
from rover_planner.mavlink.signing import sign_connection, signing_timestamp
from rover_planner.mavlink.vehicle_commands import Vehicle, connect, request_message, wait_vehicle
from rover_planner.mavlink.vehicle_status import status_watch, statustext_chunks
from rover_planner.mission.geo import GeoPoint, geo_to_enu
from rover_planner.mission.schema import Mission
from rover_planner.operations.mission_runner import MissionRun, known_grid
from rover_planner.planning.route import route_metrics
from rover_planner.telemetry.run_log import RunLog

SERVICE_COMPID = mavlink.MAV_COMP_ID_ONBOARD_COMPUTER
GOTO_COMMANDS = {mavlink.MAV_CMD_DO_REPOSITION}
BATCH = 500  # messages read from one link before the next link's turn


class PlannerService:
    """Routes MAVLink between `vehicle_url` and `gcs_urls`, planning the go-tos it intercepts."""

    def __init__(self, mission: Mission, vehicle_url: str, gcs_urls: list[str], known: str = "map",
                 sysid: int = 255, wait_s: float = 10.0, log: RunLog | None = None,
                 signing_key: bytes | None = None, sign_gcs: bool = False,
                 allowed_gcs: frozenset[int] | None = None, ready_timeout_s: float = 60.0,
                 arm_timeout_s: float = 60.0) -> None:
        self.mission = mission
        self.signed = signing_key is not None
        self.allowed_gcs = allowed_gcs  # None: every ground station may command the vehicle through us
        self.ignored: dict[int, int] = {}
        self._text_id = 0  # STATUSTEXT id of the last text sent in chunks
        self.limit = RateLimit()  # per GCS link
        log = log or RunLog(None, mission)
        self.vehicle_conn = connect(vehicle_url, sysid, SERVICE_COMPID, option="--vehicle")  # MAVLink 2 for all links
        if signing_key is not None:
            sign_connection(self.vehicle_conn, signing_key)
        self.gcs = [connect(url, sysid, SERVICE_COMPID, option="--gcs") for url in gcs_urls]
        if signing_key is not None and sign_gcs:  # the GCS links signed too: unsigned commands are dropped
            for g in self.gcs:
                sign_connection(g, signing_key)
        if log.recorder is not None:
            log.recorder.attach(self.vehicle_conn, "vehicle", vehicle_url, remote="vehicle")
            for i, (url, g) in enumerate(zip(gcs_urls, self.gcs, strict=True)):
                log.recorder.attach(g, f"gcs{i}", url, remote="gcs")
        self.vehicle_conn.message_hooks.append(self._to_gcs)
        self.gotos: list[Any] = []  # go-to requests, handled by the loop one at a time
        # MAVLink routing: a frame addressed to a system goes only to the GCS link it was last seen on
        # (broadcasts, and systems not seen yet, to all), so one station's replies do not flood the others.
        self.seen_on: dict[int, int] = {}
        self._serving = False  # reading the GCS links (never re-entered from a hook)
        self._waiting = True  # the loop is not reading the GCS links itself: the hooks do (set up, uploads)
        self._served = 0.0  # when the GCS links were last read from a hook
        status_watch(self.vehicle_conn)
        self.vehicle: Vehicle = wait_vehicle(self.vehicle_conn, wait_s)
        request_message(self.vehicle_conn, self.vehicle, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        self.as_vehicle = mavlink.MAVLink(None, srcSystem=self.vehicle.sysid, srcComponent=self.vehicle.compid)
        if signing_key is not None and sign_gcs:  # what we say in the vehicle's name is signed as well
            sig = self.as_vehicle.signing
            sig.secret_key, sig.sign_outgoing, sig.timestamp = signing_key, True, signing_timestamp()
        self.follower = MissionRun(self.vehicle_conn, self.vehicle, replace(mission, goals=[]), mission.planner,
                                   known_grid(mission, known), show=self._tell, log=log,
                                   ready_timeout_s=ready_timeout_s, arm_timeout_s=arm_timeout_s)
        log.grid(self.follower.known, now=True)
        # While an upload or a command waits on the vehicle link, the ground stations are read from its hooks.
        self.vehicle_conn.message_hooks.append(lambda conn, msg: self._serve_gcs_meanwhile())
        self.vehicle_conn.idle_hooks.append(lambda conn: self._serve_gcs_meanwhile())
        self.follower.prepare()
        self.stopped = False

    def _to_gcs(self, conn: Any, msg: Any) -> None:
        """Message hook on the vehicle link: forward every frame, except replies meant for us."""
        if msg.get_type() == "BAD_DATA":
            return
        if getattr(msg, "target_component", None) == SERVICE_COMPID and getattr(msg, "target_system", 0) in (
                0, conn.mav.srcSystem):
            return
        data = msg.get_msgbuf()
        link = self.seen_on.get(getattr(msg, "target_system", 0) or -1)
        for g in self.gcs if link is None else [self.gcs[link]]:
            g.write(data)

    def _say(self, msg: Any) -> None:
        """Send to every GCS in the vehicle's name."""
        data = msg.pack(self.as_vehicle)
        self.as_vehicle.seq = (self.as_vehicle.seq + 1) % 256
        for g in self.gcs:
            g.write(data)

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
            busy |= self._serve_gcs()
            if not busy:
                time.sleep(0.002)

    def _serve_gcs(self) -> bool:
        """Read each GCS link (BATCH messages at most) and route what came; whether anything did."""
        if self._serving:
            return False
        self._serving = True
        busy = False
        try:
            for i, g in enumerate(self.gcs):
                for _ in range(BATCH):
                    msg = g.recv_msg()
                    if msg is None:
                        break
                    busy = True
                    if self.limit.allow(i):
                        self.seen_on[msg.get_srcSystem()] = i
                        self._from_gcs(msg)
            while self.limit.new_offenders:
                self._status((mavlink.MAV_SEVERITY_WARNING,
                              f"flood on gcs link {self.limit.new_offenders.pop(0)}: frames dropped"))
        finally:
            self._serving = False
        return busy

    def _serve_gcs_meanwhile(self) -> None:
        """From the vehicle link's hooks, while an upload or command waits: the GCS links every 10 ms."""
        now = time.monotonic()
        if self._waiting and now - self._served >= 0.01:
            self._served = now
            self._serve_gcs()

    def _from_gcs(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        source = msg.get_srcSystem()
        if self.allowed_gcs is not None and source not in self.allowed_gcs and kind not in ("HEARTBEAT",
                                                                                              "RADIO_STATUS"):
            if source not in self.ignored:
                self._status((mavlink.MAV_SEVERITY_WARNING, f"sysid {source} not allowed to command"))
            self.ignored[source] = self.ignored.get(source, 0) + 1
            return  # (still recorded: the recorder's hook saw it arrive)
        target = getattr(msg, "target_system", 0)
        for_vehicle = target in (0, self.vehicle.sysid)
        if for_vehicle and (kind == "SET_POSITION_TARGET_GLOBAL_INT" or (
                kind in ("COMMAND_INT", "COMMAND_LONG") and msg.command in GOTO_COMMANDS)):
            self.gotos.append(msg)
            return
        self._to_vehicle(msg)

    def _goto(self, msg: Any) -> None:
        """Plan, upload and answer one go-to request."""
        kind = msg.get_type()
        if kind == "SET_POSITION_TARGET_GLOBAL_INT":
            self._status(self.goto(msg.lat_int / 1e7, msg.lon_int / 1e7)[1])
            return
        lat, lon = (msg.x / 1e7, msg.y / 1e7) if kind == "COMMAND_INT" else (msg.param5, msg.param6)
        if self.vehicle_conn.status_watch.of(self.vehicle.sysid).waiting_for(self.vehicle.ardupilot) is not None:
            # Planning waits for the vehicle to be ready: tell the GCS it is in hand, so it does not resend.
            self._say(mavlink.MAVLink_command_ack_message(msg.command, mavlink.MAV_RESULT_IN_PROGRESS, 0, 0,
                                                          msg.get_srcSystem(), msg.get_srcComponent()))
        result, text = self.goto(lat, lon)
        # The ACK first, as the vehicle would answer, then what was planned.
        self._say(mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                      msg.get_srcComponent()))
        self._status(text)

    def _to_vehicle(self, msg: Any) -> None:
        """Forward a GCS frame: as it came, or, to a vehicle that wants signed frames, signed anew in the
        GCS's own name (its sysid and compid, so that the vehicle's answer still finds it)."""
        if not self.signed:
            self.vehicle_conn.write(msg.get_msgbuf())
            return
        mav = self.vehicle_conn.mav
        ours = mav.srcSystem, mav.srcComponent
        mav.srcSystem, mav.srcComponent = msg.get_srcSystem(), msg.get_srcComponent()
        try:
            data = msg.pack(mav)
        finally:
            mav.srcSystem, mav.srcComponent = ours
        mav.seq = (mav.seq + 1) % 256
        self.vehicle_conn.write(data)

    def goto(self, lat: float, lon: float) -> tuple[int, tuple[int, str]]:
        """Plan to (lat, lon), upload, AUTO: the MAV_RESULT for the GCS, and what to tell it."""
        warn = mavlink.MAV_SEVERITY_WARNING
        if not (math.isfinite(lat) and math.isfinite(lon)):
            return mavlink.MAV_RESULT_DENIED, (warn, "go-to without a position")
        e, n, _ = geo_to_enu(self.mission.origin, GeoPoint(lat, lon, self.mission.origin.alt))
        res = self.mission.grid.resolution
        cell = (int(e // res), int(n // res))
        if not self.mission.grid.contains(*cell):
            return mavlink.MAV_RESULT_DENIED, (warn, "go-to outside the planner's map")
        f = self.follower
        try:
            f.go_to([cell])
        except PlanningError as err:
            return mavlink.MAV_RESULT_FAILED, (warn, f"no route: {err}")
        except RoverPlannerError as err:  # the vehicle's refusal, in its own words: the whole of it
            return mavlink.MAV_RESULT_FAILED, (warn, f"go-to failed: {err}")
        assert f.route is not None
        m = route_metrics(f.route.cells, res, 0.0, f.heading)
        text = f"route: {len(f.route.marks) - 1} waypoints, {m.turns} turns, {m.length_m:.1f} m"
        return mavlink.MAV_RESULT_ACCEPTED, (mavlink.MAV_SEVERITY_INFO, text)

    def _status(self, text: tuple[int, str]) -> None:
        """STATUSTEXT to every GCS in the vehicle's name: a long text in chunks, as MAVLink 2 joins them."""
        severity, words = text
        chunks = statustext_chunks(words)
        self._text_id = self._text_id % 65535 + 1 if len(chunks) > 1 else 0
        for seq, chunk in enumerate(chunks):
            self._say(mavlink.MAVLink_statustext_message(severity, chunk, self._text_id, seq))

    def _tell(self, text: str) -> None:
        """What the follower would show on a terminal goes to the ground stations (a long wait, a violation)."""
        self._status((mavlink.MAV_SEVERITY_INFO, text.strip()))

    def close(self) -> None:
        self.follower.log.grid(self.follower.known, now=True)
        self.vehicle_conn.close()
        for g in self.gcs:
            g.close()

