"""The simulator's fleet: every rover of a fleet mission its own MAVLink system on its own UDP port, on one
clock, each an obstacle of its footprint to the others' lidar and to their motion."""

from __future__ import annotations

import subprocess
import sys

import pytest
from conftest import MISSIONS
from pymavlink import mavutil
from sitl_harness import NO_BOOT

from rover_planner.mission.schema import parse_mission
from sitl_stub.link import Link
from sitl_stub.sim import RATE_HZ, Simulator

TWO = """
origin: {lat: -35.363262, lon: 149.165237, alt: 584.0}
map: {size: [40, 20], resolution: 0.5}
vehicle: {radius_m: 0.4, speed_m_s: 2.0, accel_m_s2: 1.0}
vehicles:
  - {name: a, sysid: 3, start: [4, 10], start_heading: 90, goal: [30, 10]}
  - {name: b, sysid: 7, start: [14, 10], start_heading: 270, goal: [2, 10]}
"""


def _fleet(**options: object) -> tuple[list[Simulator], list[Link]]:
    mission = parse_mission(TWO, "two.yaml")
    links = [Link("udpin:127.0.0.1:0", v.sysid) for v in mission.fleet]
    sims = [Simulator(mission.rover(i), link, sysid=v.sysid, **{**NO_BOOT, **options})  # type: ignore[arg-type]
            for i, (v, link) in enumerate(zip(mission.fleet, links, strict=True))]
    for sim in sims:
        sim.others = [o for o in sims if o is not sim]
    return sims, links


def test_each_rover_sees_the_other_in_its_lidar_at_its_footprint():
    sims, links = _fleet()
    try:
        a, b = sims
        assert (a.vehicle.x, b.vehicle.x) == (2.25, 7.25)  # 5 m apart, facing each other
        ahead = a.lidar_scan()[0]
        assert ahead == pytest.approx(5.0 - 0.4, abs=0.01)  # to b's footprint, not its centre
        assert b.lidar_scan()[0] == pytest.approx(5.0 - 0.4, abs=0.01)
        assert a.lidar_scan()[36] == float("inf")  # behind a: the open field
    finally:
        for link in links:
            link.close()


def test_a_rover_driven_into_another_stops_at_contact_and_it_is_counted_once():
    sims, links = _fleet(report_collisions=True)
    try:
        a, b = sims
        b.vehicle.x = a.vehicle.x + 1.0  # b parked 1 m ahead of a, a drives east into it
        a.armed = True
        a._set_mode(15)  # GUIDED, to a point straight through where b stands
        a.guided = (b.vehicle.x + 3.0, a.vehicle.y)
        for _ in range(10 * RATE_HZ):
            for sim in sims:
                sim.step(1.0 / RATE_HZ)
        gap = abs(b.vehicle.x - a.vehicle.x) - 0.8
        assert -1e-9 <= gap < 0.05  # pinned at contact, never through
        assert a.rover_collisions == 1 and a.collisions == 0 and a.mode == 4  # reported: HOLD
        assert b.rover_collisions == 0
    finally:
        for link in links:
            link.close()


def test_rover_sitl_puts_each_rover_of_a_fleet_on_its_own_port_with_its_sysid():
    proc = subprocess.Popen([sys.executable, "-m", "sitl_stub", "--mission", str(MISSIONS / "corridor_swap.yaml"),
                             "--connect", "udpin:127.0.0.1:0", "--speedup", "20", "--duration", "30"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        lines = [proc.stdout.readline() for _ in range(2)]
        ports = [int(line.split("(bound 127.0.0.1:")[1].split(")")[0]) for line in lines]
        assert len(set(ports)) == 2, lines
        for sysid, port in zip((1, 2), ports, strict=True):
            gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, dialect="ardupilotmega")
            try:
                gcs.mav.heartbeat_send(6, 8, 0, 0, 0)
                beat = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=20)
                assert beat is not None and beat.get_srcSystem() == sysid
            finally:
                gcs.close()
    finally:
        proc.terminate()
        out, err = proc.communicate(timeout=20)
    assert "vehicle 2 stopped at" in out and "with other rovers" in out and "Traceback" not in err


def test_a_fleet_mission_gives_the_sysids_so_sysid_is_refused_in_one_line():
    done = subprocess.run([sys.executable, "-m", "sitl_stub", "--mission", str(MISSIONS / "corridor_swap.yaml"),
                           "--sysid", "5", "--duration", "1"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and "vehicles[i].sysid" in done.stderr

