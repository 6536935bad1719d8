"""The stub drives: AUTO to the end, pivot turns at the pivot rate, collisions, lidar against a wall."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import NO_BOOT, command, running_stub, upload, wait_for, wall_mission

from rover_planner.mission.geo import enu_to_geo
from sitl_stub.link import Link
from sitl_stub.sim import RATE_HZ, Simulator
from sitl_stub.vehicle import Leg, VehicleState, step


def geo(mission, east, north):
    p = enu_to_geo(mission.origin, east, north)
    return p.lat, p.lon


def test_auto_mission_runs_to_the_end_in_order():
    mission = wall_mission()
    # From (2.25, 5.25) east to (8, 5.25), north to (8, 8), east to (12, 8): two pivots of 90 degrees.
    route = [geo(mission, 8.0, 5.25), geo(mission, 8.0, 8.0), geo(mission, 12.0, 8.0)]
    with running_stub(mission, speedup=25.0) as (sim, gcs):
        assert upload(gcs, route) == mavlink.MAV_MISSION_ACCEPTED
        assert command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert command(gcs, mavlink.MAV_CMD_DO_SET_MODE, 1, 10) == mavlink.MAV_RESULT_ACCEPTED
        reached = []
        deadline = time.monotonic() + 30
        while len(reached) < 3 and time.monotonic() < deadline:
            msg = gcs.recv_match(type=["MISSION_ITEM_REACHED", "STATUSTEXT"], blocking=True, timeout=0.5)
            if msg is not None and msg.get_type() == "MISSION_ITEM_REACHED":
                reached.append(msg.seq)
        assert reached == [1, 2, 3]
        # As Rover's ModeAuto::exit_mission (MIS_DONE_BEHAVE 0): the rover stops and stays in AUTO.
        done = wait_for(gcs, "STATUSTEXT", condition=lambda m: m.text == "Mission Complete")
        assert done.severity == mavlink.MAV_SEVERITY_NOTICE
        wait_for(gcs, "HEARTBEAT", condition=lambda m: m.custom_mode == 10)
        pos = wait_for(gcs, "GLOBAL_POSITION_INT")
        lat, lon = route[-1]
        assert math.hypot((pos.lat / 1e7 - lat) * 111_320, (pos.lon / 1e7 - lon) * 111_320 * 0.815) < 0.6
        assert sim.collisions == 0 and sim.vehicle.pivot_time > 2.5  # two 90-degree pivots at 60 deg/s


@pytest.mark.parametrize(("angle", "rate"), [(90.0, 60.0), (180.0, 45.0), (120.0, 90.0)])
def test_pivot_takes_angle_over_rate(angle, rate):
    from sitl_stub.params import Params

    p = Params.defaults()
    p.set("WP_PIVOT_RATE", rate)
    v = VehicleState(x=10.0, y=10.0, heading=0.0)
    r = math.radians(angle)
    leg = Leg((10.0, 10.0), (10.0 + 20 * math.sin(r), 10.0 + 20 * math.cos(r)))
    t = 0.0
    dt = 1.0 / RATE_HZ
    while v.speed == 0.0 and t < 20:
        step(v, leg, p, dt)
        t += dt
    # Rotate until within 5 degrees of the leg, then drive: (angle - 5) / rate, to a step.
    assert v.pivot_time == pytest.approx((angle - 5.0) / rate, abs=2 * dt + 0.05)


def test_collision_stops_the_rover_in_hold_and_is_reported_when_asked():
    mission = wall_mission()
    with running_stub(mission, speedup=25.0, report_collisions=True) as (sim, gcs):
        # A waypoint beyond the hidden wall at x = 15 m: the rover drives into it.
        assert upload(gcs, [geo(mission, 18.0, 5.25)]) == mavlink.MAV_MISSION_ACCEPTED
        command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        command(gcs, mavlink.MAV_CMD_DO_SET_MODE, 1, 10)
        text = wait_for(gcs, "STATUSTEXT", timeout=30, condition=lambda m: m.text.startswith("collision at"))
        assert text.severity == mavlink.MAV_SEVERITY_CRITICAL
        wait_for(gcs, "HEARTBEAT", condition=lambda m: m.custom_mode == 4)
        assert sim.collisions == 1
        # The footprint (0.3 m) never overlaps the wall's face at x = 15 m.
        assert sim.vehicle.x <= 15.0 - 0.3 + 1e-9


def test_lidar_sees_the_wall_at_the_right_distance():
    mission = wall_mission()
    with running_stub(mission) as (_, gcs):
        msg = wait_for(gcs, "OBSTACLE_DISTANCE")
        assert msg.frame == mavlink.MAV_FRAME_BODY_FRD and msg.increment_f == 5.0 and len(msg.distances) == 72
        max_cm = msg.max_distance
        # Facing east at (2.25, 5.25): the wall at 15 m is beyond the 8 m range, and the map's edge is
        # no obstacle to the lidar: every sector reads "nothing in range".
        assert list(msg.distances) == [max_cm + 1] * 72
        sensor = wait_for(gcs, "DISTANCE_SENSOR")
        assert sensor.orientation == mavlink.MAV_SENSOR_ROTATION_NONE and sensor.current_distance == max_cm + 1


def test_lidar_ranges_against_a_known_wall_in_the_simulator():
    mission = wall_mission()
    link = Link("udpin:127.0.0.1:0")
    try:
        sim = Simulator(mission, link, **NO_BOOT)
        sim.vehicle.x, sim.vehicle.y, sim.vehicle.heading = 11.0, 5.0, 90.0  # 4 m west of the wall
        d = sim.lidar_scan()
        assert d[0] == pytest.approx(4.0, abs=0.02)
        # Off-axis sectors see the same plane at 4 / cos(angle).
        for sector in (4, 8, 64, 68):
            angle = math.radians(sector * 5.0)
            assert d[sector] == pytest.approx(4.0 / abs(math.cos(angle)), rel=0.03)
        assert np.isinf(d[36]) or d[36] > 7.9  # behind: open field for 8 m
    finally:
        link.close()
