"""MAVProxy, a real ground station, flies the stub: wp load, wp list, mode AUTO, arm throttle."""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest
from conftest import MISSIONS
from sitl_harness import NO_BOOT

from rover_planner.mission.schema import load_mission
from sitl_stub.link import Link
from sitl_stub.sim import AUTO, Simulator

# Installed with the `test` extra, next to this interpreter (a venv's bin/ need not be on PATH).
MAVPROXY = next((str(p) for p in [Path(sys.executable).parent / "mavproxy.py"] if p.exists()),
                shutil.which("mavproxy.py"))
pytestmark = pytest.mark.skipif(MAVPROXY is None, reason="MAVProxy is not installed (pip install mavproxy)")


def test_mavproxy_loads_lists_and_runs_a_mission(tmp_path: Path) -> None:
    mission = load_mission(MISSIONS / "paper_setup1.yaml")
    route = tmp_path / "route.waypoints"
    subprocess.run([sys.executable, "-m", "rover_planner", "plan", str(MISSIONS / "paper_setup1.yaml"),
                    "--out", str(route)], check=True, capture_output=True, timeout=120)
    link = Link("udpin:127.0.0.1:0")
    sim = Simulator(mission, link, speedup=5.0, **NO_BOOT)
    runner = threading.Thread(target=sim.run, daemon=True)
    runner.start()
    proxy = subprocess.Popen(
        [MAVPROXY, f"--master=udpout:127.0.0.1:{link.address[1]}", "--source-system=255",
         "--nowait", "--default-modules=wp,mode,arm,param,cmdlong"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=tmp_path)
    try:
        script = [(3, f"wp load {route}"), (3, "wp list"), (3, "mode AUTO"), (2, "arm throttle")]
        for pause, line in script:
            time.sleep(pause)
            proxy.stdin.write(line + "\n")
            proxy.stdin.flush()
        deadline = time.monotonic() + 60
        while not (sim.reached == [1, 2] and sim.mission_complete) and time.monotonic() < deadline:
            time.sleep(0.2)
        proxy.stdin.write("exit\n")
        proxy.stdin.flush()
        out, _ = proxy.communicate(timeout=30)
    finally:
        if proxy.poll() is None:
            proxy.kill()
        sim.stop()
        runner.join(timeout=10)
        link.close()
    assert "Loaded 3 waypoints" in out and "MISSION_ACK: TYPE_MISSION: ACCEPTED" in out
    assert "Saved 3 waypoints" in out  # `wp list` downloaded them back
    assert sim.reached == [1, 2] and sim.mode == AUTO and sim.collisions == 0  # stopped in AUTO, as Rover
    assert "Mission Complete" in out  # Rover's ModeAuto::exit_mission wording
