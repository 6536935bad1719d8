"""Clearance is watched from the vehicle's own position, whatever the autopilot: a rover centre within its
radius of a blocked cell is a violation, inside one a collision, each spell reported once as it begins; a rover
in AUTO that neither moves nor turns is stalled against something unseen; a lidar report is placed only from a
heading of its moment. The vehicle's messages are real pymavlink frames, packed and parsed as they would arrive."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import wall_mission

from rover_planner.common.errors import VehicleError
from rover_planner.mavlink.vehicle_commands import ROVER_MODES, Vehicle
from rover_planner.mission.geo import enu_to_geo
from rover_planner.operations.mission_runner import STALL_LIMIT, UNKNOWN_HDG, MissionRun
from rover_planner.telemetry.log_reader import LogReader
from rover_planner.telemetry.recorder import Recorder
from rover_planner.telemetry.run_log import RunLog

VEHICLE = Vehicle(1, 1, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, mavlink.MAV_TYPE_GROUND_ROVER)


def _arrived(msg: mavlink.MAVLink_message) -> mavlink.MAVLink_message:
    """`msg` as the ground station receives it from vehicle 1: packed, then parsed."""
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    return mav.decode(bytearray(msg.pack(mav)))


def _at(run: MissionRun, t_s: float, east: float, north: float, heading: float | None = None) -> None:
    p = enu_to_geo(run.mission.origin, east, north)
    hdg = UNKNOWN_HDG if heading is None else round(heading * 100)
    run.observe(_arrived(mavlink.MAVLink_global_position_int_message(
        int(t_s * 1000), round(p.lat * 1e7), round(p.lon * 1e7), 584000, 0, 0, 0, 0, hdg)))


def _heartbeat(run: MissionRun, mode: int, armed: bool = True) -> None:
    run.observe(_arrived(mavlink.MAVLink_heartbeat_message(
        mavlink.MAV_TYPE_GROUND_ROVER, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
        mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if armed else 0),
        mode, mavlink.MAV_STATE_ACTIVE, 3)))


def _run(tmp_path, shown: list[str]) -> tuple[MissionRun, Recorder]:
    mission = wall_mission()  # 0.5 m cells, radius 0.3 m
    known = np.zeros_like(mission.grid.blocked)
    known[10, 12] = True  # the square [6, 6.5] x [5, 5.5]
    rec = Recorder(tmp_path / "run.mcap")
    return MissionRun(None, VEHICLE, mission, mission.planner, known, show=shown.append,
                      log=RunLog(rec, mission)), rec


def _events(path) -> list[dict]:
    return [json.loads(m.data) for ch, m in LogReader(path).messages() if ch.topic == "/planner/events"]


def test_a_pass_near_a_blocked_cell_and_through_it_is_one_spell_with_one_collision(tmp_path):
    shown: list[str] = []
    run, rec = _run(tmp_path, shown)
    track = [(4.0, 5.25), (5.5, 5.25), (5.8, 5.25), (6.25, 5.25), (6.7, 5.25), (7.5, 5.25), (8.0, 5.25),
             (5.75, 4.85)]  # clear, clear (0.5 m), within 0.3 m, inside, within, clear, clear, within again
    for i, (e, n) in enumerate(track):
        _at(run, i * 0.1, e, n)
    rec.close()
    s = run.summary
    assert (s.clearance_violations, s.collisions) == (2, 1)
    assert s.min_clearance_m == 0.0
    kinds = [(e["kind"], e.get("inside")) for e in _events(tmp_path / "run.mcap")]
    assert kinds == [("clearance", False), ("clearance", True), ("clearance", False), ("clearance", False)]
    assert shown[0].startswith("clearance violation: the rover at (5.80, 5.25) m has its centre 0.20 m from a blocked")
    assert shown[1].startswith("collision: the rover's centre is inside blocked cell (12, 10)")
    assert len(shown) == 3  # the two violations and the collision; "clear again" goes only to the log


def test_a_rover_that_stops_moving_in_auto_is_stalled_and_replans(tmp_path):
    shown: list[str] = []
    run, rec = _run(tmp_path, shown)
    _heartbeat(run, ROVER_MODES["AUTO"])
    for i in range(40):  # 4 s at (3, 5.25), facing east, nothing known in the way
        _at(run, i * 0.1, 3.0, 5.25, heading=90.0)
    rec.close()
    assert run.summary.collisions == 1 and run.collided  # act() will replan from here
    assert run.known[10, 6] or run.known[10, 7]  # what it pushes against, marked just ahead (east) of it
    assert shown[0].startswith("stalled: the rover has not moved for 3.0 s in AUTO at (3.00, 5.25)")


def test_a_rover_that_stalls_again_and_again_where_it_stands_is_stuck(tmp_path):
    # Pinned against a wall it already knows, it gets the same route after every stall: after STALL_LIMIT
    # of them the run gives up (and drive() holds the rover), rather than replan for ever.
    shown: list[str] = []
    run, _ = _run(tmp_path, shown)
    _heartbeat(run, ROVER_MODES["AUTO"])
    t = 0.0
    with pytest.raises(VehicleError, match=r"^vehicle 1 is stuck at \(3.00, 5.25\): it stalled 6 times in a row"):
        for _ in range(STALL_LIMIT + 1):
            for _ in range(32):
                _at(run, t, 3.0, 5.25, heading=90.0)
                t += 0.1
            assert run.collided
            run.collided = False  # act() replanned
    assert run.summary.collisions == STALL_LIMIT + 1 and len(shown) == STALL_LIMIT + 1


def test_a_rover_holding_is_not_stalled(tmp_path):
    run, rec = _run(tmp_path, [])
    _heartbeat(run, ROVER_MODES["HOLD"])
    for i in range(40):
        _at(run, i * 0.1, 3.0, 5.25)
    rec.close()
    assert run.summary.collisions == 0 and not run.collided


def _lidar_ahead(run: MissionRun, t_s: float, cm: int, heading_s: float, yaw: float, gpi_hdg: float | None) -> None:
    """ATTITUDE at `heading_s`, then a position and a report at `t_s`: one reading `cm` straight ahead."""
    run.observe(_arrived(mavlink.MAVLink_attitude_message(int(heading_s * 1000), 0, 0, math.radians(yaw), 0, 0, 0)))
    _at(run, t_s, 3.1, 5.25, heading=gpi_hdg)
    distances = [cm] + [801] * 71  # 801: nothing within 8 m
    run.observe(_arrived(mavlink.MAVLink_obstacle_distance_message(
        int(t_s * 1e6), mavlink.MAV_DISTANCE_SENSOR_LASER, distances, 5, 10, 800, 5.0, 0.0,
        mavlink.MAV_FRAME_BODY_FRD)))


def test_a_lidar_report_takes_its_heading_from_the_position_of_its_moment(tmp_path):
    # ATTITUDE lost for 0.2 s (it said north); GLOBAL_POSITION_INT of the report's moment says east.
    run, rec = _run(tmp_path, [])
    before = run.known.copy()
    _lidar_ahead(run, 1.0, 110, heading_s=0.8, yaw=0.0, gpi_hdg=90.0)
    rec.close()
    new = np.argwhere(run.known & ~before)
    assert new.tolist() == [[10, 8]]  # (4.2, 5.25): east of the rover, not north


def test_a_lidar_report_without_a_heading_of_its_moment_is_not_placed(tmp_path):
    # A pivot starts and stops at once: a heading 0.2 s old, carried forward, may put a wall a cell off.
    run, rec = _run(tmp_path, [])
    before = run.known.copy()
    _lidar_ahead(run, 1.0, 110, heading_s=0.8, yaw=0.0, gpi_hdg=None)
    _lidar_ahead(run, 2.0, 110, heading_s=2.0, yaw=0.0, gpi_hdg=None)  # a fresh ATTITUDE: placed
    rec.close()
    assert np.argwhere(run.known & ~before).tolist() == [[12, 6]]  # (3.1, 6.35): north, from the second only
