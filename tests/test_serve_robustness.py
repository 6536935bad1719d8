"""`serve` under load: ground stations are served while a go-to uploads, and a flooding one is limited."""

from __future__ import annotations

import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import replace

from conftest import MISSIONS
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import FLOODER, command, in_thread, send_goto, simulator_thread, wall_mission

from rover_planner.mavlink.lockstep import LockStep
from rover_planner.mavlink.rate_limit import RateLimit
from rover_planner.mavlink.vehicle_commands import connect, wait_vehicle
from rover_planner.mission.schema import Mission, load_mission
from rover_planner.operations.mission_runner import MissionRun
from rover_planner.operations.service import PlannerService
from rover_planner.operations.sitl_process import SitlProcess, free_udp_port
from sitl_stub.link import Impairment
from sitl_stub.sim import Simulator


@contextmanager
def serving(mission: Mission, sim: Simulator, gcs_ports: list[int],
            limit: RateLimit | None = None) -> Iterator[PlannerService]:
    """The service in a thread between the stub and ground-station links on `gcs_ports`."""
    service = PlannerService(mission, f"udpout:127.0.0.1:{sim.link.address[1]}",
                             [f"udpin:127.0.0.1:{p}" for p in gcs_ports])
    if limit is not None:
        service.stations.limit = limit
    with in_thread(service.run, service.stop, service.close):
        yield service


def ground_station(port: int, sysid: int) -> mavutil.mavfile:
    """A GCS on the service's link at `port`, once the vehicle's heartbeat comes through."""
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=sysid, source_component=190,
                                     dialect="ardupilotmega")
    deadline = time.monotonic() + 20
    while gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.3) is None:
        gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert time.monotonic() < deadline, "no vehicle heartbeat through serve"
    return gcs


def test_gcs_heartbeats_reach_the_vehicle_while_a_goto_uploads():
    # 250 ms each way: the go-to's upload takes seconds, longer than FS_TIMEOUT (1.5 s). The vehicle
    # listens for this GCS (SYSID_MYGCS 245, not the service's 255) with its failsafe on.
    mission = wall_mission()
    with simulator_thread(mission, speedup=10.0, impairment=Impairment(latency_ms=250)) as sim:
        sim.params.set("SYSID_MYGCS", 245)
        sim.params.set("FS_GCS_ENABLE", 1)
        port = free_udp_port()
        with serving(mission, sim, [port]):
            gcs = ground_station(port, 245)
            try:
                assert command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
                sent = time.monotonic()
                send_goto(gcs, mission, 10.25, 8.25)
                ack, worst_gap, beat = None, 0.0, 0.0
                while ack is None and time.monotonic() - sent < 30:
                    now = time.monotonic()
                    if now - beat >= 0.1:
                        gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                        beat = now
                    if sim.gcs_heard is not None:
                        worst_gap = max(worst_gap, now - sim.gcs_heard)
                    ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.05,
                                         condition=f"COMMAND_ACK.command=={mavlink.MAV_CMD_DO_REPOSITION}")
                took = time.monotonic() - sent
            finally:
                gcs.close()
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert took > 1.5  # the upload was slow enough for the failsafe to fire, had the heartbeats paused
    assert worst_gap < 1.0 and not sim.gcs_failsafe


def test_a_flooding_ground_station_is_limited_and_the_others_still_served():
    # The limit is lowered to 2,000 frames/s here: how many frames a second Python parses from one
    # socket depends on the machine, and at PEER_RATE the parsing, not the limit, may be what gives.
    mission = wall_mission()
    with simulator_thread(mission, speedup=10.0) as sim:
        flooded, honest = free_udp_port(), free_udp_port()
        with serving(mission, sim, [flooded, honest], RateLimit(rate=2000.0, burst=1000)) as service:
            gcs = ground_station(honest, 255)
            assert command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
            flood = subprocess.Popen([sys.executable, "-c", FLOODER, str(flooded), "5"], stdout=subprocess.PIPE,
                                     text=True)
            try:
                ack, texts, asked, misrouted = None, [], None, 0
                start = time.monotonic()
                while (ack is None or not texts) and time.monotonic() - start < 20:
                    if asked is None and time.monotonic() - start > 1.0:  # the flood is on: a go-to
                        send_goto(gcs, mission, 10.25, 8.25)
                        asked = time.monotonic()
                    msg = gcs.recv_match(blocking=True, timeout=0.1)
                    if msg is not None and getattr(msg, "target_system", None) == 66:
                        misrouted += 1
                    if msg is None or msg.get_type() not in ("COMMAND_ACK", "STATUSTEXT"):
                        continue
                    if msg.get_type() == "STATUSTEXT":
                        texts += [msg.text] if msg.text.startswith("flood") else []
                    elif msg.command == mavlink.MAV_CMD_DO_REPOSITION:
                        ack = msg
                sent = int(flood.communicate(timeout=30)[0])
            finally:
                if flood.poll() is None:
                    flood.kill()
                    flood.wait(timeout=10)
                gcs.close()
            dropped = dict(service.stations.limit.dropped)
    assert sent > 50_000  # the flood really was one
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED
    assert texts == ["flood on gcs link 0: frames dropped"]  # once
    assert dropped.get(0, 0) > 0 and 1 not in dropped  # only the flooding link lost frames
    assert misrouted == 0  # the vehicle's answers to the flooder (sysid 66) went to its link alone


