"""Mission upload, verify and download against the stub over real UDP, clean and lossy."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import simulator_thread, wall_mission

from rover_planner.common.errors import MissionTransferError, VehicleError
from rover_planner.mavlink.mission_protocol import MissionClient, mission_items
from rover_planner.mavlink.vehicle_commands import arm, connect, set_mode, wait_vehicle
from rover_planner.mission.geo import GeoPoint, enu_to_geo
from sitl_stub.link import Impairment
from sitl_stub.sim import AUTO


@pytest.fixture
def stub(request):
    with simulator_thread(wall_mission(), 10.0, getattr(request, "param", Impairment()), seed=3) as sim:
        yield sim


def route(sim, n):
    return [enu_to_geo(sim.origin, 1.0 + (i % 30) * 0.5, 1.0 + (i // 30 % 15) * 0.5) for i in range(n)]


@pytest.mark.parametrize("stub", [Impairment(), Impairment(loss=0.25, duplicate=0.1, reorder=0.1)],
                         ids=["clean", "lossy"], indirect=True)
def test_upload_verify_and_start(stub):
    conn = connect(f"udpout:127.0.0.1:{stub.link.address[1]}")
    try:
        vehicle = wait_vehicle(conn)
        assert vehicle.sysid == 1 and vehicle.ardupilot
        items = mission_items(stub.home, route(stub, 12), ardupilot=True)
        client = MissionClient(conn, vehicle.sysid, vehicle.compid)
        report = client.upload(items)
        assert report.items == 13 and report.bytes > 0
        client.verify(items)
        assert [round(i.lat * 1e7) for i in stub.missions.items] == [i.x for i in items[1:]]
        arm(conn, vehicle)
        set_mode(conn, vehicle, "AUTO")
        assert stub.mode == AUTO and stub.armed
    finally:
        conn.close()


def test_thousand_items(stub):
    conn = connect(f"udpout:127.0.0.1:{stub.link.address[1]}")
    try:
        vehicle = wait_vehicle(conn)
        items = mission_items(stub.home, route(stub, 1000))
        seen = []
        client = MissionClient(conn, vehicle.sysid, progress=lambda done, total: seen.append(done))
        report = client.upload(items)
        assert report.items == 1001 and seen[-1] == 1001 and len(seen) == 1001
        assert stub.missions.count == 1001
        client.verify(items)
    finally:
        conn.close()


def test_nak_is_named(stub):
    conn = connect(f"udpout:127.0.0.1:{stub.link.address[1]}")
    try:
        vehicle = wait_vehicle(conn)
        too_many = mission_items(stub.home, [GeoPoint(-35.36, 149.16)] * 2500)
        with pytest.raises(MissionTransferError, match="MAV_MISSION_NO_SPACE"):
            MissionClient(conn, vehicle.sysid).upload(too_many)
        bad = mission_items(stub.home, [GeoPoint(-35.36, 149.16)])
        bad = [bad[0], type(bad[1])(1, 99, mavlink.MAV_CMD_NAV_WAYPOINT, 0, bad[1].x, bad[1].y, 0.0)]
        with pytest.raises(MissionTransferError, match="MAV_MISSION_UNSUPPORTED_FRAME"):
            MissionClient(conn, vehicle.sysid).upload(bad)
    finally:
        conn.close()


def test_no_vehicle_is_a_clear_error():
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    conn = connect(f"udpout:127.0.0.1:{port}")
    try:
        with pytest.raises(VehicleError, match="no vehicle heartbeat within 1 s"):
            wait_vehicle(conn, timeout_s=1.0)
    finally:
        conn.close()


def _held(sim) -> list[int]:
    return [round(i.lat * 1e7) for i in sim.missions.items]


@pytest.mark.parametrize("impairment", [Impairment(loss=p, duplicate=0.05, reorder=0.05, latency_ms=200.0 if p == 0.2
                                                   else 0.0) for p in (0.1, 0.2, 0.3, 0.4)],
                         ids=["10% loss", "20% loss + 200 ms", "30% loss", "40% loss"])
def test_a_lossy_upload_completes_or_leaves_the_old_mission(stub, impairment):
    # No partial mission is ever in force: the vehicle holds either the old mission or the whole new one,
    # and the planner's verify agrees with what it holds. Up to 30% loss the upload must complete.
    conn = connect(f"udpout:127.0.0.1:{stub.link.address[1]}")
    try:
        vehicle = wait_vehicle(conn)
        client = MissionClient(conn, vehicle.sysid, vehicle.compid)
        old = mission_items(stub.home, route(stub, 3))
        client.upload(old)
        new = mission_items(stub.home, route(stub, 6)[::-1])
        stub.link.impair = impairment
        try:
            client.upload(new)
            done = True
        except MissionTransferError:
            done = False
        stub.link.impair = Impairment()
        held = _held(stub)
        # A failed upload may still have landed (every final ACK lost): the old mission or the new, whole.
        assert held == [i.x for i in new[1:]] if done else held in ([i.x for i in old[1:]], [i.x for i in new[1:]])
        assert done or impairment.loss > 0.3
        client.verify(new if held == [i.x for i in new[1:]] else old)
    finally:
        conn.close()


def test_link_cut_for_5_s_mid_upload_the_upload_still_completes(stub):
    import threading

    stub.link.impair = Impairment(latency_ms=20.0)  # 40 ms a round trip: 150 items take 6 s
    conn = connect(f"udpout:127.0.0.1:{stub.link.address[1]}")
    try:
        vehicle = wait_vehicle(conn)
        items = mission_items(stub.home, route(stub, 150))
        progress: list[int] = []
        cut = threading.Timer(1.0, lambda: setattr(stub.link, "impair", Impairment(loss=1.0)))
        back = threading.Timer(6.0, lambda: setattr(stub.link, "impair", Impairment(latency_ms=20.0)))
        cut.start()
        back.start()
        client = MissionClient(conn, vehicle.sysid, vehicle.compid, progress=lambda done, total: progress.append(done))
        report = client.upload(items)
        cut.join()
        back.join()
        assert progress[-1] == 151 and report.retries >= 3  # it was cut: 1.5 s timeouts while it lasted
        assert report.items == 151 and report.seconds > 5.0
        client.verify(items)
        assert _held(stub) == [i.x for i in items[1:]]
    finally:
        conn.close()
