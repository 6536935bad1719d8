"""Planner speed against the peers a user would otherwise pick, measured in one run.

Runs the same queries through our `astar` and `amended` (4- and 8-connected; `amended`
with its `auto` heuristic and with the distance field forced on) and through pyastar2d
(4c, 8c) and tcod (`tcod.path`: 4c, and an exact 8c graph that never cuts corners), on
the Moving AI maps in ../shared/benchmarks/movingai/ (skipped if absent) and on seeded
random grids with 25% blocked cells. Prints per map the median ms per query, ratios
ours/peer, expanded nodes, the time in the reverse search (the distance field) per
query and how many queries used it, whether 8c costs equal the scenario's
optimal_length, and the mean turns per route. The `plan astar 4c` / `plan amended 4c` rows are
the whole of planning as `rover-planner plan` does it on the defaults (inflation, margin, search,
drivable waypoints, metrics, predicted times; not the geodesy): the end-to-end column.

    pip install -e '.[bench]'
    python benchmarks/planner_bench.py                 # everything
    python benchmarks/planner_bench.py --quick         # fewer queries, no 2048x2048
"""

from __future__ import annotations

import argparse
import math
import os
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rover_planner.common.errors import NoRouteError
from rover_planner.mission.map_files import load_movingai
from rover_planner.planning.amended_astar import AmendedAStar
from rover_planner.planning.astar import AStar
from rover_planner.planning.grid import GridMap
from rover_planner.planning.planner import plan_route, warm_up
from rover_planner.planning.route import route_metrics
from rover_planner.planning.settings import PlannerSettings, VehicleSettings
from rover_planner.planning.turn_cost import auto_turn_cost_m

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("ROVER_PLANNER_SHARED", REPO.parent / "shared"))
SQRT2 = math.sqrt(2.0)
# Cells per 90-degree turn for `amended`: `auto` for ArduPilot Rover's defaults on 1 m cells (turn_cost.py).
TURN_COST = auto_turn_cost_m(speed_m_s=2.0, accel_m_s2=1.0, pivot_rate_deg_s=60.0, pivot_delay_s=0.0)


@dataclass
class Query:
    start: tuple[int, int]  # (x, y) = (column, row) in the array as stored
    goal: tuple[int, int]
    optimal: float | None = None


@dataclass
class Tally:
    ms: list[float] = field(default_factory=list)
    expanded: list[int] = field(default_factory=list)
    turns: list[int] = field(default_factory=list)
    lengths: list[float] = field(default_factory=list)
    exact: list[bool] = field(default_factory=list)
    field_ms: list[float] = field(default_factory=list)  # of ms: the reverse search's share
    fielded: int = 0  # queries whose search used the distance field


def path_length_8c(cells: np.ndarray) -> float:
    d = np.abs(np.diff(cells, axis=0))
    return float(np.where((d[:, 0] > 0) & (d[:, 1] > 0), SQRT2, 1.0).sum())


