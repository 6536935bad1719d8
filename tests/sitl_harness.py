"""A running stub on a real loopback UDP port, and a pymavlink ground station talking to it."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.mission.geo import enu_to_geo
from rover_planner.mission.schema import Mission, parse_mission
from rover_planner.telemetry.log_reader import LogReader
from sitl_stub.link import Impairment, Link
from sitl_stub.sim import RATE_HZ, Requester, Simulator

WALL_MISSION = """
origin: {lat: -35.363262, lon: 149.165237, alt: 584.0}
map: {size: [40, 20], resolution: 0.5}
world:
  obstacles: [{rect: [[30, 0], [31, 19]]}]
start: [4, 10]
start_heading: 90
goal: [20, 10]
vehicle: {radius_m: 0.3, speed_m_s: 2.0, accel_m_s2: 1.0, pivot_rate_deg_s: 60, wp_radius_m: 0.3}
"""


# A flooder, run as `python -c FLOODER PORT SECONDS`: MISSION_REQUEST_INT and PARAM_REQUEST_LIST as fast
# as one process can send them to 127.0.0.1:PORT; prints how many it sent.
FLOODER = """
import socket, sys, time
from pymavlink.dialects.v20 import ardupilotmega as mavlink
mav = mavlink.MAVLink(None, srcSystem=66, srcComponent=190)
frames = [mavlink.MAVLink_mission_request_int_message(1, 1, 0, 0).pack(mav),
          mavlink.MAVLink_param_request_list_message(1, 1).pack(mav)]
sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
end, sent = time.monotonic() + float(sys.argv[2]), 0
while time.monotonic() < end:
    for _ in range(100):
        try:
            sock.sendto(frames[sent % 2], ("127.0.0.1", int(sys.argv[1])))
        except OSError:
            pass
        sent += 1
print(sent)
"""


# A stub with no boot phase and an EKF ready at once, for tests about something else than booting.
NO_BOOT: dict[str, float] = {"boot_s": 0.0, "ready_s": 0.0}


def wall_mission() -> Mission:
    """A 20 m x 10 m field with a hidden wall at x = 15 m; the rover starts at (2.25, 5.25) facing east."""
    return parse_mission(WALL_MISSION, "wall.yaml")


@contextmanager
def simulator_thread(mission: Mission, speedup: float = 20.0, impairment: Impairment = Impairment(),
                     seed: int = 1, signing_key: bytes | None = None,
                     gcs_sysids: frozenset[int] | None = None, **options: Any) -> Iterator[Simulator]:
    """The stub running in a thread on udpin:127.0.0.1:<free port> (its `link.address`); `options` go to
    Simulator (default: no boot phase, NO_BOOT)."""
    link = Link("udpin:127.0.0.1:0", 1, 1, impairment, seed, signing_key=signing_key)
    sim = Simulator(mission, link, speedup=speedup, gcs_sysids=gcs_sysids, **{**NO_BOOT, **options})
    with in_thread(sim.run, sim.stop, link.close):
        yield sim


@contextmanager
def in_thread(run: Callable[[], None], stop: Callable[[], None], close: Callable[[], None]) -> Iterator[None]:
    """`run` in a daemon thread until the block ends; then `stop`, a bounded join, and `close`."""
    thread = threading.Thread(target=run, daemon=True)
    thread.start()
    try:
        yield
    finally:
        stop()
        thread.join(timeout=10)
        close()


@contextmanager
def running_stub(mission: Mission, speedup: float = 20.0, impairment: Impairment = Impairment(),
                 seed: int = 1, **options: Any) -> Iterator[tuple[Simulator, Any]]:
    """The stub in a thread, and a connected GCS (sysid 255)."""
    with simulator_thread(mission, speedup, impairment, seed, **options) as sim:
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{sim.link.address[1]}", source_system=255,
                                         source_component=190, dialect="ardupilotmega")
        try:
            deadline = time.monotonic() + 10
            while gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2) is None:
                gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                assert time.monotonic() < deadline, "no HEARTBEAT from the stub"
            yield sim, gcs
        finally:
            gcs.close()


def wait_for(gcs: Any, kind: str | list[str], timeout: float = 10.0, condition=None) -> Any:
    """The next message of `kind` (and satisfying `condition`) within `timeout` wall seconds."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = gcs.recv_match(type=kind, blocking=True, timeout=min(0.5, max(0.01, deadline - time.monotonic())))
        if msg is not None and (condition is None or condition(msg)):
            return msg
    raise AssertionError(f"no {kind} within {timeout} s")


