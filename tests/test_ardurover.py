"""The product against the real ArduPilot Rover SITL (ArduRover), freshly booted for every case, both frames:
`--model rover-skid` (pivots) and `--model rover` (Ackermann steering). Skipped unless ROVER_PLANNER_ARDUROVER
names an ArduRover SITL binary (see docs/ardupilot.md); CI checks the same rules against our simulator
(tests/test_autopilot_rules.py). ROVER_PLANNER_ARDUROVER_SPEEDUP runs ArduPilot's clock faster (default 1)."""

from __future__ import annotations

import itertools
import json
import os
import re
import subprocess
import sys

import pytest
from ardurover_harness import BINARY, boot_and_run
from conftest import MISSIONS

pytestmark = pytest.mark.skipif(not BINARY or not os.access(BINARY, os.X_OK),
                                reason="ROVER_PLANNER_ARDUROVER does not name an ArduRover SITL binary")
SPEEDUP = float(os.environ.get("ROVER_PLANNER_ARDUROVER_SPEEDUP", "1"))
VEHICLE = ["--connect", "tcp:127.0.0.1:5760", "--no-log"]
HOLD = 4
MODELS = ["rover-skid", "rover"]


def _plan(mission: str) -> dict:
    r = subprocess.run([sys.executable, "-m", "rover_planner", "plan", str(MISSIONS / mission), "--json"],
                       capture_output=True, text=True, timeout=120, check=True)
    return json.loads(r.stdout)


def _summary(out: str) -> tuple[int, int]:
    """(collisions, clearance violations) of a run's closing summary."""
    m = re.search(r"(\d+) collisions, (\d+) clearance violations", out)
    assert m is not None, out[-2000:]
    return int(m[1]), int(m[2])


def _clearance_said_live(out: str, model: str) -> tuple[int, int]:
    """Every violation and collision counted in the summary was said as it began; (collisions, violations).
    A spell is said once as a violation, and again if the centre then goes inside a cell (a collision); one
    that begins inside is said only as the collision."""
    collisions, violations = _summary(out)
    near, inside = out.count("clearance violation: "), out.count("collision: the rover's centre is inside")
    assert collisions == inside + out.count("stalled: ")
    assert near <= violations <= near + inside
    assert ("steers like a car" in out) == (model == "rover")
    return collisions, violations


def _boot(model: str, mission: str, steps: list[dict]) -> list[dict]:
    return boot_and_run(model, _plan(mission)["sitl_home"], steps, speedup=SPEEDUP)


@pytest.mark.parametrize("model", MODELS)
def test_upload_start_right_after_boot_verifies_and_completes(model: str) -> None:
    [r] = _boot(model, "paper_setup1.yaml", [{"argv": ["upload", str(MISSIONS / "paper_setup1.yaml"), *VEHICLE,
                                                       "--start"], "watch_s": 60.0 / SPEEDUP}])
    assert r["rc"] == 0, r["err"]
    assert "verified" in r["out"] and "mission started from item 1" in r["out"]
    assert "Mission Complete" in r["texts"]


@pytest.mark.parametrize("model", MODELS)
def test_run_paper_setup1(model: str) -> None:
    [r] = _boot(model, "paper_setup1.yaml", [{"argv": ["run", str(MISSIONS / "paper_setup1.yaml"), *VEHICLE]}])
    assert r["rc"] == 0, r["err"] + r["out"][-2000:]
    assert "goal reached" in r["out"]
    collisions, violations = _clearance_said_live(r["out"], model)
    if model == "rover-skid":  # pivots where the plan turns: nowhere near the paper's obstacles
        assert (collisions, violations) == (0, 0)


