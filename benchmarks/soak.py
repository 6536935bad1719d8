"""Soak: random goals on the warehouse with unknown pallets over a lossy link, for hours of simulated time.

The bundled simulator runs the warehouse world (the planner knows the racks, not the
pallets) with 10% loss each way; the planner drives one random reachable goal after
another exactly as `run` drives a mission (lidar, replans, uploads), recording both
sides to MCAP, until `--hours` of simulated time have passed. It reports goals reached,
collisions, failed uploads, replans, peak memory, and the frames the planner sent and
received against the frames its log holds, and writes them to docs/reliability.md
with `--write` (replacing the figures; the notes under them, from the first `##` heading, stay).

The drive is lock-stepped (docs/sitl.md), so the same seed gives the same soak on any machine
under any load; `--speedup N` runs the simulator's clock free at N times wall time instead.

    python benchmarks/soak.py [--hours 2] [--speedup N] [--loss 0.1] [--seed 1] [--write] [--logs DIR]
"""

from __future__ import annotations

import argparse
import json
import random
import resource
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from rover_planner.common.errors import MissionTransferError, NoRouteError, RoverPlannerError
from rover_planner.mission.schema import load_mission
from rover_planner.operations.drive import vehicle_link
from rover_planner.operations.mission_runner import MissionRun
from rover_planner.operations.sitl_process import SitlProcess
from rover_planner.planning.planner import planning_grid, warm_up
from rover_planner.telemetry.log_analysis import analyse
from rover_planner.telemetry.log_reader import LogReader, is_raw
from rover_planner.telemetry.log_topics import EVENTS_TOPIC
from rover_planner.telemetry.recorder import Recorder
from rover_planner.telemetry.run_log import RunLog

REPO = Path(__file__).resolve().parents[1]
MISSION = REPO / "missions" / "warehouse.yaml"


def free_goals(mission, rng: random.Random, n: int) -> list[tuple[int, int]]:
    """`n` random cells the rover may stand on, by the map the planner knows."""
    blocked = planning_grid(mission.grid, mission.vehicle.radius_m)
    ys, xs = np.nonzero(~blocked)
    picks = [rng.randrange(len(xs)) for _ in range(n)]
    return [(int(xs[i]), int(ys[i])) for i in picks]


GOAL_S = 600.0  # simulated seconds a goal may take before the soak counts it timed out and moves on
# The wall seconds a goal may take, at worst, lock-stepped: the simulated clock runs at no less than a tenth
# of wall time even on a loaded machine (it runs at some tens of times wall time on a quiet one).
GOAL_WALL_S = GOAL_S * 10


def soak(hours: float, speedup: float | None, loss: float, seed: int, logs: Path) -> dict[str, float | int | str]:
    mission = load_mission(MISSION)
    warm_up()
    rng = random.Random(seed)
    sitl = SitlProcess(MISSION, speedup, extra=["--loss", f"{loss:g}", "--seed", str(seed), "--log",
                                               str(logs / "stub.mcap")])
    rec = Recorder(logs / "planner.mcap")
    figures: dict[str, float | int | str] = {"goals": 0, "reached": 0, "unreachable": 0, "timeouts": 0,
                                             "failed_uploads": 0, "replans": 0, "collisions": 0}
    wall0 = time.monotonic()
    conn = None
    try:
        sitl.wait_ready()
        conn, vehicle = vehicle_link(sitl.url, 255, 20, rec, lockstep=speedup is None)
        log = RunLog(rec, mission)
        log.session("soak", ["benchmarks/soak.py", *sys.argv[1:]])  # the map origin, for replay's track
        run = MissionRun(conn, vehicle, replace(mission, goals=[]), mission.planner, mission.grid.blocked,
                         show=lambda text: None, log=log)
        run.prepare()
        in_a_row = 0  # goals found unreachable one after another: 20 means the rover is walled in
        while run.sim_time_s < hours * 3600 and in_a_row < 20:
            if sitl.exited() is not None:
                raise RoverPlannerError(f"the simulator exited: {sitl.error()}")
            figures["goals"] += 1
            try:
                run.go_to(free_goals(mission, rng, 1))
                reached = run.follow(GOAL_WALL_S if speedup is None else 2 * GOAL_S / speedup, vehicle_s=GOAL_S)
                figures["reached" if reached else "timeouts"] += 1
                in_a_row = 0
            except NoRouteError:  # walled in by pallets, on the map or found on the way
                figures["unreachable"] += 1
                in_a_row += 1
            except MissionTransferError:
                figures["failed_uploads"] += 1
            run.goals = []
            print(f"\rsim {run.sim_time_s / 3600:.2f} h: {figures['reached']} goals reached, "
                  f"{run.summary.replans} replans, {run.summary.collisions} collisions", end="", file=sys.stderr)
        figures["stuck"] = "yes" if in_a_row >= 20 else "no"
        figures["replans"], figures["collisions"] = run.summary.replans, run.summary.collisions
        figures["uploads"] = run.summary.uploads
        figures["sim_hours"] = round(run.sim_time_s / 3600, 2)
        figures["distance_km"] = round(run.summary.distance_m / 1000, 2)
        figures["sent"], figures["received"] = conn.mav.total_packets_sent, conn.mav.total_packets_received
    finally:
        if conn is not None:
            conn.close()
        rec.close()
        sitl.stop()
    print(file=sys.stderr)
    wall_s = time.monotonic() - wall0
    figures["wall_min"] = round(wall_s / 60, 1)
    figures["pace"] = round(float(figures["sim_hours"]) * 3600 / wall_s)
    figures["peak_rss_mib_planner"] = round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1)
    figures["peak_rss_mib_stub"] = round(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, 1)
    raw = {"in": 0, "out": 0}
    figures["legs_mended"] = figures["legs_not_clear"] = 0
    for ch, msg in LogReader(logs / "planner.mcap").messages():
        if is_raw(ch):
            raw[ch.metadata["direction"]] += 1
        elif ch.topic == EVENTS_TOPIC:
            event = json.loads(msg.data)
            if event["kind"] not in ("plan", "replan"):
                continue  # (a route_not_clear warning repeats its plan's figures)
            figures["legs_mended"] += event.get("legs_mended", 0)
            figures["legs_not_clear"] += event.get("legs_not_clear", 0)
    figures["recorded_out"], figures["recorded_in"] = raw["out"], raw["in"]
    a = analyse(logs / "planner.mcap")
    figures["link_loss_seen"] = f"{100 * max((q.loss for q in a.links), default=0.0):.1f}%"
    return figures


