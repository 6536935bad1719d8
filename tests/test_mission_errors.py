"""Bad mission input: one line naming the file, field and value; exit 2; no traceback."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from rover_planner.common.errors import InputError
from rover_planner.mission.schema import load_mission

GOOD = """\
origin: {lat: -35.36, lon: 149.16}
map: {size: [10, 10], resolution: 1.0, obstacles: [{rect: [[4, 0], [4, 8]]}]}
start: [0, 0]
goal: [7, 6]
"""


def _with(**replace: str) -> str:
    lines = GOOD.splitlines()
    out = []
    for line in lines:
        key = line.split(":")[0]
        out.append(f"{key}: {replace.pop(key)}" if key in replace else line)
    out += [f"{k}: {v}" for k, v in replace.items()]
    return "\n".join(out) + "\n"


CASES = [
    (_with(colour="red"), "colour", "unknown field"),
    (_with(start="[0, 99]"), "start", "outside the 10x10 map"),
    (_with(goal="[4, 3]"), "goal", "inside an obstacle"),
    (_with(goal="[7.5, 6]"), "goal", "whole numbers"),
    (_with(start="here"), "start", "must be a cell"),
    (_with(map="{size: [10, 10]}"), "map.resolution", "is required"),
    (_with(map="{size: [10, 10], resolution: fast}"), "map.resolution", "must be a number"),
    (_with(map="{file: nowhere.yaml}"), "map.file", "file not found"),
    (_with(map="{size: [3, 3], ascii: '...', resolution: 1}"), "map", "exactly one of"),
    (_with(map="{size: [5, 5], resolution: 1, obstacles: [{blob: [1, 2]}]}"), "map.obstacles[0]", "unknown shape"),
    (_with(map="{size: [5, 5], resolution: 1, obstacles: [{segment: [[1, 2]]}]}"), "map.obstacles[0].segment",
     "2 points"),
    (_with(planner="{algorithm: dijkstra}"), "planner.algorithm", "must be one of"),
    (_with(planner="{connectivity: 6}"), "planner.connectivity", "must be one of 4, 8"),
    (_with(planner="{turn_cost_m: -1}"), "planner.turn_cost_m", "must be >= 0"),
    (_with(planner="{cost: time, turn_cost_m: 3}"), "planner.turn_cost_m", "applies to cost: paper"),
    (_with(planner="{cost: fastest}"), "planner.cost", "one of"),
    (_with(planner="{margin_cost: -2}"), "planner.margin_cost", "must be >= 0"),
    (_with(vehicle="{tracking_m: -0.1}"), "vehicle.tracking_m", "must be >= 0"),
    (_with(vehicle="{overshoot_m: -0.1}"), "vehicle.overshoot_m", "must be >= 0"),
    (_with(vehicle="{overshoot_m: lots}"), "vehicle.overshoot_m", "number"),
    (_with(vehicle="{steering: tank}"), "vehicle.steering", "must be one of skid, ackermann"),
    (_with(vehicle="{steering: ackermann, turn_radius_m: 0}"), "vehicle.turn_radius_m", "must be > 0"),
    (_with(vehicle="{reverse: sometimes}"), "vehicle.reverse", "must be true or false"),
    (_with(planner="{heuristic: manhattan, connectivity: 8}"), "planner.heuristic", "over-estimates"),
    (_with(planner="{max_expansions: 5e7}"), "planner.max_expansions", "write 50000000"),
    (_with(map="{size: [true, 10], resolution: 1}"), "map.size", "[width, height]"),
    (_with(map="{size: [100000, 100000], resolution: 1}"), "map.size", "cells a map may have"),
    (_with(map="{size: [5, 5], resolution: 1, obstacles: [{rect: [[0, 0], [.inf, 2]]}]}"), "map.obstacles[0].rect",
     "finite numbers"),
    (_with(map="{size: [5, 5], resolution: 1, obstacles: [{circle: {center: [.nan, 1], radius: 1}}]}"),
     "map.obstacles[0].circle.center", "finite numbers"),
    (_with(map="{size: [5, 5], resolution: 1, obstacles: [{circle: {radius: 1}}]}"), "map.obstacles[0].circle.center",
     "is required"),
    (_with(world="{size: [12, 10]}"), "world", "must match the map's 10x10 cells"),
    (_with(world="{resolution: 2.0, obstacles: []}"), "world.resolution", "share the map's grid"),
    (_with(map="{ascii: '..X', resolution: 1}"), "map.ascii row 1", "use '.' for free"),
    ("", None, "the file is empty"),
    (_with(vehicle="{radius: 0.3}"), "vehicle.radius", "unknown field"),
    (_with(origin="{lat: 95, lon: 0}"), "origin.lat", "between"),
    ("start: [0, 0\n", "line 2", "not valid YAML"),
    ("- just\n- a list\n", None, "must be a mapping"),
]


@pytest.mark.parametrize(("text", "field", "reason"), CASES)
def test_mission_errors_name_field_and_reason(tmp_path: Path, text: str, field: str | None, reason: str) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(text)
    with pytest.raises(InputError) as e:
        load_mission(path)
    assert e.value.field == field
    assert reason in str(e.value) and str(path) in str(e.value)
    assert " = :" not in str(e.value) and "None" not in str(e.value)


def _cli(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rover_planner", *args], capture_output=True, text=True,
                          timeout=120, cwd=cwd)


def test_cli_bad_input_is_one_line_exit_2(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(_with(goal="[4, 3]"))
    r = _cli("plan", str(path))
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "Traceback" not in r.stderr
    assert r.stderr.startswith("rover-planner: error: ") and "goal = [4, 3]: inside an obstacle" in r.stderr


def test_cli_missing_file_exit_2(tmp_path: Path) -> None:
    r = _cli("plan", str(tmp_path / "absent.yaml"))
    assert r.returncode == 2 and "mission file not found" in r.stderr and "Traceback" not in r.stderr


def test_cli_enclosed_goal_exit_3(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    # A ring of walls around the goal: the goal is enclosed.
    path.write_text(_with(map="{size: [10, 10], resolution: 1.0, obstacles: "
                              "[{rect: [[6, 5], [8, 5]]}, {rect: [[6, 7], [8, 7]]}, {rect: [[6, 5], [6, 7]]},"
                              " {rect: [[8, 5], [8, 7]]}]}"))
    r = _cli("plan", str(path))
    assert r.returncode == 3, r.stderr
    assert "goal (7,6) is enclosed" in r.stderr and "Traceback" not in r.stderr


def test_cli_car_with_no_room_to_turn_backs_up_or_exits_3(tmp_path: Path) -> None:
    # A lane one cell wide, the car facing away from the goal behind it: open, but too tight to turn round in.
    lane = dict(map="{size: [10, 3], resolution: 1.0, obstacles: [{rect: [[0, 0], [9, 0]]}, {rect: [[0, 2], [9, 2]]}]}",
                start="[5, 1]", goal="[2, 1]", start_heading="90")
    path = tmp_path / "m.yaml"
    path.write_text(_with(**lane, vehicle="{steering: ackermann, turn_radius_m: 0.9}"))
    r = _cli("plan", str(path))
    assert r.returncode == 0, r.stderr
    assert "backs up where it cannot turn round: 1 of 1 legs (MAV_CMD_DO_SET_REVERSE in its mission)" \
        in r.stdout and r.stdout.rstrip().endswith("backing up")
    out = tmp_path / "m.waypoints"
    r = _cli("plan", str(path), "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert [row.split("\t")[3:5] for row in out.read_text().splitlines()[2:3]] == [["194", "1.000000"]]
    path.write_text(_with(**lane, vehicle="{steering: ackermann, turn_radius_m: 0.9, reverse: false}"))
    r = _cli("plan", str(path))
    assert r.returncode == 3, r.stderr
    assert "no route a car turning no tighter than 0.9 m (vehicle.turn_radius_m) can drive from (5,1) to goal " \
           "(2,1), forward (vehicle.reverse is false)" in r.stderr and "Traceback" not in r.stderr


def test_cli_planning_limit_exit_3(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(_with(planner="{max_expansions: 3}"))
    r = _cli("plan", str(path))
    assert r.returncode == 3 and "max_expansions = 3" in r.stderr


def test_cli_paper_method_dead_end_is_reported(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    # A wall across the goal quadrant, open only to the north: the quadrant rule cannot go round.
    path.write_text(_with(goal="[7, 0]"))
    r = _cli("plan", str(path), "--algorithm", "paper")
    assert r.returncode == 3 and "dead-ended" in r.stderr
    assert _cli("plan", str(path)).returncode == 0


def test_usage_errors_are_one_line() -> None:
    for args in (["plan", "x.yaml", "--turn-cost", "abc"], ["plan", "x.yaml", "--connectivity", "5"],
                 ["plan", "x.yaml", "--turn-cost", "inf"], ["plan"], ["fly"]):
        r = _cli(*args)
        assert r.returncode == 2, args
        assert r.stderr.strip().count("\n") == 0 and r.stderr.startswith("rover-planner"), r.stderr


def test_png_must_be_png_and_nothing_is_written_first(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(GOOD)
    out = tmp_path / "r.waypoints"
    r = _cli("plan", str(path), "--out", str(out), "--png", str(tmp_path / "r.txt"))
    assert r.returncode == 2 and "must name a .png file" in r.stderr and not out.exists()


def test_start_inside_clearance_may_drive_out(tmp_path: Path) -> None:
    # Obstacles beside the start put it inside the clearance zone: it may still leave, between them.
    path = tmp_path / "m.yaml"
    path.write_text(_with(map="{size: [10, 10], resolution: 1.0, obstacles: [{rect: [[1, 1], [1, 1]]}]}",
                          vehicle="{radius_m: 0.8}"))
    assert _cli("plan", str(path)).returncode == 0
    path.write_text(_with(map="{size: [10, 10], resolution: 1.0, obstacles: [{rect: [[1, 0], [1, 0]]}, "
                              "{rect: [[0, 1], [0, 1]]}]}", vehicle="{radius_m: 0.8}"))
    r = _cli("plan", str(path))
    assert r.returncode == 3 and "(0,0) is enclosed" in r.stderr and str(path) in r.stderr


def test_turn_cost_auto_overrides_the_mission(tmp_path: Path) -> None:
    path = tmp_path / "m.yaml"
    path.write_text(_with(planner="{turn_cost_m: 3}"))
    r = _cli("plan", str(path), "--turn-cost", "auto", "--json")
    assert r.returncode == 0 and '"turn_cost_m": 7.0' in r.stdout


def test_multi_goal_tour_is_optimal_as_a_whole(tmp_path: Path) -> None:
    # Arriving at the first goal from the east makes the second goal one straight move away.
    path = tmp_path / "m.yaml"
    path.write_text("origin: {lat: 0, lon: 0}\nmap: {size: [8, 3], resolution: 0.25}\nstart: [7, 2]\n"
                    "goals: [[4, 0], [4, 1]]\nplanner: {turn_cost_m: 7, heuristic: euclidean}\n")
    r = _cli("plan", str(path), "--json")
    assert r.returncode == 0, r.stderr
    assert '"cost": 15.5' in r.stdout


def test_out_of_memory_is_a_clean_error(tmp_path: Path) -> None:
    # 8000 x 8000 cells with 8 headings needs ~4.6 GB of search state; allow the process 2 GB.
    path = tmp_path / "m.yaml"
    path.write_text("origin: {lat: 0, lon: 0}\nmap: {size: [8000, 8000], resolution: 0.1}\nstart: [0, 0]\n"
                    "goal: [7999, 7999]\nplanner: {connectivity: 8}\n")
    script = ("import resource, sys; resource.setrlimit(resource.RLIMIT_AS, (2 << 30, 2 << 30)); "
              "from rover_planner.cli.main import main; sys.exit(main(sys.argv[1:]))")
    r = subprocess.run([sys.executable, "-c", script, "plan", str(path)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 3, r.stderr
    assert "not enough memory" in r.stderr and "Traceback" not in r.stderr
