"""`rover-planner serve FLEET.yaml`: one ground station commands two simulated rovers of a corridor through
the service; each go-to is planned around the other rover, and a crossing one makes them pass in the bay."""

from __future__ import annotations

import math
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from conftest import MISSIONS
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import wait_for

from rover_planner.mission.geo import GeoPoint, enu_to_geo, geo_to_enu
from rover_planner.mission.schema import load_mission
from rover_planner.operations.sitl_process import free_udp_port
from rover_planner.telemetry.log_reader import LogReader

CORRIDOR = MISSIONS / "corridor_swap.yaml"
MISSION = load_mission(str(CORRIDOR))
RES = MISSION.grid.resolution


@contextmanager
def fleet_served(*serve_args: str) -> Iterator[tuple[subprocess.Popen, subprocess.Popen, Any, list[str]]]:
    """rover-sitl running the corridor's two rovers, `serve` between them and a pymavlink GCS (sysid 255),
    once the GCS hears both through it; and the rovers' ports. Both stopped with SIGTERM at the end (bounded
    waits)."""
    sim = subprocess.Popen([sys.executable, "-m", "sitl_stub", "--mission", str(CORRIDOR), "--connect",
                            "udpin:127.0.0.1:0", "--speedup", "4", "--report-collisions"], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    service = gcs = None
    try:
        assert sim.stdout is not None
        ports = [line.split("(bound 127.0.0.1:")[1].split(")")[0] for line in (sim.stdout.readline(),
                                                                               sim.stdout.readline())]
        gcs_port = free_udp_port()
        service = subprocess.Popen([sys.executable, "-m", "rover_planner", "serve", "--mission", str(CORRIDOR),
                                    "--vehicle", ",".join(f"udpout:127.0.0.1:{p}" for p in ports), "--gcs",
                                    f"udpin:127.0.0.1:{gcs_port}", *(serve_args or ["--no-log"])],
                                   stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{gcs_port}", source_system=255, source_component=190,
                                         dialect="ardupilotmega")
        heard: set[int] = set()
        deadline = time.monotonic() + 60
        while heard != {1, 2}:
            gcs.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            msg = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if msg is not None:
                heard.add(msg.get_srcSystem())
            assert time.monotonic() < deadline and service.poll() is None, f"heard only {heard} through serve"
        yield sim, service, gcs, ports
    finally:
        for p in (service, sim):
            if p is None:
                continue
            p.terminate()
            try:
                p.out, p.err = p.communicate(timeout=30)  # type: ignore[attr-defined]
            finally:
                if p.poll() is None:
                    p.kill()
                    p.wait(timeout=10)
        if gcs is not None:
            gcs.close()


def goto(gcs: Any, sysid: int, cell: tuple[int, int], timeout: float = 90.0) -> tuple[list[int], str]:
    """DO_REPOSITION to `sysid` (COMMAND_INT) to the centre of `cell`: the ACK results it got, in order, up to
    a final one, and the STATUSTEXT that came with the final one."""
    p = enu_to_geo(MISSION.origin, (cell[0] + 0.5) * RES, (cell[1] + 0.5) * RES)
    gcs.mav.command_int_send(sysid, 1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0,
                             float("nan"), round(p.lat * 1e7), round(p.lon * 1e7), 0.0)
    results: list[int] = []
    while not results or results[-1] == mavlink.MAV_RESULT_IN_PROGRESS:
        ack = wait_for(gcs, "COMMAND_ACK", timeout=timeout,
                       condition=lambda m: m.command == mavlink.MAV_CMD_DO_REPOSITION)
        assert ack.get_srcSystem() == sysid and ack.target_system == 255 and ack.target_component == 190
        results.append(ack.result)
    return results, statustext(gcs, sysid, ("route:", "no route", "go-to"))


def statustext(gcs: Any, sysid: int, starts: tuple[str, ...]) -> str:
    """The next text from `sysid` that starts so, its MAVLink 2 chunks joined (same id, the last one short)."""
    first = wait_for(gcs, "STATUSTEXT", timeout=10, condition=lambda m: m.get_srcSystem() == sysid and (
        m.text.startswith(starts)))
    text = first.text
    while first.id and len(text) % 50 == 0:
        more = wait_for(gcs, "STATUSTEXT", timeout=5, condition=lambda m: m.get_srcSystem() == sysid and (
            m.id == first.id))
        text += more.text
        if len(more.text) < 50:
            break
    return text


def where(gcs: Any, timeout: float = 5.0) -> dict[int, tuple[float, float]]:
    """Each rover's position (metres east, north of the origin) as its latest GLOBAL_POSITION_INT says."""
    seen: dict[int, tuple[float, float]] = {}
    deadline = time.monotonic() + timeout
    while len(seen) < 2 and time.monotonic() < deadline:
        msg = gcs.recv_match(type="GLOBAL_POSITION_INT", blocking=True, timeout=0.5)
        if msg is not None:
            e, n, _ = geo_to_enu(MISSION.origin, GeoPoint(msg.lat / 1e7, msg.lon / 1e7, MISSION.origin.alt))
            seen[msg.get_srcSystem()] = (e, n)
    return seen


def arrive(gcs: Any, targets: dict[int, tuple[int, int]], timeout: float = 120.0) -> dict[int, float]:
    """Wait until every rover is within 0.3 m of its target cell's centre; the distances at the end."""
    deadline = time.monotonic() + timeout
    off: dict[int, float] = {}
    while time.monotonic() < deadline:
        off = {s: math.dist(p, ((targets[s][0] + 0.5) * RES, (targets[s][1] + 0.5) * RES))
               for s, p in where(gcs).items() if s in targets}
        if len(off) == len(targets) and max(off.values()) <= 0.3:
            break
    return off


def test_go_tos_to_each_rover_are_planned_around_the_other_and_they_pass_in_the_bay(tmp_path):
    log = tmp_path / "serve.mcap"
    with fleet_served("--log", str(log)) as (sim, service, gcs, _ports):
        # A go-to the service cannot plan for a fleet: no rover named (target_system 0), outside the map,
        # into a wall. Each answered at once, in the right name, and nothing moves.
        gcs.mav.command_int_send(0, 0, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0,
                                 0, float("nan"), 0, 0, 0.0)
        ack = wait_for(gcs, "COMMAND_ACK", condition=lambda m: m.command == mavlink.MAV_CMD_DO_REPOSITION)
        assert ack.result == mavlink.MAV_RESULT_DENIED and ack.get_srcSystem() == 255
        assert statustext(gcs, 255, ("a fleet go-to",)) == "a fleet go-to names its rover: 1, 2"
        gcs.mav.command_int_send(3, 1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0,
                                 0, float("nan"), 0, 0, 0.0)  # no rover 3 here: nobody else would answer
        ack = wait_for(gcs, "COMMAND_ACK", condition=lambda m: m.command == mavlink.MAV_CMD_DO_REPOSITION)
        assert ack.result == mavlink.MAV_RESULT_DENIED and ack.get_srcSystem() == 255
        assert statustext(gcs, 255, ("no rover",)) == "no rover 3 in the fleet: 1, 2"
        assert goto(gcs, 2, (200, 2))[0] == [mavlink.MAV_RESULT_DENIED]
        results, text = goto(gcs, 1, (8, 8))  # the wall beside the bay
        assert results == [mavlink.MAV_RESULT_IN_PROGRESS, mavlink.MAV_RESULT_FAILED] and text.startswith("no route")
        # Not a go-to: routed to the rover it names, and answered by it.
        gcs.mav.param_request_read_send(2, 1, b"WP_SPEED", -1)
        assert wait_for(gcs, "PARAM_VALUE", condition=lambda m: m.param_id == "WP_SPEED").get_srcSystem() == 2

        # east (2) up into the bay; then west (1) to the east end and east to the west end, one go-to after the
        # other: the fleet is planned again for each, and east waits in the bay until west has passed.
        results, text = goto(gcs, 2, (16, 12))
        assert results == [mavlink.MAV_RESULT_IN_PROGRESS, mavlink.MAV_RESULT_ACCEPTED], text
        assert "waypoints" in text and "with the fleet" in text
        assert arrive(gcs, {2: (16, 12)})[2] <= 0.3
        results, text = goto(gcs, 1, (31, 2))
        assert results == [mavlink.MAV_RESULT_IN_PROGRESS, mavlink.MAV_RESULT_ACCEPTED], text
        results, text = goto(gcs, 2, (1, 2))
        assert results == [mavlink.MAV_RESULT_IN_PROGRESS, mavlink.MAV_RESULT_ACCEPTED], text
        off = arrive(gcs, {1: (31, 2), 2: (1, 2)})
        assert len(off) == 2 and max(off.values()) <= 0.3, off

        # west to beside where east now stands: the rover alone has a route, the fleet has none (both would
        # stay there): FAILED at once, and neither moves.
        results, text = goto(gcs, 1, (2, 2))
        assert results == [mavlink.MAV_RESULT_IN_PROGRESS, mavlink.MAV_RESULT_FAILED]
        assert text == ("no route for the fleet: east stays at [1, 2], 0.25 m from [2, 2]: two rovers cannot both "
                        "stay there (they need 1.25 m)")
        time.sleep(1.0)
        off = arrive(gcs, {1: (31, 2), 2: (1, 2)}, timeout=5)
        assert max(off.values()) <= 0.3, off
    assert service.returncode == 0, service.err
    out = sim.out
    lines = [line for line in out.splitlines() if "stopped at" in line]
    assert len(lines) == 2 and all(" 0 collisions" in line for line in lines), out
    # The log holds every link: both rovers' and the station's; the go-tos came in and were not passed on.
    seen = {(ch.metadata.get("link"), ch.metadata.get("direction"), ch.topic) for ch, _ in LogReader(log).messages()}
    assert {("vehicle1", "in", "/mavlink/HEARTBEAT"), ("vehicle2", "in", "/mavlink/HEARTBEAT"),
            ("gcs0", "in", "/mavlink/COMMAND_INT"), ("gcs0", "out", "/mavlink/COMMAND_ACK"),
            ("vehicle1", "out", "/mavlink/MISSION_ITEM_INT"), ("vehicle2", "out", "/mavlink/MISSION_ITEM_INT")} <= seen
    assert not {("vehicle1", "out", "/mavlink/COMMAND_INT"), ("vehicle2", "out", "/mavlink/COMMAND_INT")} & seen


def test_serve_stops_every_rover_when_it_stops_and_a_wrong_count_of_links_is_one_line():
    with fleet_served() as (_sim, service, gcs, ports):
        results, _ = goto(gcs, 2, (16, 12))
        assert results[-1] == mavlink.MAV_RESULT_ACCEPTED
        wait_for(gcs, "HEARTBEAT", condition=lambda m: m.get_srcSystem() == 2 and m.custom_mode == 10)  # AUTO
        # A go-to in hand when the service goes still gets its final answer; and a resend is not taken twice.
        p = enu_to_geo(MISSION.origin, 1.25, 0.625)
        for _ in range(2):
            gcs.mav.command_int_send(1, 1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0,
                                     0, float("nan"), round(p.lat * 1e7), round(p.lon * 1e7), 0.0)
        acks = [wait_for(gcs, "COMMAND_ACK", condition=lambda m: m.get_srcSystem() == 1).result]
        assert acks == [mavlink.MAV_RESULT_IN_PROGRESS]
        service.terminate()  # the service goes while east drives: every rover HOLDs
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and (acks[-1] == mavlink.MAV_RESULT_IN_PROGRESS or len(acks) < 3):
            ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
            if ack is not None and ack.get_srcSystem() == 1:
                acks.append(ack.result)
            if service.poll() is not None and ack is None:
                break
        assert acks[0] == mavlink.MAV_RESULT_IN_PROGRESS and acks.count(mavlink.MAV_RESULT_IN_PROGRESS) == 1, acks
        assert len(acks) == 2 and acks[-1] in (mavlink.MAV_RESULT_ACCEPTED, mavlink.MAV_RESULT_FAILED), acks
        service.communicate(timeout=30)
        assert service.returncode == 0, service.err
        modes = {}
        for port in ports:  # asked of each rover directly, the service gone
            direct = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=254, dialect="ardupilotmega")
            try:
                direct.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                beat = wait_for(direct, "HEARTBEAT")
                modes[beat.get_srcSystem()] = beat.custom_mode
            finally:
                direct.close()
    assert modes == {1: 4, 2: 4}  # HOLD
    done = subprocess.run([sys.executable, "-m", "rover_planner", "serve", "--mission", str(CORRIDOR), "--vehicle",
                           "udpout:127.0.0.1:9", "--gcs", "udpin:127.0.0.1:0"], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1 and "one per rover" in done.stderr
