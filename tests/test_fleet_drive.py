"""Fleets driven end to end: the simulator runs every rover of a fleet mission (each its own MAVLink system
on its own UDP port, each in the others' lidar), the planner executes the fleet plan by its action
dependency graph over real pymavlink links, lock-stepped."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

from conftest import MISSIONS
from mcap.reader import make_reader

from rover_planner.mission.schema import load_mission, parse_mission
from rover_planner.operations.drive import DriveOptions
from rover_planner.operations.fleet_drive import FleetSummary, drive_fleet
from rover_planner.telemetry.run_log import RunLog

# A crossing of two aisles 2 m wide; four rovers from the four ends to the opposite ones, through the middle.
CROSSING = """
name: crossing
origin: {lat: -35.363262, lon: 149.165237, alt: 584.0}
map:
  size: [40, 40]
  resolution: 0.25
  obstacles:
    - {rect: [[0, 0], [15, 15]]}
    - {rect: [[24, 0], [39, 15]]}
    - {rect: [[0, 24], [15, 39]]}
    - {rect: [[24, 24], [39, 39]]}
vehicle: {radius_m: 0.35, speed_m_s: 1.5, accel_m_s2: 0.8, pivot_rate_deg_s: 45}
vehicles:
  - {name: west, start: [1, 17], start_heading: 90, goal: [38, 17]}
  - {name: east, start: [38, 22], start_heading: 270, goal: [1, 22]}
  - {name: south, start: [22, 1], start_heading: 0, goal: [22, 38]}
  - {name: north, start: [17, 38], start_heading: 180, goal: [17, 1]}
"""


def _drive(path: Path, **options: object) -> FleetSummary:
    mission = load_mission(str(path))
    return drive_fleet(mission, path, mission.planner, "map", RunLog(None, mission),
                       DriveOptions(timeout_s=600, **options), show=lambda _text: None)  # type: ignore[arg-type]


def _figures(s: FleetSummary) -> list[tuple[float, float, int]]:
    return [(round(r.travel_s, 2), round(r.distance_m, 2), r.uploads) for r in s.rovers]


def test_run_drives_the_corridor_swap_each_rover_on_its_own_link(tmp_path):
    log = tmp_path / "swap.mcap"
    done = subprocess.run([sys.executable, "-m", "rover_planner", "run", str(MISSIONS / "corridor_swap.yaml"),
                           "--log", str(log)], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    out = done.stdout
    rows = {line.split()[0]: line.split()[1:] for line in out.splitlines() if re.match(r"(west|east|fleet) +\d", line)}
    assert set(rows) == {"west", "east", "fleet"}, out[-2000:]
    assert rows["fleet"][5] == "0" and rows["fleet"][6] == "0", out[-2000:]  # collisions, clearance violations
    assert "west: goals reached" in out and "east: goals reached" in out
    assert "0 rover-rover violations" in out and "Traceback" not in done.stderr
    # One of them gave way in the bay: the fleet's sum of travel is above the lower bound of each alone.
    figures = re.search(r"sum of travel ([\d.]+) s \(planned ([\d.]+) s, lower bound ([\d.]+) s\)", out)
    assert figures and float(figures[1]) > float(figures[3]) > 0, out[-2000:]
    with log.open("rb") as f:
        channels = list(make_reader(f).get_summary().channels.values())
    topics = {c.topic for c in channels}
    assert {"/fleet/west/vehicle/pose", "/fleet/east/vehicle/pose", "/fleet/west/route", "/fleet/east/route"} <= topics
    links = {c.metadata.get("link") for c in channels if c.topic.startswith("/mavlink")}
    assert {"vehicle1", "vehicle2"} <= links, links
    # replay summarises each rover of the fleet's log: its own link, track and uploads.
    replay = subprocess.run([sys.executable, "-m", "rover_planner", "replay", str(log), "--json"],
                            capture_output=True, text=True, timeout=300)
    assert replay.returncode == 0, replay.stderr
    west, east = json.loads(replay.stdout)
    assert (west["log"], east["log"]) == (f"{log}:west", f"{log}:east")
    distances = {name: float(rows[name][2]) for name in ("west", "east")}  # the run's own figures, 0.1 m
    for rover, name in ((west, "west"), (east, "east")):
        assert abs(rover["distance_m"] - distances[name]) < 0.2 and rover["uploads"], (name, rover["distance_m"])
        assert rover["collisions"] == 0


def test_four_rovers_cross_one_intersection_and_do_it_the_same_way_twice(tmp_path):
    path = tmp_path / "crossing.yaml"
    path.write_text(CROSSING)
    parse_mission(CROSSING, str(path))  # the mission is valid as written
    first = _drive(path)
    assert first.names == ["west", "east", "south", "north"]
    assert all(r.collisions == 0 and r.clearance_violations == 0 for r in first.rovers)
    assert first.rover_violations == 0
    assert all(r.waypoints_reached for r in first.rovers)
    assert first.sum_s >= first.lower_bound_s > 0
    second = _drive(path)
    assert _figures(second) == _figures(first)  # lock-stepped: the same drive, rover by rover


def test_ten_rovers_in_the_warehouse_at_10_percent_loss_reach_every_goal_the_same_way_twice():
    path = MISSIONS / "warehouse_fleet10.yaml"
    mission = load_mission(str(path))
    impaired = {"sitl_args": ("--loss", "0.1", "--seed", "3")}
    first = _drive(path, **impaired)
    for rover, s in zip(mission.fleet, first.rovers, strict=True):
        assert set(rover.goals) <= set(s.waypoints_reached), (rover.name, rover.goals, s.waypoints_reached)
        assert s.collisions == 0 and s.clearance_violations == 0, rover.name
    assert first.rover_violations == 0
    assert first.min_rover_gap_m is None or first.min_rover_gap_m > 0
    second = _drive(path, **impaired)
    assert _figures(second) == _figures(first)


def test_run_drives_a_fleet_started_apart_one_connection_per_rover(tmp_path):
    """A fleet of vehicles already running (here rover-sitl, lock-stepped, as a user's own simulators or
    rovers would be): `--connect` names one link per rover, in the mission's order."""
    mission = MISSIONS / "corridor_swap.yaml"
    sim = subprocess.Popen([sys.executable, "-m", "sitl_stub", "--mission", str(mission), "--connect",
                            "udpin:127.0.0.1:0", "--lockstep"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                           text=True)
    try:
        assert sim.stdout is not None
        ports = [line.split("(bound 127.0.0.1:")[1].split(")")[0] for line in (sim.stdout.readline(),
                                                                               sim.stdout.readline())]
        links = ",".join(f"udpout:127.0.0.1:{p}" for p in ports)
        short = subprocess.run([sys.executable, "-m", "rover_planner", "run", str(mission), "--connect",
                                f"udpout:127.0.0.1:{ports[0]}", "--no-log"], capture_output=True, text=True,
                               timeout=120)
        assert short.returncode == 2 and "one per rover" in short.stderr and short.stderr.count("\n") == 1
        done = subprocess.run([sys.executable, "-m", "rover_planner", "run", str(mission), "--connect", links,
                               "--lockstep", "--no-log"], capture_output=True, text=True, timeout=600)
    finally:
        sim.terminate()
        sim.communicate(timeout=20)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "west: goals reached" in done.stdout and "east: goals reached" in done.stdout
    assert "0 rover-rover violations" in done.stdout
