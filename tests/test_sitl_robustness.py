"""Fuzzed input never crashes the stub or corrupts its mission; several ground stations at once."""

from __future__ import annotations

import math
import time

from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import NO_BOOT, running_stub, wait_for, wall_mission

from sitl_stub.link import Link
from sitl_stub.mission_server import CAPACITY, FRAMES, SUPPORTED_COMMANDS
from sitl_stub.sim import MODES, Simulator

GCS = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
u8, u16 = st.integers(0, 255), st.integers(0, 65535)
i32 = st.integers(-(2**31), 2**31 - 1)
anyfloat = st.floats(allow_nan=True, allow_infinity=True, width=32)
target = st.sampled_from([0, 1, 1, 1, 7])

messages = st.one_of(
    st.builds(mavlink.MAVLink_mission_count_message, target, u8, u16, st.sampled_from([0, 0, 1, 2])),
    st.builds(mavlink.MAVLink_mission_item_int_message, target, u8, st.integers(0, 8), u8 | st.sampled_from([6]),
              st.sampled_from([16, 16, 20, 178, 21, 999]), st.integers(0, 1), st.integers(0, 1), anyfloat,
              anyfloat, anyfloat, anyfloat, i32, i32, anyfloat, st.sampled_from([0, 1])),
    st.builds(mavlink.MAVLink_mission_item_message, target, u8, st.integers(0, 8), st.sampled_from([3, 0, 99]),
              st.sampled_from([16, 178, 999]), st.integers(0, 1), st.integers(0, 1), anyfloat, anyfloat,
              anyfloat, anyfloat, anyfloat, anyfloat, anyfloat, st.just(0)),
    st.builds(mavlink.MAVLink_mission_request_int_message, target, u8, u16, st.sampled_from([0, 1])),
    st.builds(mavlink.MAVLink_mission_request_list_message, target, u8, st.sampled_from([0, 1, 2])),
    st.builds(mavlink.MAVLink_mission_clear_all_message, target, u8, st.just(0)),
    st.builds(mavlink.MAVLink_mission_set_current_message, target, u8, u16),
    st.builds(mavlink.MAVLink_command_long_message, target, u8, u16 | st.sampled_from([400, 176, 300, 512, 511]),
              u8, anyfloat, anyfloat, anyfloat, anyfloat, anyfloat, anyfloat, anyfloat),
    st.builds(mavlink.MAVLink_command_int_message, target, u8, st.integers(0, 20), st.sampled_from([192, 400, 3]),
              st.integers(0, 1), st.integers(0, 1), anyfloat, anyfloat, anyfloat, anyfloat, i32, i32, anyfloat),
    st.builds(mavlink.MAVLink_param_set_message, target, u8,
              st.sampled_from([b"WP_SPEED", b"WP_RADIUS", b"NOPE", b"SIM_LIDAR_RANGE"]), anyfloat, u8),
    st.builds(mavlink.MAVLink_set_mode_message, target, u8, i32.map(lambda v: v & 0xFFFFFFFF)),
    st.builds(mavlink.MAVLink_file_transfer_protocol_message, u8, target, u8,
              st.lists(u8, min_size=251, max_size=251)),
)


def _frame(msg) -> bytes:
    buf = msg.pack(GCS)
    GCS.seq = (GCS.seq + 1) % 256
    return buf


@settings(max_examples=max(20, settings.default.max_examples // 3))
@given(st.lists(st.one_of(messages.map(_frame), st.binary(max_size=300)), max_size=40))
def test_fuzzed_input_keeps_the_vehicle_sane(frames):
    link = Link("udpin:127.0.0.1:0")
    try:
        sim = Simulator(wall_mission(), link, speedup=float("inf"), **NO_BOOT)
        peer = ("127.0.0.1", 9)  # the discard port: replies go nowhere, harmlessly
        for data in frames:
            for msg in link._parse(data, peer):
                sim.dispatch(msg, peer)
            sim.step(0.02)
        assert sim.mode in MODES
        assert sim.missions.count <= CAPACITY
        for item in sim.missions.items:
            assert item.frame in FRAMES and item.command in SUPPORTED_COMMANDS
            assert all(math.isfinite(v) for v in (item.param1, item.param2, item.param3, item.param4, item.z))
            assert -900_000_000 <= item.x <= 900_000_000 and -1_800_000_000 <= item.y <= 1_800_000_000
        assert math.isfinite(sim.vehicle.x) and math.isfinite(sim.vehicle.y)
        assert all(math.isfinite(v) for v in sim.params.values.values())
    finally:
        link.close()


def test_two_ground_stations_get_telemetry_and_their_own_replies():
    from pymavlink import mavutil

    with running_stub(wall_mission()) as (sim, gcs):
        other = mavutil.mavlink_connection(f"udpout:127.0.0.1:{sim.link.address[1]}", source_system=254,
                                           dialect="ardupilotmega")
        try:
            other.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            wait_for(other, "HEARTBEAT")
            wait_for(gcs, "HEARTBEAT")
            other.mav.param_request_read_send(1, 1, b"WP_RADIUS", -1)
            assert wait_for(other, "PARAM_VALUE").param_id == "WP_RADIUS"
            # The first station sees telemetry, but not the other's PARAM_VALUE.
            end = time.monotonic() + 1.0
            while time.monotonic() < end:
                msg = gcs.recv_match(blocking=True, timeout=0.2)
                assert msg is None or msg.get_type() != "PARAM_VALUE"
        finally:
            other.close()


def test_every_telemetry_stream_arrives():
    with running_stub(wall_mission()) as (_, gcs):
        wanted = {"HEARTBEAT", "SYS_STATUS", "GPS_RAW_INT", "GLOBAL_POSITION_INT", "LOCAL_POSITION_NED", "ATTITUDE",
                  "VFR_HUD", "MISSION_CURRENT", "SYSTEM_TIME", "HOME_POSITION", "OBSTACLE_DISTANCE", "DISTANCE_SENSOR"}
        seen = set()
        end = time.monotonic() + 10
        while not wanted <= seen and time.monotonic() < end:
            msg = gcs.recv_match(blocking=True, timeout=0.5)
            if msg is not None:
                seen.add(msg.get_type())
        assert wanted <= seen, wanted - seen
        gps = wait_for(gcs, "GPS_RAW_INT")
        assert gps.fix_type == 3 and abs(gps.lat / 1e7 + 35.363) < 0.01