@contextmanager
def first_goal_driven() -> Iterator[tuple[mavutil.mavfile, MissionRun]]:
    """A lock-stepped stub of paper_setup1 whose rover a MissionRun, driving goal after goal as serve and the
    soak do, has driven to its first goal; the link and the simulator closed on leaving."""
    mission = load_mission(MISSIONS / "paper_setup1.yaml")
    sitl = SitlProcess(MISSIONS / "paper_setup1.yaml", None)
    conn = connect(sitl.url)
    try:
        LockStep(conn)
        vehicle = wait_vehicle(conn, 20)
        run = MissionRun(conn, vehicle, replace(mission, goals=[]), mission.planner, mission.grid.blocked,
                         show=lambda text: None, timeout_s=120)
        run.prepare()
        run.go_to([(7, 0)])  # waits for the booting vehicle, arms it
        assert run.follow(60)
        yield conn, run
    finally:
        conn.close()
        sitl.stop()


def test_a_rover_waiting_for_its_next_mission_has_not_stalled():
    """Goal after goal, as serve and the soak drive it: between a mission the vehicle completed and the
    next one started (an upload over a lossy link takes seconds), the rover holds still in AUTO. That is
    waiting, not pushing against something unseen: no collision, and the next goal is driven. (The soak
    counted one at most goals it reached before this was told apart.) Lock-stepped: simulated seconds."""
    with first_goal_driven() as (conn, run):
        run.goals = [(0, 9)]  # the next goal is known, its mission not yet started: wait 5 s of the vehicle's time
        waited_from = run.sim_time_s
        while run.sim_time_s - waited_from < 5.0:
            conn.recv_match(blocking=True, timeout=1.0)
        run.go_to([(0, 9)])
        assert run.follow(60)
        run.go_to([(0, 9)])  # where it stands: a route of no waypoints, the goal reached as it is
        assert run.follow(60)
    assert run.summary.collisions == 0 and run.summary.waypoints_reached[-1] == (0, 9)


def test_progress_reported_for_the_mission_being_replaced_is_not_the_new_routes():
    """While a new route goes up, the vehicle still runs (and reports) the old mission. Its MISSION_CURRENT
    must not be read as progress along the new route: the soak crashed on a lidar report that looked for
    obstacles ahead from the old mission's item 4 on a new route of 3. Lock-stepped: simulated seconds."""
    with first_goal_driven() as (_, run):
        pass
    items = len(run.route.marks) - 1
    as_vehicle = mavlink.MAVLink(None, srcSystem=run.vehicle.sysid, srcComponent=1)

    def heard(seq: int, total: int) -> None:
        msg = mavlink.MAVLink_mission_current_message(seq, total, mavlink.MISSION_STATE_ACTIVE, 1)
        run.observe(as_vehicle.decode(bytearray(msg.pack(as_vehicle))))

    run.current = 1
    heard(items + 3, items + 5)  # another mission's progress
    assert run.current == 1
    heard(items, items)  # this route's
    assert run.current == items
    heard(items + 3, 0)  # a vehicle that does not say how many items it holds, ahead of this route's end
    assert run.current == items + 3
    run.inflated[:] = True  # everything ahead blocked: the distance to it is from the last leg's start
    assert run._blocked_ahead_m() < 1e9
