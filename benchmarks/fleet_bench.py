"""Fleet planning on the warehouse: planning time and the sum of travel times against the lower bound.

For 2, 4, 10 and 25 rovers (seeded random starts and goals on free cells of the bundled warehouse,
the rovers of its mission's vehicle), `plan_fleet` (planning/fleet.py) against a plain prioritized
planner that ignores turns (the same SIPP with every heading change free, its routes then timed as
the rover drives them, pivots included; one priority order, no swaps tried; same queries, same run).
Reports planning seconds, the sum of
travel times, the makespan, the lower bound (each rover alone), which method found the routes
(prioritized, or CBS after how many escalations) and the conflicts `fleet_conflicts` finds.

Targets (issue #20): 10 rovers planned in under 1 s; sum of travel times within 10% of the lower
bound; 0 conflicts.

`--drive` also drives each fleet (operations/fleet_drive.py: the simulated fleet, lock-stepped, the world
known, so the plan is the one measured above): the sum of travel times as driven against the plan's and
the bound, the makespan, rover-rover clearance violations and collisions in execution, uploads, and the
wall time.

    python benchmarks/fleet_bench.py [--fleets 2,4,10,25] [--seeds 3] [--drive]
"""

from __future__ import annotations

import argparse
import random
import statistics
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from rover_planner.common.errors import NoRouteError
from rover_planner.mission.schema import load_mission
from rover_planner.operations.drive import DriveOptions
from rover_planner.operations.fleet_drive import drive_fleet
from rover_planner.planning.fleet import FleetMember, fleet_conflicts, plan_fleet
from rover_planner.planning.planner import planning_grid, warm_up
from rover_planner.telemetry.run_log import RunLog

REPO = Path(__file__).resolve().parents[1]
GAP_M = 0.3


def members_for(mission, n: int, seed: int, *, turns: bool = True) -> list[FleetMember]:
    """`n` rovers with distinct random starts and goals on cells the mission's rover may stand on, apart
    from one another by more than two footprints."""
    free = ~planning_grid(mission.grid, mission.vehicle.radius_m)
    ys, xs = np.nonzero(free)
    rng = random.Random(seed)
    apart = (2 * mission.vehicle.radius_m + GAP_M) / mission.grid.resolution + 1.0
    chosen: list[tuple[int, int]] = []
    while len(chosen) < 2 * n:
        i = rng.randrange(len(xs))
        cell = (int(xs[i]), int(ys[i]))
        if all(np.hypot(cell[0] - x, cell[1] - y) >= apart for x, y in chosen):
            chosen.append(cell)
    vehicle = mission.vehicle if turns else replace(mission.vehicle, pivot_angle_deg=360.0)
    return [FleetMember(f"r{i}", chosen[2 * i], (chosen[2 * i + 1],), vehicle=vehicle) for i in range(n)]


def timed_as_driven(plan, members: list[FleetMember], mission) -> float:
    """The sum of travel times of `plan`'s routes (planned ignoring turns) as the rovers drive them: each
    route timed again with the real turn model along its own cells alone (the fastest way through them), so
    its pivots are paid, plus the waits it planned."""
    total = 0.0
    for route, m in zip(plan.routes, members, strict=True):
        own = np.ones_like(mission.grid.blocked)
        own[route.cells[:, 1], route.cells[:, 0]] = False  # only its own cells: the same path, re-timed
        again = plan_fleet(own, mission.grid.resolution, [replace(m, vehicle=replace(mission.vehicle, radius_m=0.0))],
                           gap_m=GAP_M)  # its cells are already clear of obstacles by its radius
        total += again.routes[0].travel_s + route.waits_s
    return total


def drive(members: list[FleetMember], folder: Path) -> str:
    """Drive `members` on the warehouse (the world known) and say how it went, as a table row's end."""
    path = folder / f"fleet{len(members)}.yaml"
    rows = "\n".join(f"  - {{name: {m.name}, start: {list(m.start)}, goal: {list(m.goals[0])}}}" for m in members)
    path.write_text(f"origin: {{lat: -35.363262, lon: 149.165237, alt: 584.0}}\n"
                    f"map: {{mission: {REPO / 'missions' / 'warehouse.yaml'}}}\n"
                    "vehicle: {radius_m: 0.35, speed_m_s: 1.5, accel_m_s2: 0.8, pivot_rate_deg_s: 45, "
                    "wp_radius_m: 0.25}\n"
                    f"vehicles:\n{rows}\n")
    mission = load_mission(path)
    t0 = time.perf_counter()
    try:
        s = drive_fleet(mission, path, mission.planner, "world", RunLog(None, mission), DriveOptions(timeout_s=900),
                        show=lambda _text: None)
    except Exception as e:  # a benchmark row, not a stop
        return f"drive failed: {e}"
    collisions = sum(r.collisions for r in s.rovers)
    uploads = sum(r.uploads for r in s.rovers)
    return (f"driven sum {s.sum_s:.1f} s = {s.sum_s / s.planned_sum_s:.3f} x planned, "
            f"{s.sum_s / s.lower_bound_s:.3f} x bound, makespan {s.makespan_s:.1f} s, {s.rover_violations} "
            f"rover-rover violations, {collisions} collisions, {uploads} uploads, "
            f"{time.perf_counter() - t0:.1f} s wall")

def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--fleets", default="2,4,10,25")
    p.add_argument("--seeds", type=int, default=3)
    p.add_argument("--drive", action="store_true", help="drive each fleet on the simulator too")
    a = p.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="fleet_bench_"))
    warm_up()
    mission = load_mission(REPO / "missions" / "warehouse.yaml")
    blocked, res = mission.grid.blocked, mission.grid.resolution
    print("rovers | seed | method | planning s | sum s | lower bound s | sum / bound | makespan s | conflicts |"
          " no-turn planner: planning s | its sum as driven / bound")
    for n in (int(v) for v in a.fleets.split(",")):
        rows = []
        for seed in range(a.seeds):
            members = members_for(mission, n, seed)
            try:
                plan = plan_fleet(blocked, res, members, gap_m=GAP_M)
            except NoRouteError as e:
                print(f"{n} | {seed} | failed: {e}")
                continue
            conflicts = len(fleet_conflicts(plan, GAP_M, step_s=0.05))
            method = "prioritized" if plan.restarts == 0 else f"after {plan.restarts} escalations"
            t0 = time.perf_counter()
            flat_members = members_for(mission, n, seed, turns=False)
            try:
                flat = plan_fleet(blocked, res, flat_members, gap_m=GAP_M, improve_tries=0)  # plain: one order
                flat_s = time.perf_counter() - t0
                flat_ratio = f"{timed_as_driven(flat, flat_members, mission) / plan.lower_bound_s:.3f}"
            except NoRouteError:
                flat_s, flat_ratio = time.perf_counter() - t0, "failed"
            rows.append(plan)
            print(f"{n} | {seed} | {method} | {plan.planning_s:.2f} | {plan.sum_s:.1f} | {plan.lower_bound_s:.1f} | "
                  f"{plan.sum_s / plan.lower_bound_s:.3f} | {plan.makespan_s:.1f} | {conflicts} | {flat_s:.2f} | "
                  f"{flat_ratio}", flush=True)
            if a.drive:
                print(f"{n} | {seed} | {drive(members, folder)}", flush=True)
        if rows:
            print(f"{n} rovers: median planning {statistics.median(r.planning_s for r in rows):.2f} s, median "
                  f"sum/bound {statistics.median(r.sum_s / r.lower_bound_s for r in rows):.3f}")


if __name__ == "__main__":
    main()
