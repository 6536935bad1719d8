"""`rover-planner serve`: a pymavlink GCS sends DO_REPOSITION through the service; the rover arrives."""

from __future__ import annotations

import math
import threading
import time

from pymavlink.dialects.v20 import ardupilotmega as mavlink
from sitl_harness import WALL_MISSION, command, serving, wait_for

from rover_planner.mission.geo import enu_to_geo
from rover_planner.mission.schema import parse_mission
from rover_planner.telemetry.log_reader import LogReader
from sitl_stub.link import Link
from sitl_stub.sim import Simulator


def test_goto_is_planned_uploaded_and_driven(tmp_path):
    mission_file = tmp_path / "wall.yaml"
    mission_file.write_text(WALL_MISSION)
    mission = parse_mission(WALL_MISSION, str(mission_file))
    link = Link("udpin:127.0.0.1:0")
    sim = Simulator(mission, link, speedup=10.0)
    thread = threading.Thread(target=sim.run, daemon=True)
    thread.start()
    try:
        with serving(mission_file, link.address[1], "--log", str(tmp_path / "serve.mcap")) as (service, gcs):
            # Through the service, like any GCS: arm, then a go-to behind the hidden wall's near side.
            assert command(gcs, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
            target = enu_to_geo(mission.origin, 10.25, 8.25)
            gcs.mav.command_int_send(1, 1, mavlink.MAV_FRAME_GLOBAL_INT, mavlink.MAV_CMD_DO_REPOSITION, 0, 0, -1, 0, 0,
                                     float("nan"), round(target.lat * 1e7), round(target.lon * 1e7), 0.0)
            ack = wait_for(gcs, "COMMAND_ACK", timeout=30,
                           condition=lambda m: m.command == mavlink.MAV_CMD_DO_REPOSITION)
            assert ack.result == mavlink.MAV_RESULT_ACCEPTED
            text = wait_for(gcs, "STATUSTEXT", timeout=10, condition=lambda m: m.text.startswith("route:"))
            assert "waypoints" in text.text and "turns" in text.text
            deadline = time.monotonic() + 60
            while math.hypot(sim.vehicle.x - 10.25, sim.vehicle.y - 8.25) > 0.5 and time.monotonic() < deadline:
                gcs.recv_match(blocking=True, timeout=0.2)
            assert math.hypot(sim.vehicle.x - 10.25, sim.vehicle.y - 8.25) <= 0.5 and sim.collisions == 0
    finally:
        sim.stop()
        thread.join(timeout=10)
        link.close()
    assert service.returncode == 0
    # The log holds both links, both ways: the go-to came in from the GCS and was not passed on.
    log = LogReader(tmp_path / "serve.mcap")
    seen = {(ch.metadata.get("link"), ch.metadata.get("direction"), ch.topic) for ch, _ in log.messages()}
    assert log.complete
    assert {("vehicle", "in", "/mavlink/HEARTBEAT"), ("gcs0", "out", "/mavlink/HEARTBEAT"),
            ("gcs0", "in", "/mavlink/COMMAND_INT"), ("gcs0", "out", "/mavlink/COMMAND_ACK"),
            ("vehicle", "out", "/mavlink/MISSION_ITEM_INT"), (None, None, "/route")} <= seen
    assert ("vehicle", "out", "/mavlink/COMMAND_INT") not in seen
