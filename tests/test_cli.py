"""`rover-planner plan`: the JSON fields, waypoint files that round-trip, and the PNG."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import MISSIONS

from rover_planner.mission.waypoint_files import read_waypoint_file

FIELDS = {"algorithm", "connectivity", "turn_cost_m", "length_m", "turns", "heading_change_deg", "cost", "cells",
          "waypoints", "expanded", "heuristic", "plan_ms", "legs_mended", "legs_not_clear", "intrusion_m"}


def _plan(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "rover_planner", "plan", *args], capture_output=True, text=True,
                          timeout=120)


def test_plan_json_has_the_documented_fields() -> None:
    r = _plan(str(MISSIONS / "paper_setup1.yaml"), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out.keys() >= FIELDS
    assert out["algorithm"] == "amended" and out["connectivity"] == 4
    assert out["cells"][0] == [0, 0] and out["cells"][-1] == [7, 6]
    assert out["turns"] == 1 and out["length_m"] == 13.0
    assert out["heuristic"] == "manhattan"  # a 10x10 search ends long before the distance field would pay
    assert out["cost"] == pytest.approx(out["length_m"] + out["turn_cost_m"] * out["heading_change_deg"] / 90)
    assert [(w["x"], w["y"]) for w in out["waypoints"]] == [(0, 0), (0, 6), (7, 6)]
    assert (out["legs_mended"], out["legs_not_clear"], out["intrusion_m"]) == (0, 0, 0.0)
    home = out["waypoints"][0]  # ArduPilot SITL's --home for this start: the start cell's centre, 584 m, facing 0
    assert out["sitl_home"] == f"{home['lat']:.7f},{home['lon']:.7f},584,{out['start_heading'] or 0:g}"


def test_overrides_change_the_search() -> None:
    r = _plan(str(MISSIONS / "paper_setup1.yaml"), "--json", "--algorithm", "astar", "--connectivity", "8",
              "--turn-cost", "0")
    out = json.loads(r.stdout)
    assert (out["algorithm"], out["connectivity"], out["turn_cost_m"]) == ("astar", 8, 0.0)
    assert out["length_m"] < 13.0  # diagonals shorten the route


@pytest.mark.parametrize("suffix", [".waypoints", ".plan"])
def test_out_files_round_trip(tmp_path: Path, suffix: str) -> None:
    out = tmp_path / f"route{suffix}"
    r = _plan(str(MISSIONS / "warehouse.yaml"), "--json", "--out", str(out))
    assert r.returncode == 0, r.stderr
    plan = json.loads(r.stdout)
    mission = read_waypoint_file(out)
    # Home is item 0 (the start); the route's turning points follow it.
    first = plan["waypoints"][0]
    assert abs(mission.home.lat - first["lat"]) < 1e-7 and abs(mission.home.lon - first["lon"]) < 1e-7
    assert len(mission.waypoints) == len(plan["waypoints"]) - 1
    for got, want in zip(mission.waypoints, plan["waypoints"][1:], strict=True):
        assert abs(got.lat - want["lat"]) < 1e-7 and abs(got.lon - want["lon"]) < 1e-7


def test_png_compare(tmp_path: Path) -> None:
    png = tmp_path / "r.png"
    r = _plan(str(MISSIONS / "paper_setup2.yaml"), "--png", str(png), "--compare")
    assert r.returncode == 0, r.stderr
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000


def test_human_summary() -> None:
    r = _plan(str(MISSIONS / "paper_setup3.yaml"))
    assert r.returncode == 0
    assert "route: 10.00 m, 1 turn " in r.stdout and "(6,4)" in r.stdout


def test_unwritable_out_is_a_clean_error(tmp_path: Path) -> None:
    r = _plan(str(MISSIONS / "paper_setup1.yaml"), "--out", str(tmp_path / "no" / "such" / "dir" / "r.waypoints"))
    assert r.returncode == 2 and "Traceback" not in r.stderr and "cannot write" in r.stderr
