"""The stub over real UDP with pymavlink as the ground station: heartbeat, params, commands, missions."""

from __future__ import annotations

import numpy as np
import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import command, download, running_stub, upload, wait_for, wall_mission

from rover_planner.mission.geo import enu_to_geo
from sitl_stub.link import Impairment
from sitl_stub.mission_server import CAPACITY


def points(mission, cells):
    return [(p.lat, p.lon) for p in (enu_to_geo(mission.origin, (x + 0.5) * 0.5, (y + 0.5) * 0.5) for x, y in cells)]


def test_heartbeat_says_ardupilot_rover_in_hold():
    with running_stub(wall_mission()) as (_, gcs):
        hb = wait_for(gcs, "HEARTBEAT", condition=lambda m: m.get_srcSystem() == 1)
        assert hb.type == mavlink.MAV_TYPE_GROUND_ROVER and hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert hb.custom_mode == 4 and hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_params_list_read_and_set_change_behaviour():
    with running_stub(wall_mission()) as (sim, gcs):
        gcs.mav.param_request_list_send(1, 1)
        seen = {}
        while True:
            msg = wait_for(gcs, "PARAM_VALUE")
            seen[msg.param_id] = msg
            if len(seen) == msg.param_count:
                break
        assert seen["WP_SPEED"].param_value == 2.0 and seen["WP_RADIUS"].param_value == pytest.approx(0.3)
        assert sorted(m.param_index for m in seen.values()) == list(range(len(seen)))
        gcs.mav.param_set_send(1, 1, b"WP_SPEED", 1.25, mavlink.MAV_PARAM_TYPE_REAL32)
        msg = wait_for(gcs, "PARAM_VALUE", condition=lambda m: m.param_id == "WP_SPEED")
        assert msg.param_value == 1.25 and sim.params["WP_SPEED"] == 1.25
        gcs.mav.param_request_read_send(1, 1, b"WP_PIVOT_RATE", -1)
        assert wait_for(gcs, "PARAM_VALUE", condition=lambda m: m.param_id == "WP_PIVOT_RATE").param_value == 60


def test_commands_are_acknowledged():
    with running_stub(wall_mission()) as (_, gcs):
        assert command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        hb = wait_for(gcs, "HEARTBEAT", condition=lambda m: m.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        assert hb.system_status == mavlink.MAV_STATE_STANDBY  # Rover's status follows the mode: HOLD is STANDBY
        # AUTO without a mission is refused, as ArduPilot Rover does (_set_mode_common: FAILED).
        assert command(gcs, mavlink.MAV_CMD_DO_SET_MODE, 1, 10) == mavlink.MAV_RESULT_FAILED
        assert command(gcs, mavlink.MAV_CMD_DO_SET_MODE, 1, 15) == mavlink.MAV_RESULT_ACCEPTED
        wait_for(gcs, "HEARTBEAT", condition=lambda m: m.custom_mode == 15)
        assert command(gcs, mavlink.MAV_CMD_DO_PARACHUTE, 2) == mavlink.MAV_RESULT_UNSUPPORTED
        assert command(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION) \
            == mavlink.MAV_RESULT_ACCEPTED
        wait_for(gcs, "AUTOPILOT_VERSION")
        assert command(gcs, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_ATTITUDE, 50_000) \
            == mavlink.MAV_RESULT_ACCEPTED


@pytest.mark.parametrize("impairment", [Impairment(), Impairment(loss=0.2, duplicate=0.2, reorder=0.1),
                                        Impairment(loss=0.1, latency_ms=200)], ids=["clean", "lossy", "slow"])
def test_upload_and_download_round_trip(impairment):
    mission = wall_mission()
    route = points(mission, [(10, 10), (10, 15), (20, 15), (20, 5)])
    with running_stub(mission, impairment=impairment) as (sim, gcs):
        assert upload(gcs, route) == mavlink.MAV_MISSION_ACCEPTED
        items = download(gcs)
        assert len(items) == 5 and items[0].seq == 0
        assert abs(items[0].x / 1e7 - sim.home.lat) < 1e-7  # item 0 is the vehicle's home
        for item, (lat, lon) in zip(items[1:], route, strict=True):
            assert item.command == mavlink.MAV_CMD_NAV_WAYPOINT
            assert abs(item.x / 1e7 - lat) < 1e-7 and abs(item.y / 1e7 - lon) < 1e-7


def test_bad_uploads_get_the_right_nak_and_keep_the_old_mission():
    mission = wall_mission()
    with running_stub(mission) as (sim, gcs):
        assert upload(gcs, points(mission, [(10, 10)])) == mavlink.MAV_MISSION_ACCEPTED
        gcs.mav.mission_count_send(1, 1, 65535, 0)
        assert wait_for(gcs, "MISSION_ACK").type == mavlink.MAV_MISSION_NO_SPACE
        gcs.mav.mission_count_send(1, 1, 3, 0)
        wait_for(gcs, "MISSION_REQUEST", condition=lambda m: m.seq == 0)
        gcs.mav.mission_item_int_send(1, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 0, 0, 0.0, 0)
        wait_for(gcs, "MISSION_REQUEST", condition=lambda m: m.seq == 1)
        gcs.mav.mission_item_send(1, 1, 1, 3, 16, 0, 1, 0, 0, 0, 0, float("nan"), 149.0, 0.0, 0)
        assert wait_for(gcs, "MISSION_ACK").type == mavlink.MAV_MISSION_INVALID_PARAM5_X
        assert sim.missions.count == 2  # the old mission is still in force
        assert CAPACITY >= 1000


def test_second_uploader_is_denied():
    mission = wall_mission()
    with running_stub(mission) as (sim, gcs):
        gcs.mav.mission_count_send(1, 1, 3, 0)
        wait_for(gcs, "MISSION_REQUEST")
        other = __import__("pymavlink.mavutil", fromlist=["x"]).mavlink_connection(
            f"udpout:127.0.0.1:{sim.link.address[1]}", source_system=250, dialect="ardupilotmega")
        try:
            other.mav.mission_count_send(1, 1, 2, 0)
            assert wait_for(other, "MISSION_ACK").type == mavlink.MAV_MISSION_DENIED
        finally:
            other.close()


def test_garbage_never_crashes_the_vehicle():
    rng = np.random.default_rng(4)
    with running_stub(wall_mission()) as (sim, gcs):
        import socket

        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        for _ in range(300):
            s.sendto(rng.integers(0, 256, int(rng.integers(1, 300)), dtype=np.uint8).tobytes(), sim.link.address)
        # A valid frame with a corrupted CRC, and one for another vehicle.
        frame = bytearray(gcs.mav.heartbeat_encode(6, 8, 0, 0, 0).pack(gcs.mav))
        frame[-1] ^= 0xFF
        s.sendto(bytes(frame), sim.link.address)
        s.close()
        gcs.mav.command_long_send(7, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        assert command(gcs, mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION) \
            == mavlink.MAV_RESULT_ACCEPTED
        assert not sim.armed and sim.link.stats.bad > 0
