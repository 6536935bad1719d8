"""Lock-step simulated time (rover_planner/mavlink/lockstep.py): the protocol, and drives that are the
same frame for frame on a quiet machine and on a loaded one."""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time

import pytest
from conftest import MISSIONS
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import NO_BOOT, in_thread

from rover_planner.mavlink.lockstep import GRANT, LockStep, is_grant, link_clock, recv
from rover_planner.mavlink.vehicle_commands import connect, wait_vehicle
from rover_planner.mission.schema import load_mission
from rover_planner.operations.sitl_process import free_udp_port
from rover_planner.telemetry.log_reader import LogReader, from_vehicle, is_raw, raw_frame, to_vehicle
from sitl_stub.link import Impairment, Link
from sitl_stub.sim import Simulator

BUSY = "import time\nend = time.monotonic() + 120\nwhile time.monotonic() < end:\n    pass\n"
# Figures that time this machine, not the drive: planning and transfer wall times, the log's own span.
WALL_FIGURES = {"planning_ms", "plan_ms", "seconds", "wall_s", "log", "realtime_factor"}


def _ack(conn, timeout_s: float = 5.0):
    return conn.recv_match(type="COMMAND_ACK", condition=f"COMMAND_ACK.command=={GRANT}", blocking=True,
                           timeout=timeout_s)


def _grant(conn, tick: int) -> None:
    conn.mav.command_long_send(1, 0, GRANT, 0, float(tick), 0, 0, 0, 0, 0, 0)


@pytest.fixture
def stepped():
    """A lock-stepped stub in a thread, and a bare pymavlink link to it (no LockStep: the test grants)."""
    link = Link("udpin:127.0.0.1:0")
    sim = Simulator(load_mission(MISSIONS / "paper_setup1.yaml"), link, lockstep=True, **NO_BOOT)
    with in_thread(sim.run, sim.stop, link.close):
        conn = connect(f"udpout:127.0.0.1:{link.address[1]}")
        try:
            yield sim, conn
        finally:
            conn.close()


def test_the_vehicle_runs_to_the_granted_tick_and_says_so(stepped):
    sim, conn = stepped
    _grant(conn, 25)
    ack = _ack(conn)
    assert ack is not None and ack.result == mavlink.MAV_RESULT_ACCEPTED and ack.result_param2 == 25
    assert sim.tick == 25 and sim.t == pytest.approx(0.5)
    time.sleep(0.3)  # nothing granted, nothing simulated, however long we wait
    assert sim.tick == 25


def test_a_window_that_answered_a_request_ends_after_one_loop(stepped):
    sim, conn = stepped
    _grant(conn, 5)
    assert _ack(conn).result_param2 == 5
    conn.mav.param_request_read_send(1, 1, b"WP_SPEED", -1)
    _grant(conn, 50)  # asked for 45 ticks, but the request is answered in the first: one loop, as ArduPilot's
    value = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=5)
    ack = _ack(conn)
    assert value is not None and value.param_id == "WP_SPEED"
    assert ack.result_param2 == 6 and sim.tick == 6


def test_what_comes_after_a_grant_waits_for_the_next_window(stepped):
    _, conn = stepped
    _grant(conn, 5)
    conn.mav.param_request_read_send(1, 1, b"WP_SPEED", -1)  # behind the grant: not handled in its window
    assert _ack(conn).result_param2 == 5
    assert conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.3) is None
    _grant(conn, 10)
    assert conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=5) is not None
    assert _ack(conn).result_param2 == 6


def _answered(chatter: int) -> list[int]:
    """Which of 40 parameter requests a 50%-lossy lock-stepped vehicle answers, when `chatter` frames reached
    it before its clock started (as a ground station's heartbeats do while the simulator is booting)."""
    link = Link("udpin:127.0.0.1:0", impairment=Impairment(loss=0.5), seed=3)
    sim = Simulator(load_mission(MISSIONS / "paper_setup1.yaml"), link, lockstep=True, **NO_BOOT)
    with in_thread(sim.run, sim.stop, link.close):
        conn = connect(f"udpout:127.0.0.1:{link.address[1]}")
        try:
            for _ in range(chatter):
                conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            _grant(conn, 5)
            assert _ack(conn).result_param2 == 5
            for i in range(40):
                conn.mav.param_request_read_send(1, 1, b"", i)
            _grant(conn, 10)
            got = []
            while (m := conn.recv_match(type=["PARAM_VALUE", "COMMAND_ACK"], blocking=True, timeout=5)) is not None:
                if m.get_type() == "COMMAND_ACK":
                    break
                got.append(m.param_index)
            assert m is not None  # the window's answer came
            return got
        finally:
            conn.close()


def test_what_reached_the_vehicle_before_its_clock_started_does_not_change_which_frames_are_lost():
    # Whether a frame beats the first grant depends on how fast the simulator started: wall-clock luck,
    # which must not draw the seeded loss dice (it did, and lossy drives differed under load).
    quiet = _answered(0)
    assert 0 < len(quiet) < 40  # the loss was real
    assert _answered(6) == quiet


def test_waits_count_simulated_seconds(stepped):
    # A request nobody answers times out after 1.5 simulated seconds: 15 windows, whatever the wall clock did.
    _, conn = stepped
    lock = LockStep(conn)
    wait_vehicle(conn, 10)
    start = lock.now()
    assert recv(conn, ["MISSION_ACK"], 1.5) is None
    assert lock.now() - start == pytest.approx(1.5, abs=0.11)