@pytest.mark.parametrize("model", MODELS)
def test_run_warehouse_twice_in_a_row(model: str) -> None:
    run = {"argv": ["run", str(MISSIONS / "warehouse.yaml"), *VEHICLE]}
    first, second = _boot(model, "warehouse.yaml", [run, run])
    for r in (first, second):
        assert r["rc"] == 0, r["err"] + r["out"][-2000:]
        collisions, _ = _clearance_said_live(r["out"], model)
        if model == "rover-skid":
            assert collisions == 0  # never inside a rack (the car-like frame cuts into them, and says so)
    travel = float(second["out"].split("goal reached: ")[1].split(" s travel")[0])
    assert travel > 10.0  # the second run drove its route again from item 1


@pytest.mark.parametrize("model", MODELS)
def test_ctrl_c_mid_run_holds_before_the_planner_lets_go(model: str) -> None:
    [r] = _boot(model, "warehouse.yaml", [{"argv": ["run", str(MISSIONS / "warehouse.yaml"), *VEHICLE],
                                           "interrupt_on": "waypoint 3/", "watch_s": 6.0}])
    assert r["rc"] == 130 and "vehicle 1 in HOLD (acknowledged)" in r["out"], r["err"]
    assert r["mode"] == HOLD
    # Stopping takes a moment (ArduPilot's car coasts to a stop in HOLD from the several m/s it does on its
    # arcs): the rover must not go far, and must be slowing, not driving on.
    lats, lons = zip(*r["positions"], strict=True)
    assert max(lats) - min(lats) < 1e-4 and max(lons) - min(lons) < 1e-4  # within about 10 m

    def moved(points: list) -> float:
        return sum(abs(a[0] - b[0]) + abs(a[1] - b[1]) for a, b in itertools.pairwise(points))

    half = len(r["positions"]) // 2
    assert moved(r["positions"][half:]) <= 0.5 * moved(r["positions"][: half + 1]) + 1e-6


@pytest.mark.parametrize("model", MODELS)
def test_serve_go_to_right_after_boot_waits_then_drives(model: str) -> None:
    goal = _plan("paper_setup1.yaml")["waypoints"][-1]
    [r] = _boot(model, "paper_setup1.yaml", [{
        "argv": ["serve", "--mission", str(MISSIONS / "paper_setup1.yaml"), "--vehicle", "tcp:127.0.0.1:5760",
                 "--gcs", "udpin:127.0.0.1:14551", "--no-log"],
        "goto": {"url": "udpout:127.0.0.1:14551", "lat": goal["lat"], "lon": goal["lon"], "timeout_s": 300}}])
    assert r["goto_acks"][-1] == 0 and r["goto_arrived_s"] is not None, r["err"] + r["out"][-2000:]


def test_a_fleet_of_two_real_rovers_swaps_the_corridor_ends_without_coming_too_close() -> None:
    """Two ArduRover instances (rover-skid, each its sysid and home): the fleet plan executed by its action
    dependency graph, missions extended and restarted as ArduPilot really does it. Each instance simulates
    only itself (no lidar), so this checks the mission protocol and the order, not obstacle finding."""
    from rover_planner.mission.plan import home_point
    from rover_planner.mission.schema import load_mission

    path = MISSIONS / "corridor_swap.yaml"
    mission = load_mission(str(path))
    homes = [f"{h.lat},{h.lon},{h.alt},{mission.rover(i).start_heading or 0:g}"
             for i, h in enumerate(home_point(mission.rover(i)) for i in range(len(mission.fleet)))]
    links = ",".join(f"tcp:127.0.0.1:{5760 + 10 * i}" for i in range(len(mission.fleet)))
    [r] = boot_and_run("rover-skid", homes, [{"argv": ["run", str(path), "--connect", links, "--no-log",
                                                        "--timeout", "600"], "watch_s": 1.0}], speedup=SPEEDUP)
    assert r["rc"] == 0, r["err"][-2000:]
    assert "west: goals reached" in r["out"] and "east: goals reached" in r["out"]
    assert "0 rover-rover violations" in r["out"], r["out"][-2000:]
    fleet = next(line for line in r["out"].splitlines() if line.startswith("fleet "))
    assert fleet.split()[6] == "0", fleet  # collisions
