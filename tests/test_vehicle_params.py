"""The vehicle's own WP_RADIUS / WP_PIVOT_ANGLE, read over the parameter protocol, are what the planner plans for."""

from __future__ import annotations

import json

from sitl_harness import simulator_thread, wall_mission

from rover_planner.mavlink.param_client import read_params
from rover_planner.mavlink.vehicle_commands import connect, wait_vehicle
from rover_planner.operations.mission_runner import MissionRun
from rover_planner.telemetry.log_reader import LogReader
from rover_planner.telemetry.recorder import Recorder
from rover_planner.telemetry.run_log import RunLog


def _read(tmp_path, params: dict[str, float], frame: str = "skid") -> tuple[MissionRun, list[str], list[dict], dict]:
    """MissionRun.read_vehicle_params against a simulated vehicle set to `params`: the run, what it showed,
    the planner events it logged, and a direct read of WP_RADIUS and a parameter nobody has."""
    mission = wall_mission()  # says wp_radius_m 0.3, nothing of steering: skid, TURN_RADIUS 0.9 m
    with simulator_thread(mission, speedup=10.0, frame=frame) as sim:
        for name, value in params.items():
            sim.params.set(name, value)
        conn = connect(f"udpout:127.0.0.1:{sim.link.address[1]}")
        rec = Recorder(tmp_path / "run.mcap")
        try:
            vehicle = wait_vehicle(conn, 10)
            got = read_params(conn, vehicle, ["WP_RADIUS", "NO_SUCH_PARAM"], timeout_s=0.3, retries=2)
            shown: list[str] = []
            run = MissionRun(conn, vehicle, mission, mission.planner, mission.grid.blocked, show=shown.append,
                             log=RunLog(rec, mission))
            run.read_vehicle_params()
        finally:
            conn.close()
            rec.close()
    events = [json.loads(m.data) for ch, m in LogReader(tmp_path / "run.mcap").messages()
              if ch.topic == "/planner/events"]
    return run, shown, events, got


def test_the_vehicles_wp_radius_is_planned_for_not_the_missions(tmp_path):
    run, shown, events, got = _read(tmp_path, {"WP_RADIUS": 2.0})  # ArduPilot's default
    assert got == {"WP_RADIUS": 2.0}  # and nothing for a parameter the vehicle does not have
    assert run.mission.vehicle.wp_radius_m == 2.0
    assert run.mission.vehicle.pivot_angle_deg == wall_mission().vehicle.pivot_angle_deg  # the same on both
    assert [(e["kind"], e["WP_RADIUS"]) for e in events] == [("vehicle_params", 2.0)]
    assert "the mission says WP_RADIUS 0.3" in events[0]["message"]
    assert shown == [events[0]["message"] + "\n"]  # said on the terminal too, not only in the log


def test_a_vehicle_that_steers_like_a_car_is_planned_for_as_one(tmp_path):
    run, shown, events, _ = _read(tmp_path, {"TURN_RADIUS": 1.5}, frame="ackermann")
    assert (run.mission.vehicle.steering, run.mission.vehicle.turn_radius_m) == ("ackermann", 1.5)
    frame = [e for e in events if e["kind"] == "vehicle_frame"]
    assert len(frame) == 1 and frame[0]["turn_radius_m"] == 1.5 and frame[0]["steering"] == "ackermann"
    assert "steers like a car (TURN_RADIUS 1.5 m): planning routes it can drive" in frame[0]["message"]
    assert frame[0]["message"] + "\n" in shown


def test_the_vehicles_acceleration_and_pivot_rate_are_what_turns_cost(tmp_path):
    # ArduPilot's ATC_ACCEL_MAX and WP_PIVOT_RATE set what a pivot costs and how long the route takes.
    run, _, _, _ = _read(tmp_path, {"ATC_ACCEL_MAX": 0.5, "WP_PIVOT_RATE": 30.0})
    assert (run.mission.vehicle.accel_m_s2, run.mission.vehicle.pivot_rate_deg_s) == (0.5, 30.0)