def test_a_free_running_vehicle_refuses_grants_and_waits_count_wall_time():
    link = Link("udpin:127.0.0.1:0")
    sim = Simulator(load_mission(MISSIONS / "paper_setup1.yaml"), link, speedup=5.0, **NO_BOOT)
    with in_thread(sim.run, sim.stop, link.close):
        conn = connect(f"udpout:127.0.0.1:{link.address[1]}")
        lock = LockStep(conn)
        wait_vehicle(conn, 10)
        deadline = time.monotonic() + 5
        while not lock.refused and time.monotonic() < deadline:
            conn.recv_match(blocking=True, timeout=0.1)
        assert lock.refused and abs(link_clock(conn)() - time.monotonic()) < 1.0
        conn.close()


def _drive(log, *extra: str, env_load: int = 0) -> str:
    busy = [subprocess.Popen([sys.executable, "-c", BUSY]) for _ in range(env_load)]
    try:
        r = subprocess.run([sys.executable, "-m", "rover_planner", "run", str(MISSIONS / "paper_setup2.yaml"),
                            "--known", "none", "--log", str(log), *extra], capture_output=True, text=True, timeout=300)
    finally:
        for p in busy:
            p.kill()
            p.wait(timeout=10)
    assert r.returncode == 0, r.stderr
    # The summary without what times this machine: planning ms, and the real-time factor after the ';'.
    return re.sub(r"planning \d+ ms, ", "", r.stdout.strip().splitlines()[-1].split(";")[0])


def _figures(log) -> dict:
    r = subprocess.run([sys.executable, "-m", "rover_planner", "replay", str(log), "--json"], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr

    def strip(value):
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if k not in WALL_FIGURES}
        if isinstance(value, list):
            return [strip(v) for v in value]
        return value

    return strip(json.loads(r.stdout))


def _events(log) -> list[tuple]:
    out = []
    for ch, m in LogReader(log).messages():
        if ch.topic == "/planner/events":
            e = json.loads(m.data)
            text = re.sub(r"[\d.]+ (ms|s)\b", "T", e["message"])  # wall times in the words too
            out.append((e["kind"], text, {k: v for k, v in e.items() if k not in WALL_FIGURES | {"message"}}))
    return out


def _frames(log, pick) -> list[bytes]:
    return [raw_frame(log, m) for ch, m in LogReader(log).messages() if is_raw(ch) and pick(ch)]


def _heard(log) -> list[bytes]:
    """What the planner sent the vehicle, frame by frame, but for what only timed the simulator's start:
    the first grant is sent again every 0.5 wall seconds until the vehicle answers, and its copies shift
    the sequence numbers (and so the checksums) of every later frame."""
    frames = []
    for data in _frames(log, to_vehicle):
        body = data[:4] + data[5:10 + data[1]]  # MAVLink 2 without its sequence number and checksum
        if frames and body == frames[-1] and is_grant(mavlink.MAVLink(None).decode(bytearray(data))):
            continue
        frames.append(body)
    return frames


def _scene(log) -> list[tuple[str, object]]:
    """The planner's Foxglove topics (poses, grids, routes, obstacles) in order, but for their wall-clock stamps."""
    def unstamped(value):
        if isinstance(value, dict):
            return {k: unstamped(v) for k, v in value.items() if k != "timestamp"}
        return [unstamped(v) for v in value] if isinstance(value, list) else value

    return [(ch.topic, unstamped(json.loads(m.data))) for ch, m in LogReader(log).messages()
            if ch.topic in {"/vehicle/fix", "/vehicle/pose", "/obstacles", "/map", "/route", "/route/geojson"}]


def test_a_drive_is_the_same_frame_for_frame_on_a_loaded_machine(tmp_path):
    # The paper's second set-up in the unknown environment: obstacles found by the lidar, two replans.
    quiet, loaded = tmp_path / "quiet.mcap", tmp_path / "loaded.mcap"
    summary = _drive(quiet)
    assert _drive(loaded, env_load=2) == summary
    assert summary.startswith("goal reached") and "0 collisions" in summary
    assert _figures(quiet) == _figures(loaded)
    assert _events(quiet) == _events(loaded) and [e[0] for e in _events(quiet)].count("replan") >= 1
    scene = _scene(quiet)
    assert [t for t, _ in scene].count("/map") >= 3 and _scene(loaded) == scene
    # Every frame either way: the same messages at the same simulated times in the same order.
    for a, b in ((_frames(quiet, from_vehicle), _frames(loaded, from_vehicle)), (_heard(quiet), _heard(loaded))):
        assert len(a) > 100 and a == b


def test_a_lossy_link_costs_the_same_simulated_time_on_every_run(tmp_path):
    # Lost frames are found by timeouts; counted in simulated seconds, they cost the same every time.
    runs = []
    for i in range(2):
        port = free_udp_port()
        stub = subprocess.Popen([sys.executable, "-m", "sitl_stub", "--mission", str(MISSIONS / "paper_setup2.yaml"),
                                 "--connect", f"udpin:127.0.0.1:{port}", "--lockstep", "--loss", "0.1", "--seed", "1",
                                 "--boot-s", "0", "--ready-s", "0"],  # about the clock, not the boot
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            log = tmp_path / f"lossy{i}.mcap"
            runs.append((_drive(log, "--connect", f"udpout:127.0.0.1:{port}", "--lockstep"), log))
        finally:
            stub.kill()
            stub.wait(timeout=10)
    (first, log1), (second, log2) = runs
    assert first == second and first.startswith("goal reached")
    assert _figures(log1) == _figures(log2)
    assert _frames(log1, from_vehicle) == _frames(log2, from_vehicle)
    assert any(link["lost"] > 0 for link in _figures(log1)["links"])  # the loss was real
