"""The stub as strict as ArduRover (V4.7.0-dev): boot, mission protocol, current item, commands, wording,
silent collisions, the Ackermann frame. Over real UDP with pymavlink where the protocol is the subject;
in-process, stepped in simulated time, where the physics is. Every wait is bounded."""

from __future__ import annotations

import math
import time
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import NO_BOOT, command, download, load, run_until, running_stub, upload, wait_for, wall_mission

from rover_planner.mission.geo import enu_to_geo
from sitl_stub.link import Link
from sitl_stub.sim import AUTO, HOLD, INITIALISING, RATE_HZ, Simulator
from sitl_stub.vehicle import course

NEVER = 1e6  # simulated seconds: a phase that does not end during the test


def geo(mission, east: float, north: float) -> tuple[float, float]:
    p = enu_to_geo(mission.origin, east, north)
    return p.lat, p.lon


def text(gcs: Any, wanted: str, timeout: float = 10.0) -> Any:
    return wait_for(gcs, "STATUSTEXT", timeout=timeout, condition=lambda m: m.text == wanted)


def command_says(gcs: Any, cmd: int, *params: float, timeout: float = 5.0) -> tuple[int, dict[str, int]]:
    """COMMAND_LONG once; its COMMAND_ACK result and the STATUSTEXTs (text: severity) that came before it."""
    p = list(params) + [0.0] * (7 - len(params))
    gcs.mav.command_long_send(1, 1, cmd, 0, *p)
    texts: dict[str, int] = {}
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        msg = gcs.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.5)
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            texts[msg.text] = msg.severity
        elif msg.command == cmd:
            return msg.result, texts
    raise AssertionError(f"no COMMAND_ACK for command {cmd}")


