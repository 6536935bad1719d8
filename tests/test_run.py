"""`rover-planner run` end to end against the bundled simulator, and `upload` from the command line."""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import MISSIONS
from sitl_harness import WALL_MISSION, hears_ctrl_c, simulator_thread, wall_mission

from rover_planner.common.errors import LinkLostError
from rover_planner.mission.schema import load_mission
from rover_planner.operations.drive import DriveOptions, drive
from rover_planner.telemetry.log_analysis import analyse
from rover_planner.telemetry.log_reader import LogReader
from rover_planner.telemetry.run_log import RunLog
from sitl_stub.sim import AUTO


def _run(*args: str, cwd: Path, timeout: float = 240) -> subprocess.CompletedProcess[str]:
    # In a scratch folder: the default log goes to ./logs/.
    return subprocess.run([sys.executable, "-m", "rover_planner", "run", *args], capture_output=True, text=True,
                          timeout=timeout, cwd=cwd)


@pytest.mark.parametrize("setup", [1, 2, 3])
def test_paper_setups_in_the_unknown_environment(setup, tmp_path):
    # The planner knows none of the obstacles: it must discover them with the lidar and replan.
    r = _run(str(MISSIONS / f"paper_setup{setup}.yaml"), "--known", "none", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    summary = r.stdout.strip().splitlines()[-1]
    m = re.search(r"(\d+) replans, (\d+) collisions", summary)
    assert summary.startswith("goal reached") and m is not None
    assert int(m.group(2)) == 0
    # The obstacles were found by the lidar (on an empty map, some before the first plan: the rover
    # looks while it is told to arm); setup 2's L needs at least one replan whatever was seen first.
    (log,) = (tmp_path / "logs").glob("run-*.mcap")
    grid = analyse(log).grid
    assert grid is not None and grid[0].sum() >= 3
    assert int(m.group(1)) >= (1 if setup == 2 else 0)


def test_warehouse_with_hidden_pallets(tmp_path):
    r = _run(str(MISSIONS / "warehouse.yaml"), cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert re.search(r"goal reached: .* (\d+) replans, 0 collisions", r.stdout)
    logs = list((tmp_path / "logs").glob("run-*.mcap"))
    assert len(logs) == 1 and f"log {Path('logs') / logs[0].name}" in r.stderr


def test_unreachable_goal_exits_3(tmp_path):
    # The world walls the goal in; the planner learns it only by looking.
    path = tmp_path / "m.yaml"
    path.write_text("origin: {lat: -35.36, lon: 149.16}\nmap: {size: [12, 12], resolution: 1.0}\n"
                    "world: {obstacles: [{rect: [[7, 7], [11, 7]]}, {rect: [[7, 7], [7, 11]]}]}\n"
                    "start: [1, 1]\ngoal: [10, 10]\nvehicle: {radius_m: 0.3, speed_m_s: 1.0}\n")
    r = _run(str(path), cwd=tmp_path)
    assert r.returncode == 3, r.stdout + r.stderr
    assert "goal (10,10) is enclosed" in r.stderr and "Traceback" not in r.stderr
    # The log keeps what happened up to the error, and the error itself.
    (log,) = (tmp_path / "logs").glob("run-*.mcap")
    events = [json.loads(m.data) for ch, m in LogReader(log).messages() if ch.topic == "/planner/events"]
    events = [e for e in events if e["kind"] != "vehicle_params"]  # what the planner was told of the vehicle
    assert events[0]["kind"] == "plan" and events[-1]["kind"] == "error" and "enclosed" in events[-1]["message"]


def test_no_vehicle_exits_4(tmp_path):
    r = _run(str(MISSIONS / "paper_setup1.yaml"), "--connect", "udpout:127.0.0.1:9", "--wait", "1", "--no-log",
             cwd=tmp_path)
    assert r.returncode == 4 and "no vehicle heartbeat within 1 s" in r.stderr


def test_a_file_is_not_a_link_and_is_never_opened_or_run(tmp_path):
    # pymavlink reads a file as a log, and runs one under a /bin/ directory: --connect and --gcs refuse both.
    script = tmp_path / "bin" / "vehicle"
    script.parent.mkdir()
    script.write_text(f"#!/bin/sh\ntouch {tmp_path / 'ran'}\n")
    script.chmod(0o755)
    for args in (["run", str(MISSIONS / "paper_setup1.yaml"), "--connect", str(script)],
                 ["serve", "--mission", str(MISSIONS / "paper_setup1.yaml"), "--vehicle", "udpout:127.0.0.1:9",
                  "--gcs", str(script)]):
        r = subprocess.run([sys.executable, "-m", "rover_planner", *args, "--no-log"], capture_output=True,
                           text=True, timeout=30, cwd=tmp_path)
        option = args[-2]
        assert r.returncode == 4 and r.stderr.strip().splitlines()[-1] == (
            f"rover-planner: error: {option} {script}: not a link: expected udpin:, udpout:, udp:, udpbcast:, "
            "tcp:, tcpin: or a serial device"), r.stderr
    assert not (tmp_path / "ran").exists()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["ctrl-c", "sigterm"])
def test_ctrl_c_holds_the_rover_before_the_link_closes(tmp_path, sig):
    # The stub's own mission, 8 m to drive at 1x: the interrupt lands mid-drive, never after the goal (a
    # different mission's route on this world was over in about a second of wall time, and the test raced it).
    # The HOLD is acknowledged before the planner lets go: the rover is holding the moment the process ends.
    path = tmp_path / "wall.yaml"
    path.write_text(WALL_MISSION)
    with simulator_thread(wall_mission(), speedup=1.0) as sim:
        proc = subprocess.Popen([sys.executable, "-m", "rover_planner", "run", str(path),
                                 "--connect", f"udpout:127.0.0.1:{sim.link.address[1]}", "--no-log"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                preexec_fn=hears_ctrl_c)
        try:
            deadline = time.monotonic() + 60
            while sim.mode != AUTO and time.monotonic() < deadline:
                time.sleep(0.1)
            assert sim.mode == AUTO
            proc.send_signal(sig)
            out, err = proc.communicate(timeout=30)
            mode = sim.mode
        finally:
            if proc.poll() is None:
                proc.kill()
    assert proc.returncode == 130 and "interrupted" in err and "Traceback" not in err
    assert mode == 4  # HOLD, already
    assert "vehicle 1 in HOLD (acknowledged)" in out


def test_upload_command_plans_uploads_and_verifies(tmp_path):
    log = tmp_path / "upload.mcap"
    with simulator_thread(wall_mission(), speedup=5.0) as sim:
        r = subprocess.run([sys.executable, "-m", "rover_planner", "upload", str(MISSIONS / "paper_setup3.yaml"),
                            "--connect", f"udpout:127.0.0.1:{sim.link.address[1]}", "--start", "--log", str(log)],
                           capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert re.search(r"uploaded 3 items \(\d+ bytes, \d+ retries\) to vehicle 1 in [\d.]+ s, verified", r.stdout)
    assert "armed, mission started from item 1 (AUTO)" in r.stdout and sim.armed and sim.mode == AUTO
    assert sim.missions.count == 3
    # The log shows the upload as the link carried it, and the verify as a download, not a second upload.
    a = json.loads(subprocess.run([sys.executable, "-m", "rover_planner", "replay", str(log), "--json"],
                                  capture_output=True, text=True, timeout=60).stdout)
    assert [(u["items"], u["accepted"]) for u in a["uploads"]] == [(3, True)]
    assert a["messages"]["MISSION_ITEM_INT"] == {"to vehicle": 3, "from vehicle": 3}


def test_a_simulator_that_exits_as_it_starts_is_reported_with_its_reason():
    # A started simulator is waited for while it runs (a loaded machine starts it slowly), not once it has exited.
    mission = load_mission(MISSIONS / "paper_setup1.yaml")
    with pytest.raises(LinkLostError, match=r"^the simulator exited with code 2: .*--frame.*'boat'"):
        drive(mission, MISSIONS / "paper_setup1.yaml", mission.planner, "map", RunLog(None, mission),
              DriveOptions(sitl_args=("--frame", "boat")))