def movingai_problems(root: Path, per_map: int) -> list[tuple[str, np.ndarray, list[Query]]]:
    out = []
    for path in sorted((root / "maps").glob("*.map")):
        blocked = load_movingai(path)[::-1].copy()  # back to the file's row order: scen y = row
        rows = [ln.split("\t") for ln in (root / "scen" / f"{path.name}.scen").read_text().splitlines()[1:] if ln]
        picks = np.unique(np.linspace(len(rows) // 4, len(rows) - 1, per_map).round().astype(int))
        queries = [Query((int(r[4]), int(r[5])), (int(r[6]), int(r[7])), float(r[8])) for r in (rows[i] for i in picks)]
        out.append((path.stem, blocked, queries))
    return out


def random_problem(size: int, n: int, seed: int) -> tuple[str, np.ndarray, list[Query]]:
    rng = np.random.default_rng(seed)
    blocked = rng.random((size, size)) < 0.25
    planner = AStar(blocked, 4, heuristic="manhattan")
    queries: list[Query] = []
    while len(queries) < n:
        sx, sy, gx, gy = (int(v) for v in rng.integers(0, size, 4))
        if blocked[sy, sx] or blocked[gy, gx] or abs(sx - gx) + abs(sy - gy) < size // 2:
            continue
        if planner.plan((sx, sy), (gx, gy)) is not None:
            queries.append(Query((sx, sy), (gx, gy)))
    return f"random{size}-25-s{seed}", blocked, queries


def peers() -> dict[str, Callable[[np.ndarray], Callable[[Query], np.ndarray | None]]]:
    """Peer planners, each prepared once per map like ours; missing ones are skipped."""
    found: dict[str, Callable] = {}
    try:
        import pyastar2d

        def pyastar(diagonal: bool):
            def prepare(blocked: np.ndarray):
                weights = np.where(blocked, np.inf, 1.0).astype(np.float32)

                def run(q: Query):
                    p = pyastar2d.astar_path(weights, q.start[::-1], q.goal[::-1], allow_diagonal=diagonal)
                    return None if p is None else p[:, ::-1]

                return run

            return prepare

        found["pyastar2d 4c"] = pyastar(False)
        found["pyastar2d 8c"] = pyastar(True)
    except ImportError:
        print("pyastar2d not installed (pip install -e '.[bench]'): skipped", file=sys.stderr)
    try:
        import tcod.path

        def tcod_runner(graph):
            def run(q: Query):
                pf = tcod.path.Pathfinder(graph)
                pf.add_root(q.start[::-1])
                p = pf.path_to(q.goal[::-1])
                return p[:, ::-1] if len(p) else None

            return run

        def tcod4(blocked: np.ndarray):
            return tcod_runner(tcod.path.SimpleGraph(cost=(~blocked).astype(np.int8), cardinal=1, diagonal=0))

        def tcod8_exact(blocked: np.ndarray):
            # Integer costs 2378/3363 approximate 1 : sqrt(2) to 1e-7; diagonals need both side cells free.
            free = (~blocked).astype(np.int8)
            graph = tcod.path.CustomGraph(blocked.shape)
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    if (dx, dy) == (0, 0):
                        continue
                    if dx and dy:
                        side_x = np.roll(free, -dx, axis=1)
                        side_y = np.roll(free, -dy, axis=0)
                        graph.add_edge((dy, dx), 3363, cost=free, condition=side_x & side_y)
                    else:
                        graph.add_edge((dy, dx), 2378, cost=free)
            graph.set_heuristic(cardinal=2378, diagonal=3363)
            return tcod_runner(graph)

        found["tcod 4c"] = tcod4
        found["tcod 8c exact"] = tcod8_exact
    except ImportError:
        print("tcod not installed (pip install -e '.[bench]'): skipped", file=sys.stderr)
    return found


def ours(blocked: np.ndarray) -> dict[str, Callable[[Query], tuple[np.ndarray, int, float, str] | None]]:
    planners: dict[str, Callable[[], AStar | AmendedAStar]] = {
        "astar 4c": lambda: AStar(blocked, 4),
        "astar 8c": lambda: AStar(blocked, 8),
        "amended 4c": lambda: AmendedAStar(blocked, 4, TURN_COST),
        "amended 8c": lambda: AmendedAStar(blocked, 8, TURN_COST),
        "amended 4c field": lambda: AmendedAStar(blocked, 4, TURN_COST, heuristic="field"),
        "amended 8c field": lambda: AmendedAStar(blocked, 8, TURN_COST, heuristic="field"),
    }

    def wrap(make: Callable[[], AStar | AmendedAStar]):
        planner = make()

        def run(q: Query):
            r = planner.plan(q.start, q.goal)
            if isinstance(planner, AmendedAStar):
                planner.fields.clear()  # every query a first one: no field reused from an earlier goal
            return None if r is None else (r.cells, r.expanded, r.field_s, r.heuristic)

        return run

    def end_to_end(algorithm: str):
        grid = GridMap(blocked, 1.0)
        settings, vehicle = PlannerSettings(algorithm=algorithm, connectivity=4), VehicleSettings()

        def run(q: Query):
            # What `rover-planner plan` does but the geodesy: inflation, margin, search, drivable waypoints,
            # metrics and predicted times, on the defaults (the time cost: 7 cells per 90-degree pivot here).
            try:
                r = plan_route(grid, q.start, [q.goal], None, settings, vehicle)
            except NoRouteError:
                return None
            return r.cells, r.expanded, 0.0, r.heuristic

        return run

    return {**{k: wrap(p) for k, p in planners.items()},
            "plan astar 4c": end_to_end("astar"), "plan amended 4c": end_to_end("amended")}


def bench_map(name: str, blocked: np.ndarray, queries: list[Query], peer_makers: dict) -> None:
    ours_runs = ours(blocked)
    runs: dict[str, Callable] = {**ours_runs, **{k: make(blocked) for k, make in peer_makers.items()}}
    tallies = {k: Tally() for k in runs}
    for q in queries:
        for key, run in runs.items():
            t0 = time.perf_counter()
            out = run(q)
            ms = (time.perf_counter() - t0) * 1000.0
            t = tallies[key]
            t.ms.append(ms)
            if out is None:
                continue
            cells, expanded, field_s, heuristic = out if key in ours_runs else (out, 0, 0.0, "")
            t.expanded.append(expanded)
            t.field_ms.append(field_s * 1000.0)
            t.fielded += "field" in heuristic
            t.turns.append(route_metrics(cells, 1.0, 0.0, None).turns)
            length = path_length_8c(cells)
            t.lengths.append(length)
            if q.optimal is not None and "8c" in key and not key.startswith("amended"):
                t.exact.append(abs(length - q.optimal) <= 1e-4 * max(1.0, q.optimal))
    h, w = blocked.shape
    print(f"\n## {name} ({w}x{h}, {blocked.mean():.0%} blocked, {len(queries)} queries)")
    print(f"{'planner':16s} {'median ms':>10s} {'expanded':>10s} {'ns/exp':>7s} {'field ms':>9s} {'fielded':>8s} "
          f"{'turns':>7s} {'length':>9s} {'8c = optimal':>13s}")
    med = {k: statistics.median(t.ms) for k, t in tallies.items()}
    for key, t in tallies.items():
        ours_key = key in ours_runs and t.expanded
        exp = f"{statistics.median(t.expanded):.0f}" if ours_key else "-"
        # Time per expansion over the whole map's queries, the reverse search's time left out: what each
        # state costs the forward search.
        per = f"{(sum(t.ms) - sum(t.field_ms)) * 1e6 / max(1, sum(t.expanded)):.0f}" if ours_key else "-"
        field_ms = f"{statistics.mean(t.field_ms):.3f}" if ours_key and key.startswith("amended") else "-"
        fielded = f"{t.fielded}/{len(t.expanded)}" if ours_key and key.startswith("amended") else "-"
        exact = f"{sum(t.exact)}/{len(t.exact)}" if t.exact else "-"
        turns = f"{statistics.mean(t.turns):.1f}" if t.turns else "-"
        length = f"{statistics.mean(t.lengths):.1f}" if t.lengths else "-"
        print(f"{key:16s} {med[key]:10.3f} {exp:>10s} {per:>7s} {field_ms:>9s} {fielded:>8s} {turns:>7s} {length:>9s} "
              f"{exact:>13s}")
    pairs = [("astar 4c", "pyastar2d 4c"), ("astar 8c", "pyastar2d 8c"), ("astar 8c", "tcod 8c exact"),
             ("amended 4c", "pyastar2d 4c"), ("amended 8c", "pyastar2d 8c"), ("astar 4c", "tcod 4c"),
             ("amended 4c field", "pyastar2d 4c"), ("amended 8c field", "pyastar2d 8c"),
             ("plan astar 4c", "pyastar2d 4c"), ("plan amended 4c", "pyastar2d 4c"),
             ("plan astar 4c", "astar 4c"), ("plan amended 4c", "amended 4c")]
    ratios = [f"{a}/{b} = {med[a] / med[b]:.2f}x" for a, b in pairs if a in med and b in med]
    print("ratios: " + "; ".join(ratios))
    for c in ("4c", "8c"):
        a, b = tallies[f"amended {c}"], tallies[f"astar {c}"]
        if a.turns and b.turns and statistics.mean(b.turns) > 0:
            print(f"amended {c} vs astar {c}: turns {1 - statistics.mean(a.turns) / statistics.mean(b.turns):+.0%} "
                  f"fewer, length {statistics.mean(a.lengths) / statistics.mean(b.lengths) - 1:+.1%}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--queries", type=int, default=24, help="queries per map (default 24)")
    ap.add_argument("--quick", action="store_true", help="8 queries per map, random grids up to 1024 only")
    ap.add_argument("--maps", type=Path, default=SHARED / "benchmarks" / "movingai")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)
    n = 8 if args.quick else args.queries
    peer_makers = peers()
    # Warm the compiled core so the first map does not pay for loading it.
    warm_up()
    for c in (4, 8):
        AmendedAStar(np.zeros((8, 8), dtype=bool), c, 1.0).plan((0, 0), (7, 7))
        AmendedAStar(np.zeros((8, 8), dtype=bool), c, 1.0, heuristic="field").plan((0, 0), (7, 7))
        AStar(np.zeros((8, 8), dtype=bool), c).plan((0, 0), (7, 7))
    problems = []
    if (args.maps / "maps").is_dir():
        problems += movingai_problems(args.maps, n)
    else:
        print(f"Moving AI maps not found at {args.maps}: skipped", file=sys.stderr)
    sizes = [1024] if args.quick else [1024, 2048]
    problems += [random_problem(s, max(4, n // 3), args.seed) for s in sizes]
    print(f"# planner benchmark: turn cost {TURN_COST} cells for amended; every planner of ours on its auto "
          "heuristic (astar 4c: Manhattan, as pyastar2d's 4c uses) but 'field' (the distance field forced on)")
    for name, blocked, queries in problems:
        bench_map(name, blocked, queries, peer_makers)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