def command(gcs: Any, cmd: int, *params: float, timeout: float = 5.0) -> int:
    """COMMAND_LONG to the vehicle; the COMMAND_ACK result (resent until acknowledged)."""
    p = list(params) + [0.0] * (7 - len(params))
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        gcs.mav.command_long_send(1, 1, cmd, 0, *p)
        ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5,
                             condition=f"COMMAND_ACK.command=={cmd}")
        if ack is not None:
            return ack.result
    raise AssertionError(f"no COMMAND_ACK for command {cmd}")


def upload(gcs: Any, points: list[tuple[float, float]], timeout: float = 30.0, home=(0.0, 0.0)) -> int:
    """Upload home plus NAV_WAYPOINTs at `points` (lat, lon) as a GCS does, retrying on silence;
    returns the MISSION_ACK type."""
    items = [home, *points]
    deadline = time.monotonic() + timeout
    last = 0.0
    sent_last = False
    while time.monotonic() < deadline:
        if time.monotonic() - last > 1.5:
            gcs.mav.mission_count_send(1, 1, len(items), 0)
            last = time.monotonic()
        msg = gcs.recv_match(type=["MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK"], blocking=True,
                             timeout=0.3)
        if msg is None:
            continue
        last = time.monotonic()
        if msg.get_type() == "MISSION_ACK":
            if msg.type == mavlink.MAV_MISSION_INVALID_SEQUENCE:
                continue  # ArduPilot NAKs a duplicate item and carries on
            if msg.type == mavlink.MAV_MISSION_ERROR and sent_last:
                continue  # ArduPilot's answer to a late copy of the last item (its ACCEPTED came, or is lost)
            return msg.type
        lat, lon = items[msg.seq]
        frame = mavlink.MAV_FRAME_GLOBAL if msg.seq == 0 else mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        gcs.mav.mission_item_int_send(1, 1, msg.seq, frame, mavlink.MAV_CMD_NAV_WAYPOINT, 0, 1, 0, 0, 0, 0,
                                      round(lat * 1e7), round(lon * 1e7), 0.0, 0)
        sent_last |= msg.seq == len(items) - 1
    raise AssertionError("upload did not finish")


def download(gcs: Any, timeout: float = 30.0) -> list[Any]:
    """Download the mission (MISSION_REQUEST_LIST, then each item by MISSION_REQUEST_INT)."""
    deadline = time.monotonic() + timeout
    count = None
    while count is None:
        assert time.monotonic() < deadline, "no MISSION_COUNT"
        gcs.mav.mission_request_list_send(1, 1, 0)
        msg = gcs.recv_match(type="MISSION_COUNT", blocking=True, timeout=1.0)
        count = None if msg is None else msg.count
    items: dict[int, Any] = {}
    while len(items) < count:
        assert time.monotonic() < deadline, f"download stalled at {len(items)}/{count}"
        seq = next(s for s in range(count) if s not in items)
        gcs.mav.mission_request_int_send(1, 1, seq, 0)
        msg = gcs.recv_match(type="MISSION_ITEM_INT", blocking=True, timeout=1.0)
        if msg is not None:
            items[msg.seq] = msg
    gcs.mav.mission_ack_send(1, 1, mavlink.MAV_MISSION_ACCEPTED, 0)
    return [items[s] for s in range(count)]