def test_booting_vehicle_is_initialising_and_refuses_missions_arming_and_modes():
    with running_stub(wall_mission(), boot_s=NEVER, ready_s=NEVER) as (_, gcs):
        hb = wait_for(gcs, "HEARTBEAT", condition=lambda m: m.get_srcSystem() == 1)
        assert hb.custom_mode == INITIALISING and hb.system_status == mavlink.MAV_STATE_CALIBRATING
        gcs.mav.mission_count_send(1, 1, 3, 0)
        assert wait_for(gcs, "MISSION_ACK").type == mavlink.MAV_MISSION_NO_SPACE
        assert text(gcs, "Only 0 items are supported").severity == mavlink.MAV_SEVERITY_WARNING
        result, texts = command_says(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert result == mavlink.MAV_RESULT_FAILED
        assert texts["PreArm: Mode not armable"] == mavlink.MAV_SEVERITY_CRITICAL
        result, texts = command_says(gcs, mavlink.MAV_CMD_DO_SET_MODE, 1, HOLD)
        assert result == mavlink.MAV_RESULT_FAILED and "Flight mode change failed" in texts
        gps = wait_for(gcs, "GPS_RAW_INT")
        pos = wait_for(gcs, "GLOBAL_POSITION_INT")
        assert gps.fix_type == 0 and (gps.lat, gps.lon, pos.lat, pos.lon) == (0, 0, 0, 0)


def test_booted_but_not_ready_refuses_arming_and_sends_no_home():
    with running_stub(wall_mission(), boot_s=0.0, ready_s=NEVER) as (_, gcs):
        wait_for(gcs, "HEARTBEAT", condition=lambda m: m.custom_mode == HOLD)
        result, texts = command_says(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert result == mavlink.MAV_RESULT_FAILED and "PreArm: Need Position Estimate" in texts
        assert command(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION) \
            == mavlink.MAV_RESULT_ACCEPTED
        assert gcs.recv_match(type="HOME_POSITION", blocking=True, timeout=1.0) is None


def test_ekf_reports_no_absolute_position_until_ready_and_a_reset_before_then_latches_an_internal_error():
    # What ArduRover SITL did to a planner that started its mission too early: DO_SET_MISSION_CURRENT with
    # reset resumes the mission in any mode, AR_WPNav has no EKF origin to place it, and arming fails from then on.
    with running_stub(wall_mission(), boot_s=0.0, ready_s=NEVER) as (_, gcs):
        ekf = wait_for(gcs, "EKF_STATUS_REPORT")
        assert ekf.flags == 0xA7 and not ekf.flags & mavlink.EKF_POS_HORIZ_ABS
        assert upload(gcs, [(2.0, 5.0), (6.0, 5.0)]) == mavlink.MAV_MISSION_ACCEPTED
        assert command(gcs, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 1, 1) == mavlink.MAV_RESULT_ACCEPTED
        result, texts = command_says(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert result == mavlink.MAV_RESULT_FAILED and "Arm: Internal errors 0x100000 l:239 flow_of_ctrl" in texts
    with running_stub(wall_mission(), **NO_BOOT) as (_, gcs):
        assert wait_for(gcs, "EKF_STATUS_REPORT").flags & mavlink.EKF_POS_HORIZ_ABS


def test_boot_then_ready_brings_gps_home_and_arming():
    with running_stub(wall_mission(), speedup=5.0, boot_s=0.5, ready_s=10.0) as (sim, gcs):
        wait_for(gcs, "HEARTBEAT", condition=lambda m: m.custom_mode == HOLD
                 and m.system_status == mavlink.MAV_STATE_STANDBY)
        assert text(gcs, "EKF3 IMU0 is using GPS", timeout=20).severity == mavlink.MAV_SEVERITY_INFO
        gps = wait_for(gcs, "GPS_RAW_INT", condition=lambda m: m.fix_type == 3)
        assert abs(gps.lat / 1e7 - sim.home.lat) < 1e-5
        assert command(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION) \
            == mavlink.MAV_RESULT_ACCEPTED
        home = wait_for(gcs, "HOME_POSITION")
        assert home.latitude == round(sim.home.lat * 1e7)
        assert command(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) \
            == mavlink.MAV_RESULT_ACCEPTED
        assert wait_for(gcs, "AUTOPILOT_VERSION").capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
        result, texts = command_says(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
        assert result == mavlink.MAV_RESULT_ACCEPTED and "Throttle armed" in texts


def test_upload_requests_mission_request_and_converts_float_items_as_ardupilot():
    mission = wall_mission()
    lat, lon = geo(mission, 8.0, 5.25)
    with running_stub(mission) as (_, gcs):
        gcs.mav.mission_count_send(1, 1, 2, 0)
        assert wait_for(gcs, ["MISSION_REQUEST", "MISSION_REQUEST_INT"]).get_type() == "MISSION_REQUEST"
        gcs.mav.mission_item_int_send(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0.0, 0)
        wait_for(gcs, "MISSION_REQUEST", condition=lambda m: m.seq == 1)
        gcs.mav.mission_item_int_send(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0.0, 0)  # a duplicate of item 0
        assert wait_for(gcs, "MISSION_ACK").type == mavlink.MAV_MISSION_INVALID_SEQUENCE  # the transfer goes on
        gcs.mav.mission_item_send(1, 1, 1, 3, 16, 0, 1, 0, 0, 0, 0, lat, lon, 0.0, 0)  # float32 lat/lon
        assert text(gcs, "got MISSION_ITEM; GCS should send MISSION_ITEM_INT").severity == mavlink.MAV_SEVERITY_WARNING
        assert wait_for(gcs, "MISSION_ACK").type == mavlink.MAV_MISSION_ACCEPTED
        item = download(gcs)[1]
        # AP_Mission::convert_MISSION_ITEM_to_MISSION_ITEM_INT: float32 * 1e7f, truncated
        assert item.x == int(np.float32(lat) * np.float32(1e7)) and item.y == int(np.float32(lon) * np.float32(1e7))
        assert item.y != round(lon * 1e7)  # what float32 loses at this longitude is lost on the vehicle too


def test_second_run_after_mission_complete_resumes_at_the_old_item_and_drives_nothing():
    """The user's report: a mission to Mission Complete, a new mission uploaded, arm, AUTO: ArduPilot stays
    in AUTO at the end, so AUTO again is no change, the complete mission is not restarted, and MISSION_CURRENT
    keeps the old last index."""
    mission = wall_mission()
    first = [geo(mission, 5.0, 5.25), geo(mission, 7.0, 5.25), geo(mission, 9.0, 5.25)]
    with running_stub(mission, speedup=25.0) as (sim, gcs):
        assert upload(gcs, first) == mavlink.MAV_MISSION_ACCEPTED
        assert command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert command(gcs, mavlink.MAV_CMD_DO_SET_MODE, 1, AUTO) == mavlink.MAV_RESULT_ACCEPTED
        assert text(gcs, "Mission Complete", timeout=30).severity == mavlink.MAV_SEVERITY_NOTICE
        wait_for(gcs, "HEARTBEAT", condition=lambda m: m.custom_mode == AUTO)
        assert upload(gcs, [geo(mission, 9.0, 8.0)]) == mavlink.MAV_MISSION_ACCEPTED
        assert command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert command(gcs, mavlink.MAV_CMD_DO_SET_MODE, 1, AUTO) == mavlink.MAV_RESULT_ACCEPTED
        cur = wait_for(gcs, "MISSION_CURRENT")
        assert cur.seq == 3 and cur.total == 1 and cur.mission_state == mavlink.MISSION_STATE_COMPLETE
        x = sim.vehicle.x
        deadline = time.monotonic() + 2
        while time.monotonic() < deadline:
            gcs.recv_match(blocking=True, timeout=0.2)
        assert sim.vehicle.x == x and sim.reached == [1, 2, 3]  # nothing driven
        # Out of AUTO and back: AP_Mission::resume() starts a complete mission from its first item.
        assert command(gcs, mavlink.MAV_CMD_DO_SET_MODE, 1, HOLD) == mavlink.MAV_RESULT_ACCEPTED
        assert command(gcs, mavlink.MAV_CMD_DO_SET_MODE, 1, AUTO) == mavlink.MAV_RESULT_ACCEPTED
        wait_for(gcs, "MISSION_ITEM_REACHED", timeout=30)
        assert sim.reached == [1, 2, 3, 1]


def _sim(**options: Any) -> tuple[Simulator, Link]:
    link = Link("udpin:127.0.0.1:0")
    return Simulator(wall_mission(), link, speedup=float("inf"), **{**NO_BOOT, **options}), link


def test_current_item_is_kept_across_uploads_and_reset_by_a_disarm_outside_auto():
    sim, link = _sim()
    try:
        load(sim, [(16, 0, 0, 5.0, 5.25), (16, 0, 0, 7.0, 5.25), (16, 0, 0, 9.0, 5.25)])
        sim.arm(True, False)
        sim.set_mode(AUTO)
        run_until(sim, lambda: sim.current == 2, limit_s=30)
        texts: list[str] = []
        sim.statustext = lambda severity, t: texts.append(t)
        # Running in AUTO: the change detector restarts the current index of the new mission.
        load(sim, [(16, 0, 0, 5.0, 8.0), (16, 0, 0, 7.0, 8.0), (16, 0, 0, 9.0, 8.0)])
        assert sim.current == 2 and "Auto mission changed, restarted command" in texts
        assert sim.nav_item is not None and sim.nav_item.y == sim.missions.item(2).y
        # Stopped (HOLD): an upload keeps the index; AUTO resumes at it.
        sim.set_mode(HOLD)
        load(sim, [(16, 0, 0, 4.0, 5.25), (16, 0, 0, 6.0, 5.25), (16, 0, 0, 8.0, 5.25)])
        assert sim.current == 2 and sim._mission_current().mission_state == mavlink.MISSION_STATE_NOT_STARTED
        # A disarm outside AUTO resets the mission (AP_Arming_Rover::disarm).
        sim.arm(False, False)
        assert sim.current == 0
    finally:
        link.close()


def test_do_set_mission_current_and_mission_start_as_ardupilot():
    mission = wall_mission()
    route = [geo(mission, 5.0, 5.25), geo(mission, 7.0, 5.25)]
    with running_stub(mission) as (sim, gcs):
        assert upload(gcs, route) == mavlink.MAV_MISSION_ACCEPTED
        assert command(gcs, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 2) == mavlink.MAV_RESULT_ACCEPTED
        cur = wait_for(gcs, "MISSION_CURRENT", condition=lambda m: m.seq == 2)
        assert cur.mission_state == mavlink.MISSION_STATE_NOT_STARTED and cur.mission_mode == 0
        assert command(gcs, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 7) == mavlink.MAV_RESULT_DENIED
        assert command(gcs, mavlink.MAV_CMD_MISSION_START, 1, 2) == mavlink.MAV_RESULT_DENIED
        assert command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert command(gcs, mavlink.MAV_CMD_MISSION_START, 0, 0) == mavlink.MAV_RESULT_ACCEPTED
        assert wait_for(gcs, "MISSION_ITEM_REACHED", timeout=30).seq == 2  # resumed where it was set
        # param2 = 1: reset and resume, from item 1 again
        assert command(gcs, mavlink.MAV_CMD_DO_SET_MISSION_CURRENT, 1, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert sim.current == 1
        # MISSION_SET_CURRENT answers with exactly the seq asked for
        gcs.mav.mission_set_current_send(1, 1, 0)
        assert wait_for(gcs, "MISSION_CURRENT", condition=lambda m: m.seq == 0).seq == 0


def test_auto_without_mission_is_refused_in_ardupilot_words():
    with running_stub(wall_mission()) as (_, gcs):
        result, texts = command_says(gcs, mavlink.MAV_CMD_DO_SET_MODE, 1, AUTO)
        assert result == mavlink.MAV_RESULT_FAILED
        assert texts["No Mission. Can't set AUTO."] == mavlink.MAV_SEVERITY_NOTICE
        assert "Flight mode change failed" in texts


def test_collision_is_silent_by_default_and_the_mode_stays():
    sim, link = _sim()
    try:
        texts: list[str] = []
        sim.statustext = lambda severity, t: texts.append(t)
        load(sim, [(16, 0, 0, 18.0, 5.25)])  # beyond the hidden wall at x = 15 m
        sim.arm(True, False)
        sim.set_mode(AUTO)
        run_until(sim, lambda: sim.collisions > 0, limit_s=60)
        for _ in range(RATE_HZ):
            sim.step(1.0 / RATE_HZ)
        assert sim.mode == AUTO and not any("collision" in t for t in texts)
        assert sim.vehicle.x <= 15.0 - 0.3 + 1e-9  # still never through the wall
    finally:
        link.close()


def test_a_rover_that_hits_a_wall_at_a_shallow_angle_steers_off_it():
    # The world stops the footprint, not the steering: a disc turns freely where it stands. (It used to undo
    # the turn too, and a rover pressed into a wall within WP_PIVOT_ANGLE of its course stayed there for good.)
    sim, link = _sim()
    try:
        load(sim, [(16, 0, 0, 14.5, 9.0)])  # north along the hidden wall's face at x = 15 m
        sim.arm(True, False)
        sim.set_mode(AUTO)
        v = sim.vehicle
        v.x, v.y, v.heading = 14.69, 5.25, 45.0  # by the wall, heading into it, 45 degrees off the course
        run_until(sim, lambda: sim.collisions > 0, limit_s=5)
        run_until(sim, lambda: sim.reached == [1], limit_s=30)
        assert v.x <= 15.0 - 0.3 + 1e-9  # never through it
    finally:
        link.close()


def test_ackermann_cannot_pivot_and_turns_no_tighter_than_turn_radius():
    sim, link = _sim(frame="ackermann")
    try:
        assert (sim.params["SERVO1_FUNCTION"], sim.params["SERVO3_FUNCTION"]) == (26.0, 70.0)
        radius = sim.params["TURN_RADIUS"]
        assert radius == 0.9
        load(sim, [(16, 0, 0, 8.0, 5.25), (16, 0, 0, 8.0, 9.0), (16, 0, 0, 3.0, 9.0)])  # two 90-degree corners
        sim.arm(True, False)
        sim.set_mode(AUTO)
        v = sim.vehicle
        while not sim.mission_complete and sim.t < 120:
            sim.step(1.0 / RATE_HZ)
            # curvature at most 1 / TURN_RADIUS: no turning on the spot
            assert abs(math.radians(v.turn_rate)) <= v.speed / radius + 1e-9
        assert sim.mission_complete and v.pivot_time == 0.0 and sim.reached == [1, 2, 3]
    finally:
        link.close()


@pytest.mark.parametrize("frame", ["skid", "ackermann"])
def test_do_set_reverse_backs_up_after_the_waypoint_before_it_stopping_there_first(frame):
    # East to a waypoint that holds 1 s, DO_SET_REVERSE 1, back west to another: ArduPilot runs the do-command
    # once the first is reached, stops on a waypoint with a hold time, and drives tail first, its tail aimed
    # at the waypoint (no pivot, no turn: the rover faces east all the way back).
    sim, link = _sim(frame=frame)
    try:
        load(sim, [(16, 1, 0, 8.0, 5.25), (194, 1, 0, 0.0, 0.0), (16, 0, 0, 4.0, 5.25)])
        sim.arm(True, False)
        sim.set_mode(AUTO)
        v, speed_at_cusp, reversed_early = sim.vehicle, None, False
        while not sim.mission_complete and sim.t < 60:
            sim.step(1.0 / RATE_HZ)
            if sim.reached == [1] and speed_at_cusp is None:
                speed_at_cusp = v.speed
            reversed_early |= sim.reversed and not sim.reached
        assert sim.mission_complete and sim.reached == [1, 3] and not reversed_early  # (nav items only)
        assert speed_at_cusp is not None and speed_at_cusp <= 0.1  # stopped on it (the hold)
        assert abs(v.x - 4.0) < 0.5 and abs((v.heading - 90.0 + 180.0) % 360.0 - 180.0) < 5.0 and v.pivot_time == 0.0
        # The gear outlives the mission: HOLD keeps it, and so does AUTO entered to resume a mission
        # (ModeAuto::init_reversed_flag), so a forward mission with no DO_SET_REVERSE is driven tail first...
        sim.set_mode(HOLD)
        assert sim.reversed
        load(sim, [(16, 0, 0, 8.0, 5.25)])
        sim._set_current_cmd(1)
        sim.set_mode(AUTO)
        run_until(sim, lambda: v.speed > 0.3, limit_s=sim.t + 10)
        assert sim.reversed and v.backing  # tail first (a skid rover pivots its tail to the waypoint, a car cannot)
        assert frame == "ackermann" or abs((course(v) - 90.0 + 180.0) % 360.0 - 180.0) < 5.0
        # ... and one that says DO_SET_REVERSE 0 first is driven forward: set to item 1 while not running, the
        # do-command there is loaded and run when AUTO resumes the mission (AP_Mission::set_current_cmd, resume).
        sim.set_mode(HOLD)
        run_until(sim, lambda: v.speed == 0.0, limit_s=sim.t + 10)
        load(sim, [(194, 0, 0, 0.0, 0.0), (16, 0, 0, 4.0, 5.25)])
        sim._set_current_cmd(1)
        sim.set_mode(AUTO)
        run_until(sim, lambda: not sim.reversed, limit_s=sim.t + 5)
    finally:
        link.close()


def test_the_frame_is_the_missions_unless_told():
    mission = wall_mission()
    car = replace(mission, vehicle=replace(mission.vehicle, steering="ackermann", turn_radius_m=1.5))
    link = Link("udpin:127.0.0.1:0")
    try:
        sim = Simulator(car, link, speedup=float("inf"), **NO_BOOT)
        assert (sim.params["SERVO1_FUNCTION"], sim.params["TURN_RADIUS"]) == (26.0, 1.5)
        assert Simulator(car, link, speedup=float("inf"), frame="skid", **NO_BOOT).params.skid_steering
    finally:
        link.close()


def test_skid_frame_params_are_throttle_left_and_right():
    sim, link = _sim()
    try:
        assert (sim.params["SERVO1_FUNCTION"], sim.params["SERVO3_FUNCTION"]) == (73.0, 74.0)
        assert sim.params.skid_steering
    finally:
        link.close()

