"""The planner against a vehicle as strict as ArduPilot Rover (the stub's defaults: a boot phase, MISSION_REQUEST
for items, the current item kept across uploads, "Mission Complete" in AUTO, arming refused until it has a
position, no collision reports): what failed at first contact with the real ArduRover SITL. Each vehicle is
freshly booted and lock-stepped, so what the planner waits for is the vehicle's time, not the machine's."""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import WALL_MISSION, serving, simulator_thread, wall_mission

from rover_planner.mavlink.lockstep import LockStep
from rover_planner.mavlink.vehicle_commands import connect, wait_vehicle
from rover_planner.mavlink.vehicle_status import arm_when_ready, status_watch, wait_ready
from rover_planner.mission.geo import enu_to_geo
from rover_planner.telemetry.log_reader import LogReader
from sitl_stub.sim import AUTO

BOOTED = {"lockstep": True, "boot_s": 2.0, "ready_s": 5.0}  # the stub's own defaults, said out loud
TWO_GOALS = WALL_MISSION.replace("goal: [20, 10]", "goals: [[20, 10], [8, 10]]")


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rover_planner", *args], capture_output=True, text=True,
                          timeout=300)


def test_run_twice_in_a_row_on_a_freshly_booted_vehicle(tmp_path: Path) -> None:
    # The first run waits out the boot (INITIALISING, then no position) and arms once the vehicle can; the
    # second finds the vehicle in AUTO with its mission complete and its current item on the last one, and
    # must still drive its whole route from item 1.
    path = tmp_path / "two_goals.yaml"
    path.write_text(TWO_GOALS)
    with simulator_thread(wall_mission(), **BOOTED) as sim:
        url = f"udpout:127.0.0.1:{sim.link.address[1]}"
        first = _cli("run", str(path), "--connect", url, "--lockstep", "--no-log")
        reached_first = list(sim.reached)
        second = _cli("run", str(path), "--connect", url, "--lockstep", "--no-log")
    assert first.returncode == 0, first.stderr
    assert second.returncode == 0, second.stderr
    assert "waiting for vehicle 1: booting (INITIALISING" in first.stdout
    assert "vehicle 1 ready" in first.stdout
    for out in (first.stdout, second.stdout):
        assert "goal reached" in out and " 0 collisions, 0 clearance violations" in out
    assert len(sim.reached) > len(reached_first) >= 2  # the second run drove its route again
    travel = [float(o.stdout.split("goal reached: ")[1].split(" s travel")[0]) for o in (first, second)]
    assert travel[1] > 5.0  # back to (20, 10) and on to (8, 10): not a mission that was over before it began


def test_upload_start_right_after_boot_is_exact_and_runs(tmp_path: Path) -> None:
    # ArduPilot asks with MISSION_REQUEST and answers NO_SPACE while booting: the upload waits, sends
    # MISSION_ITEM_INT (verify compares to 1e-7 degrees), and starts the mission from item 1.
    path = tmp_path / "wall.yaml"
    path.write_text(WALL_MISSION)
    with simulator_thread(wall_mission(), **{**BOOTED, "lockstep": False}, speedup=5.0) as sim:
        r = _cli("upload", str(path), "--connect", f"udpout:127.0.0.1:{sim.link.address[1]}", "--start",
                 "--log", str(tmp_path / "upload.mcap"))
        assert r.returncode == 0, r.stderr
        assert "verified" in r.stdout and "armed, mission started from item 1 (AUTO)" in r.stdout
        assert sim.armed and sim.mode == AUTO and sim.current == 1
    texts = [json.loads(m.data)["text"] for ch, m in LogReader(tmp_path / "upload.mcap").messages()
             if ch.topic == "/mavlink/STATUSTEXT"]
    assert "Flight plan received" in texts  # ArduPilot's word for an upload it took
    assert not any("MISSION_ITEM_INT" in t for t in texts)  # never "GCS should send MISSION_ITEM_INT"


def test_arming_is_retried_while_the_vehicle_settles_and_its_reasons_are_shown() -> None:
    with simulator_thread(wall_mission(), **BOOTED) as sim:
        conn = connect(f"udpout:127.0.0.1:{sim.link.address[1]}")
        shown: list[str] = []
        try:
            LockStep(conn)
            status_watch(conn)
            vehicle = wait_vehicle(conn, 10)
            status = conn.status_watch.of(vehicle.sysid)
            assert status.waiting_for() is not None  # booting: refused with its reason, then retried
            arm_when_ready(conn, vehicle, 30.0, show=shown.append)
            assert wait_ready(conn, vehicle, 1.0).located
        finally:
            conn.close()
        assert sim.armed
    assert shown and shown[0].startswith("vehicle 1 not ready to arm: PreArm: ")
    assert all(line.endswith("; trying again") for line in shown)


def test_serve_go_to_right_after_boot_waits_then_drives(tmp_path: Path) -> None:
    # A GCS's DO_REPOSITION the moment the vehicle is heard, nobody arming it: answered IN_PROGRESS while the
    # vehicle boots, then ACCEPTED once it is planned, uploaded, started, armed and in AUTO; the rover arrives.
    path = tmp_path / "wall.yaml"
    path.write_text(WALL_MISSION)
    mission = wall_mission()
    # No position for 30 simulated seconds (6 s here): the go-to surely comes while the vehicle is not ready.
    with simulator_thread(mission, **{**BOOTED, "lockstep": False, "ready_s": 30.0}, speedup=5.0) as sim, \
            serving(path, sim.link.address[1], gcs_sysid=250) as (_, gcs):
        target = enu_to_geo(mission.origin, 8.25, 5.25)
        gcs.mav.command_int_send(1, 1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1,
                                 0, 0, float("nan"), round(target.lat * 1e7), round(target.lon * 1e7), 0.0)
        results = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and mavlink.MAV_RESULT_ACCEPTED not in results:
            ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if ack is not None and ack.command == mavlink.MAV_CMD_DO_REPOSITION:
                results.append(ack.result)
        while math.hypot(sim.vehicle.x - 8.25, sim.vehicle.y - 5.25) > 0.5 and time.monotonic() < deadline:
            gcs.recv_match(blocking=True, timeout=0.2)
        arrived = math.hypot(sim.vehicle.x - 8.25, sim.vehicle.y - 5.25) <= 0.5
    assert results == [mavlink.MAV_RESULT_IN_PROGRESS, mavlink.MAV_RESULT_ACCEPTED]
    assert arrived and sim.armed
