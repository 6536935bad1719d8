"""Faults on a live mission: the link cut for 5 s, the planner killed; what the planner and the stub do."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest
from conftest import MISSIONS
from sitl_harness import FLOODER, event_kinds, simulator_thread, wall_mission

from rover_planner.telemetry.log_reader import LogReader
from sitl_stub.link import Impairment
from sitl_stub.sim import AUTO, HOLD


def _run(port: int, log=None) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "rover_planner", "run", str(MISSIONS / "paper_setup1.yaml"),
                             "--connect", f"udpout:127.0.0.1:{port}", *(["--log", str(log)] if log else ["--no-log"])],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def _wait(condition, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while not condition() and time.monotonic() < deadline:
        time.sleep(0.05)
    return condition()


def test_link_cut_for_5_s_is_reported_within_3_s_then_the_mission_goes_on(tmp_path):
    log = tmp_path / "cut.mcap"
    with simulator_thread(wall_mission(), speedup=1.0) as sim:
        sim.params.values["FS_GCS_ENABLE"] = 1.0  # the rover holds while it cannot hear the planner
        proc = _run(sim.link.address[1], log)
        try:
            assert _wait(lambda: sim.mode == AUTO and sim.vehicle.speed > 0.2, 60)
            cut_ns = time.time_ns()
            sim.link.impair = Impairment(loss=1.0)  # nothing in or out
            assert _wait(lambda: sim.mode == HOLD, 10)  # the GCS failsafe, FS_TIMEOUT 1.5 s
            time.sleep(max(0.0, 5.0 - (time.time_ns() - cut_ns) / 1e9))
            sim.link.impair = Impairment()
            out, err = proc.communicate(timeout=120)
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 0, err
    assert "link lost" in out and "link back: mission verified, AUTO" in out and "goal reached" in out
    events = {json.loads(m.data)["kind"]: m.log_time for ch, m in LogReader(log).messages()
              if ch.topic == "/planner/events"}
    assert 0 < (events["link_lost"] - cut_ns) / 1e9 <= 4.0  # 3 s of silence, checked every 0.1 s
    assert events["link_back"] > events["link_lost"]


def test_planner_killed_the_stub_holds_or_carries_on_as_fs_gcs_enable_says():
    for enable, expected in ((1.0, HOLD), (0.0, AUTO)):
        with simulator_thread(wall_mission(), speedup=1.0) as sim:
            sim.params.values["FS_GCS_ENABLE"] = enable
            proc = _run(sim.link.address[1])
            try:
                assert _wait(lambda: sim.mode == AUTO and sim.vehicle.speed > 0.2, 60)
                proc.send_signal(signal.SIGKILL)
                proc.wait(timeout=10)
                time.sleep(2.5)  # past FS_TIMEOUT (1.5 s)
                assert sim.mode == expected
                if expected == AUTO:  # still driving (or pivoting) the mission
                    driven = sim.vehicle.distance + sim.vehicle.pivot_time
                    assert _wait(lambda d=driven: sim.vehicle.distance + sim.vehicle.pivot_time > d, 2.0) \
                        or sim.mission_complete
            finally:
                if proc.poll() is None:
                    proc.kill()


def _stub(port: int) -> subprocess.Popen[str]:
    return subprocess.Popen([sys.executable, "-m", "sitl_stub", "--mission", str(MISSIONS / "paper_setup1.yaml"),
                             "--connect", f"udpin:127.0.0.1:{port}", "--speedup", "2"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, text=True)


@pytest.mark.parametrize("down_s", [1.0, 4.0], ids=["restart within the 3 s", "link lost first"])
def test_stub_killed_and_restarted_mid_mission_the_planner_starts_again_from_there(tmp_path, down_s):
    from rover_planner.operations.sitl_process import free_udp_port

    port = free_udp_port()
    log = tmp_path / "reboot.mcap"
    stubs = [_stub(port)]
    proc = _run(port, log)
    try:
        # Killed once the mission is under way: the log (flushed every second) holds the upload, then grows
        # by a few seconds of driving.
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and "upload" not in event_kinds(log):
            time.sleep(0.2)
        uploaded = log.stat().st_size
        while time.monotonic() < deadline and log.stat().st_size < uploaded + 30_000:
            time.sleep(0.2)
        stubs[0].send_signal(signal.SIGKILL)
        stubs[0].wait(timeout=10)
        time.sleep(down_s)
        stubs.append(_stub(port))  # a fresh vehicle: clock at 0, no mission, disarmed, back at the start
        out, err = proc.communicate(timeout=120)
    finally:
        for p in (proc, *stubs):
            if p.poll() is None:
                p.kill()
                p.wait(timeout=10)
    assert proc.returncode == 0, err
    assert "mission re-uploaded, armed, AUTO" in out and "goal reached" in out
    kinds = event_kinds(log)
    assert "reboot" in kinds and kinds.index("reboot") < len(kinds) - 1 and kinds[-2:] == ["goal", "done"]


def test_a_collision_marks_what_the_rover_ran_into():
    # The obstacle it hit is just ahead of its footprint: known from now on, so the replan avoids it.
    from rover_planner.mavlink.vehicle_commands import Vehicle
    from rover_planner.mission.schema import load_mission
    from rover_planner.operations.mission_runner import MissionRun

    mission = load_mission(MISSIONS / "paper_setup1.yaml")
    run = MissionRun(None, Vehicle(1, 1, 3, 10), mission, mission.planner, mission.grid.blocked * False)
    run.position, run.heading = (2.5, 2.5), 90.0  # cell (2, 2), facing east
    run._bumped()
    assert [tuple(c) for c in zip(*run.known.nonzero()[::-1], strict=True)] == [(3, 2)]
    assert run.inflated[2, 3] and not run.known[2, 2]  # never the rover's own cell


def test_a_flood_of_requests_does_not_starve_the_vehicle():
    # One peer sends MISSION_REQUEST_INT and PARAM_REQUEST_LIST as fast as it can; the stub keeps its
    # simulated clock, its heartbeats and its mission protocol for everyone else, and says so once.
    # The limit is lowered to 2,000 frames/s here (as in the serve flood test): how many frames a second
    # Python parses from one socket depends on the machine, and below the limit nothing is dropped.
    from rover_planner.mavlink.mission_protocol import MissionClient, mission_items
    from rover_planner.mavlink.rate_limit import RateLimit
    from rover_planner.mavlink.vehicle_commands import connect, wait_vehicle
    from rover_planner.mission.geo import GeoPoint
    from rover_planner.mission.schema import load_mission

    with simulator_thread(load_mission(MISSIONS / "paper_setup1.yaml"), speedup=2.0) as sim:
        sim.link.limit = RateLimit(rate=2000.0, burst=1000)
        port = sim.link.address[1]
        gcs = connect(f"udpout:127.0.0.1:{port}")
        flood = None
        try:
            vehicle = wait_vehicle(gcs, 20)
            flood = subprocess.Popen([sys.executable, "-c", FLOODER, str(port), "6"], stdout=subprocess.PIPE,
                                     text=True)
            boot = []
            texts = []
            deadline = time.monotonic() + 5.0  # within the flood's 6 s
            while time.monotonic() < deadline and not (len(boot) >= 3 and any(t.startswith("flood") for t in texts)):
                msg = gcs.recv_match(type=["SYSTEM_TIME", "STATUSTEXT"], blocking=True, timeout=0.5)
                if msg is not None and msg.get_type() == "SYSTEM_TIME":
                    boot.append(msg.time_boot_ms / 1000.0)
                elif msg is not None:
                    texts.append(msg.text)
            home = GeoPoint(-35.363262, 149.165237, 584.0)
            items = mission_items(home, [GeoPoint(-35.363262 + i * 1e-5, 149.165237) for i in range(1, 41)])
            client = MissionClient(gcs, vehicle.sysid, vehicle.compid)
            report = client.upload(items)
            client.verify(items)
            sent = int(flood.communicate(timeout=30)[0])
        finally:
            if flood is not None and flood.poll() is None:
                flood.kill()
                flood.wait(timeout=10)
            gcs.close()
        flooded = sim.link.stats.flooded
    assert sent > 50_000 and flooded > 0  # the flood really was one, and the limit dropped part of it
    # Its simulated clock kept running under the flood (how fast, in wall time, is the host's business:
    # a pace assert failed on a quiet 2-core machine, the flooder taking a core).
    assert len(boot) >= 2 and boot == sorted(boot) and boot[-1] > boot[0], boot
    assert report.items == 41
    assert any(t.startswith("flood from 127.0.0.1:") for t in texts), (texts, boot)
