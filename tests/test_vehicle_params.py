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


def test_the_vehicles_wp_radius_is_planned_for_not_the_missions(tmp_path):
    mission = wall_mission()  # says wp_radius_m 0.3; the vehicle is set to 2 m, as ArduPilot's default
    with simulator_thread(mission, speedup=10.0) as sim:
        sim.params.set("WP_RADIUS", 2.0)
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
    assert got == {"WP_RADIUS": 2.0}  # and nothing for a parameter the vehicle does not have
    assert run.mission.vehicle.wp_radius_m == 2.0
    assert run.mission.vehicle.pivot_angle_deg == mission.vehicle.pivot_angle_deg  # the same on both
    events = [json.loads(m.data) for ch, m in LogReader(tmp_path / "run.mcap").messages()
              if ch.topic == "/planner/events"]
    assert [(e["kind"], e["WP_RADIUS"]) for e in events] == [("vehicle_params", 2.0)]
    assert "the mission says WP_RADIUS 0.3" in events[0]["message"]
    assert shown == [events[0]["message"] + "\n"]  # said on the terminal too, not only in the log


def test_a_vehicle_that_steers_like_a_car_is_planned_for_as_one(tmp_path):
    mission = wall_mission()  # says nothing of steering: skid, TURN_RADIUS 0.9 m
    with simulator_thread(mission, speedup=10.0, frame="ackermann") as sim:
        sim.params.set("TURN_RADIUS", 1.5)
        conn = connect(f"udpout:127.0.0.1:{sim.link.address[1]}")
        rec = Recorder(tmp_path / "run.mcap")
        try:
            vehicle = wait_vehicle(conn, 10)
            shown: list[str] = []
            run = MissionRun(conn, vehicle, mission, mission.planner, mission.grid.blocked, show=shown.append,
                             log=RunLog(rec, mission))
            run.read_vehicle_params()
        finally:
            conn.close()
            rec.close()
    assert (run.mission.vehicle.steering, run.mission.vehicle.turn_radius_m) == ("ackermann", 1.5)
    events = [json.loads(m.data) for ch, m in LogReader(tmp_path / "run.mcap").messages()
              if ch.topic == "/planner/events"]
    frame = [e for e in events if e["kind"] == "vehicle_frame"]
    assert len(frame) == 1 and frame[0]["turn_radius_m"] == 1.5 and frame[0]["steering"] == "ackermann"
    assert "steers like a car (TURN_RADIUS 1.5 m): planning routes it can drive" in frame[0]["message"]
    assert frame[0]["message"] + "\n" in shown


def test_the_vehicles_acceleration_and_pivot_rate_are_what_turns_cost(tmp_path):
    # ArduPilot's ATC_ACCEL_MAX and WP_PIVOT_RATE set what a pivot costs and how long the route takes.
    mission = wall_mission()
    with simulator_thread(mission, speedup=10.0) as sim:
        sim.params.set("ATC_ACCEL_MAX", 0.5)
        sim.params.set("WP_PIVOT_RATE", 30.0)
        conn = connect(f"udpout:127.0.0.1:{sim.link.address[1]}")
        rec = Recorder(tmp_path / "run.mcap")
        try:
            run = MissionRun(conn, wait_vehicle(conn, 10), mission, mission.planner, mission.grid.blocked,
                             show=lambda text: None, log=RunLog(rec, mission))
            run.read_vehicle_params()
        finally:
            conn.close()
            rec.close()
    assert (run.mission.vehicle.accel_m_s2, run.mission.vehicle.pivot_rate_deg_s) == (0.5, 30.0)