# --- in-process: the simulator stepped directly, in simulated time ----------------------------

GCS = Requester(("127.0.0.1", 9), 255, 190)  # a ground station the in-process stub answers into the void


def load(sim: Simulator, items: list[tuple[int, float, float, float, float]]) -> None:
    """Upload (command, param1, param2, east, north) items after home, in-process."""
    sim.missions.handle(mavlink.MAVLink_mission_count_message(1, 1, len(items) + 1, 0), GCS)
    sim.missions.handle(mavlink.MAVLink_mission_item_int_message(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0), GCS)
    for seq, (cmd, p1, p2, e, n) in enumerate(items, start=1):
        p = enu_to_geo(sim.origin, e, n)
        frame = mavlink.MAV_FRAME_MISSION if cmd in (178, 194) else mavlink.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
        sim.missions.handle(mavlink.MAVLink_mission_item_int_message(
            1, 1, seq, frame, cmd, 0, 1, p1, p2, 0, 0, round(p.lat * 1e7), round(p.lon * 1e7), 0.0, 0), GCS)
    assert sim.missions.count == len(items) + 1


def run_until(sim: Simulator, done: Callable[[], bool], limit_s: float = 120.0) -> None:
    """Step the simulator until `done()` or `limit_s` simulated seconds; fails if not done."""
    while not done() and sim.t < limit_s:
        sim.step(1.0 / RATE_HZ)
    assert done(), f"not done after {sim.t:.1f} simulated s"


def event_kinds(log: Path) -> list[str]:
    """The planner's event kinds in `log` so far (an MCAP being written reads as one cut short)."""
    if not log.exists():
        return []
    return [json.loads(m.data)["kind"] for ch, m in LogReader(log).messages() if ch.topic == "/planner/events"]


def send_goto(gcs: Any, mission: Mission, east: float, north: float) -> None:
    """A ground station's go-to (DO_REPOSITION) to `east`, `north` metres from the mission's origin."""
    target = enu_to_geo(mission.origin, east, north)
    gcs.mav.command_int_send(1, 1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0,
                             float("nan"), round(target.lat * 1e7), round(target.lon * 1e7), 0.0)


@contextmanager
def serving(mission_file: Path, vehicle_port: int, *log: str, gcs_sysid: int = 255) -> Iterator[tuple[Any, Any]]:
    """`rover-planner serve` between the stub on `vehicle_port` and a pymavlink GCS (sysid `gcs_sysid`), once
    the GCS hears the vehicle through it; `log`: its --log/--no-log arguments (default --no-log). Ends with
    SIGTERM, a bounded wait (the process's returncode then tells how it stopped) and the GCS closed."""
    from rover_planner.operations.sitl_process import free_udp_port

    gcs_port = free_udp_port()
    service = subprocess.Popen([sys.executable, "-m", "rover_planner", "serve", "--mission", str(mission_file),
                                "--vehicle", f"udpout:127.0.0.1:{vehicle_port}", "--gcs",
                                f"udpin:127.0.0.1:{gcs_port}", *(log or ["--no-log"])],
                               stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs_port}", source_system=gcs_sysid, source_component=190,
                                     dialect="ardupilotmega")
    try:
        deadline = time.monotonic() + 60
        while gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5) is None:
            gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            assert time.monotonic() < deadline and service.poll() is None, "no vehicle heartbeat through serve"
        yield service, gcs
    finally:
        service.terminate()
        try:
            service.communicate(timeout=20)
        finally:
            if service.poll() is None:
                service.kill()
                service.wait(timeout=10)
        gcs.close()


def hears_ctrl_c() -> None:
    """A Popen preexec_fn: SIGINT handled as from a terminal. A shell starts background jobs with SIGINT
    ignored and a child inherits that, so a suite run in the background would otherwise test a planner that
    cannot hear Ctrl-C."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)
