"""How fast the stub simulates: simulated seconds per wall second, lidar on, driving a mission.

The warehouse mission's map (240x120 cells of 0.25 m) with the planner's route
uploaded in-process, armed, in AUTO; the loop runs unpaced (infinite speedup) with
telemetry and OBSTACLE_DISTANCE at their default rates going out over loopback UDP.
Target: >= 100x real time on one core for a 200x100 world.

Then every bundled mission driven end to end as `rover-planner run` drives it, lock-stepped
(planner and simulator in two processes): the real-time factor a user gets. Target: warehouse
>= 100x, and no mission slower than 20x.

    python benchmarks/sitl_bench.py [--seconds 120] [--no-drives]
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
from rover_planner.operations.drive import drive as drive_mission
from rover_planner.planning.planner import warm_up
from rover_planner.telemetry.recorder import Recorder
from rover_planner.telemetry.run_log import RunLog
from sitl_stub.link import Link
from sitl_stub.sim import AUTO, RATE_HZ, Requester, Simulator

REPO = Path(__file__).resolve().parents[1]


def drive(mission, plan, seconds: float, recorder: Recorder | None) -> tuple[float, Simulator, Link]:
    link = Link("udpout:127.0.0.1:14599", recorder=recorder)  # nobody listens: the kernel drops the packets
    sim = Simulator(mission, link, speedup=float("inf"), boot_s=0.0, ready_s=0.0)  # booted: speed, not boot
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
    ap.add_argument("--no-drives", action="store_true", help="skip the lock-stepped drives of every mission")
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
    if not args.no_drives:
        lockstepped_drives()
    return 0


def lockstepped_drives() -> None:
    """Each bundled mission driven as `rover-planner run` does (paper set-ups in the unknown environment)."""
    warm_up()
    print("# lock-stepped drives (planner + simulator, two processes)")
    print("mission          known  travel s  wall s  real-time factor  collisions")
    for name in ("paper_setup1", "paper_setup2", "paper_setup3", "warehouse", "outdoor_site"):
        path = REPO / "missions" / f"{name}.yaml"
        mission = load_mission(path)
        known = "none" if name.startswith("paper") else "map"
        s = drive_mission(mission, path, mission.planner, known, RunLog(None, mission), show=lambda text: None)
        print(f"{name:15s}  {known:5s}  {s.travel_s:8.1f}  {s.wall_s:6.1f}  {s.realtime_factor:15.0f}x  "
              f"{s.collisions:10d}")


if __name__ == "__main__":
    raise SystemExit(main())
