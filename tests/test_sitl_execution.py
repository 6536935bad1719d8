"""Mission execution in simulated time, in-process: hold times, speed changes, RTL, GUIDED, determinism."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import GCS, NO_BOOT, load, run_until, wall_mission

from rover_planner.mission.geo import enu_to_geo
from sitl_stub.link import Link
from sitl_stub.sim import AUTO, GUIDED, RATE_HZ, Simulator


@pytest.fixture
def sim():
    link = Link("udpin:127.0.0.1:0")
    yield Simulator(wall_mission(), link, speedup=float("inf"), **NO_BOOT)
    link.close()

def test_hold_time_speed_change_and_rtl(sim):
    load(sim, [(178, 0, 1.0, 0, 0), (16, 3.0, 0, 6.0, 5.25), (16, 0, 0, 10.0, 5.25), (20, 0, 0, 0, 0)])
    sim.arm(True, False)
    assert sim.set_mode(AUTO)
    run_until(sim, lambda: 2 in sim.reached)
    reached_at = sim.t
    run_until(sim, lambda: 3 in sim.reached)
    # Item 2 is reported after its 3 s loiter (ModeAuto::verify_command_callback reports a command once it
    # is complete): 3.75 m at the 1 m/s DO_CHANGE_SPEED asked for, then 3 s; then 4 m more at 1 m/s.
    assert reached_at > 3.75 / 1.0 * 0.8 + 3.0
    assert sim.t - reached_at > 4.0 / 1.0 * 0.8
    assert sim.vehicle.speed <= 1.0 + 1e-9
    run_until(sim, lambda: sim.mission_complete)
    assert sim.reached == [2, 3, 4] and sim.mode == AUTO  # Rover stays in AUTO, stopped, at the end
    assert math.hypot(sim.vehicle.x - 2.25, sim.vehicle.y - 5.25) < 0.5  # back home


def test_guided_reposition_goes_there(sim):
    sim.arm(True, False)
    p = enu_to_geo(sim.origin, 8.0, 8.0)
    assert sim.reposition(p.lat, p.lon) and sim.mode == GUIDED
    run_until(sim, lambda: sim.guided is None)
    assert math.hypot(sim.vehicle.x - 8.0, sim.vehicle.y - 8.0) <= sim.params["WP_RADIUS"] + 0.05


def test_same_inputs_same_trajectory():
    def drive() -> list[tuple[float, float, float]]:
        link = Link("udpin:127.0.0.1:0")
        try:
            s = Simulator(wall_mission(), link, speedup=float("inf"), **NO_BOOT)
            load(s, [(16, 0, 0, 8.0, 5.25), (16, 0, 0, 8.0, 8.5), (16, 0, 0, 3.0, 8.5)])
            s.arm(True, False)
            s.set_mode(AUTO)
            out = []
            for _ in range(40 * RATE_HZ):
                s.step(1.0 / RATE_HZ)
                out.append((s.vehicle.x, s.vehicle.y, s.vehicle.heading))
            return out
        finally:
            link.close()

    assert drive() == drive()


def test_no_speed_tunnels_through_a_thin_wall():
    from rover_planner.mission.schema import parse_mission

    mission = parse_mission("origin: {lat: -35.36, lon: 149.16}\nmap: {size: [400, 40], resolution: 0.25}\n"
                            "world: {obstacles: [{rect: [[240, 0], [240, 39]]}]}\nstart: [4, 20]\n"
                            "start_heading: 90\ngoal: [380, 20]\nvehicle: {radius_m: 0.0}\n", "thin.yaml")
    link = Link("udpin:127.0.0.1:0")
    try:
        s = Simulator(mission, link, speedup=float("inf"), **NO_BOOT)
        s.params.set("WP_SPEED", 100.0)
        s.params.set("ATC_ACCEL_MAX", 9.0)
        load(s, [(16, 0, 0, 95.0, 5.125)])
        s.arm(True, False)
        s.set_mode(AUTO)
        run_until(s, lambda: s.collisions > 0 or s.mode != AUTO, limit_s=60)
        assert s.collisions == 1 and s.vehicle.x < 60.0  # stopped before the wall's face at 60 m
    finally:
        link.close()


def test_item_after_the_final_ack_is_an_error(sim):
    acks = []
    sim.missions.send = lambda msg, peer: acks.append(msg) if msg.get_type() == "MISSION_ACK" else None
    load(sim, [(16, 0, 0, 6.0, 5.25)])
    assert [a.type for a in acks] == [mavlink.MAV_MISSION_ACCEPTED]
    # The GCS never saw that ACK and sends the last item again: ArduPilot is no longer receiving
    # (GCS_MAVLINK::handle_mission_item, "!prot->receiving") and answers MAV_MISSION_ERROR.
    sim.missions.handle(mavlink.MAVLink_mission_item_int_message(1, 1, 1, 6, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0.0, 0),
                        GCS)
    assert [a.type for a in acks] == [mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_ERROR]


def test_integer_params_hold_whole_numbers(sim):
    assert sim.params.set("WP_PIVOT_ANGLE", 45.7) and sim.params["WP_PIVOT_ANGLE"] == 46.0
    assert sim.params.set("WP_SPEED", 1.25) and sim.params["WP_SPEED"] == 1.25
