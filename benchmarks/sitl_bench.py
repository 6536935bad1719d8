"""How fast the stub simulates: simulated seconds per wall second, lidar on, driving a mission.

The warehouse mission's map (240x120 cells of 0.25 m) with the planner's route
uploaded in-process, armed, in AUTO; the loop runs unpaced (infinite speedup) with
telemetry and OBSTACLE_DISTANCE at their default rates going out over loopback UDP.
Target: >= 100x real time on one core for a 200x100 world.

    python benchmarks/sitl_bench.py [--seconds 120]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.mission.plan import plan_mission
from rover_planner.mission.schema import load_mission
from rover_planner.telemetry.recorder import Recorder
from sitl_stub.link import Link
from sitl_stub.sim import AUTO, RATE_HZ, Requester, Simulator

REPO = Path(__file__).resolve().parents[1]


def drive(mission, plan, seconds: float, recorder: Recorder | None) -> tuple[float, Simulator, Link]:
    link = Link("udpout:127.0.0.1:14599", recorder=recorder)  # nobody listens: the kernel drops the packets
    sim = Simulator(mission, link, speedup=float("inf"))
    gcs = Requester(("127.0.0.1", 14599), 255, 190)
    sim.missions.handle(mavlink.MAVLink_mission_count_message(1, 1, len(plan.waypoints), 0), gcs)
    for seq, w in enumerate(plan.waypoints):
        sim.missions.handle(mavlink.MAVLink_mission_item_int_message(
            1, 1, seq, 6, 16, 0, 1, 0, 0, 0, 0, round(w.lat * 1e7), round(w.lon * 1e7), 0.0, 0), gcs)
    sim.arm(True, False)
    sim.set_mode(AUTO)
    steps = int(seconds * RATE_HZ)
    t0 = time.perf_counter()
    for _ in range(steps):
        sim.step(1.0 / RATE_HZ)
    if recorder is not None:
        recorder.close()
    wall = time.perf_counter() - t0
    link.close()
    return wall, sim, link


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=120.0, help="simulated seconds to run")
    args = ap.parse_args(argv)
    # The known map as the world: the route is collision-free, so the rover drives all of it.
    mission = load_mission(REPO / "missions" / "warehouse.yaml")
    mission = replace(mission, world=mission.grid)
    plan = plan_mission(mission)
    wall, sim, link = drive(mission, plan, args.seconds, None)
    w = mission.world
    print(f"# rover-sitl speed: {w.width}x{w.height} world, lidar {len(sim.lidar_angles)} rays at 10 Hz, "
          f"telemetry at default rates")
    print(f"{args.seconds:.0f} s simulated in {wall:.2f} s wall: {args.seconds / wall:.0f}x real time "
          f"(target >= 100x); drove {sim.vehicle.distance:.1f} m, reached {len(sim.reached)} items, "
          f"{sim.collisions} collisions, {link.stats.sent} packets out")
    with tempfile.TemporaryDirectory() as d:
        rec = Recorder(Path(d) / "sitl.mcap")
        logged, _, _ = drive(mission, plan, args.seconds, rec)
        print(f"with --log (every frame to MCAP): {args.seconds / logged:.0f}x real time, "
              f"{logged / wall:.2f}x the wall time without; {rec.messages} MCAP messages")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