def report(f: dict, args: argparse.Namespace) -> str:
    ok = lambda cond: "met" if cond else "MISSED"  # noqa: E731
    clock_arg = "" if args.speedup is None else f" --speedup {args.speedup:g}"
    clock = ("lock-stepped to the planner's (docs/sitl.md)" if args.speedup is None
             else f"free-running at {args.speedup:g}x wall time")
    return f"""# Reliability: the soak run

Produced by `python benchmarks/soak.py --hours {args.hours:g}{clock_arg} --loss {args.loss:g} \\
--seed {args.seed} --write` on this repository's 2-core machine ({time.strftime('%Y-%m-%d')}): random goals on
the warehouse (the planner knows the racks, not the pallets), {100 * args.loss:g}% packet loss each way, the
planner driving as `run` does, both sides recorded to MCAP; the simulator's clock {clock}.

| figure | value | target |
|---|---|---|
| simulated time | {f['sim_hours']} h ({f['wall_min']} min wall, {f['pace']}x) \
| >= {args.hours:g} h |
| distance driven | {f['distance_km']} km | |
| goals tried / reached | {f['goals']} / {f['reached']} | |
| goals found unreachable (pallets) / timed out | {f['unreachable']} / {f['timeouts']} | |
| rover walled in (20 goals unreachable in a row) | {f['stuck']} | no: {ok(f['stuck'] == 'no')} |
| collisions | {f['collisions']} | 0: {ok(f['collisions'] == 0)} |
| failed uploads | {f['failed_uploads']} of {f['uploads']} | 0: {ok(f['failed_uploads'] == 0)} |
| replans | {f['replans']} | |
| legs re-chosen so the vehicle drives them clear (WP_RADIUS, cut corners) / left not clear | \
{f['legs_mended']} / {f['legs_not_clear']} | |
| packet loss seen in the log | {f['link_loss_seen']} | |
| peak memory (RSS) | planner {f['peak_rss_mib_planner']} MiB, stub {f['peak_rss_mib_stub']} MiB | |
| frames sent / recorded as sent | {f['sent']} / {f['recorded_out']} | equal: {ok(f['sent'] == f['recorded_out'])} |
| frames received / recorded | {f['received']} / {f['recorded_in']} | equal: {ok(f['received'] == f['recorded_in'])} |
"""


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hours", type=float, default=2.0)
    p.add_argument("--speedup", type=float, help="run the simulator's clock free at this many times wall time "
                   "(default: lock-stepped to the planner)")
    p.add_argument("--loss", type=float, default=0.1)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--write", action="store_true", help="write docs/reliability.md")
    p.add_argument("--logs", type=Path, help="keep the planner's and the stub's MCAP logs in this directory")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as d:
        logs = args.logs or Path(d)
        logs.mkdir(parents=True, exist_ok=True)
        figures = soak(args.hours, args.speedup, args.loss, args.seed, logs)
    text = report(figures, args)
    print(text)
    if args.write:
        # The figures are replaced; what was written by hand under them (from the first heading on) stays.
        doc = REPO / "docs" / "reliability.md"
        kept = doc.read_text() if doc.exists() else ""
        doc.write_text(text + (kept[kept.index("\n## "):] if "\n## " in kept else ""))


if __name__ == "__main__":
    main()
