"""`rover-planner plan`: a mission planned, printed as a summary or JSON, written as waypoints or a PNG;
and what every planning command does first (load the compiled core, check its output paths).

Example:
    >>> check_output("--png", "route.jpg", ".png")
    Traceback (most recent call last):
    ...
    rover_planner.common.errors.InputError: route.jpg: --png: must name a .png file
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from rover_planner.common.errors import InputError, PlanningError
from rover_planner.common.text_table import text_table
from rover_planner.mission.reversing import backing_phrase
from rover_planner.mission.schema import Mission, load_mission

if TYPE_CHECKING:
    from rover_planner.mission.plan import Plan
    from rover_planner.planning.fleet import FleetPlan


def plan_json(mission: Mission, plan: Plan) -> dict:
    """The `plan --json` object."""
    m = plan.metrics
    return {
        "mission": mission.name,
        "source": mission.source,
        "algorithm": plan.algorithm,
        "connectivity": plan.connectivity,
        "car_turn_radius_m": plan.car_turn_radius_m,
        "cost_model": plan.cost,
        "turn_cost_m": plan.turn_cost_m,
        "resolution_m": mission.grid.resolution,
        "length_m": m.length_m,
        "turns": m.turns,
        "heading_change_deg": m.heading_change_deg,
        "cost": m.cost_m,
        "predicted_travel_s": plan.predicted_travel_s,
        "start": list(mission.start),
        "start_heading": mission.start_heading,
        # The start as ArduPilot SITL's --home LAT,LON,ALT,YAW: the simulated rover boots where the plan starts.
        "sitl_home": f"{plan.waypoints[0].lat:.7f},{plan.waypoints[0].lon:.7f},{mission.origin.alt:g},"
                     f"{mission.start_heading or 0.0:g}",  # no start heading: any will do
        "goals": [list(g) for g in mission.goals],
        "cells": plan.cells.tolist(),
        "waypoints": [{"x": w.x, "y": w.y, "lat": w.lat, "lon": w.lon, "eta_s": w.eta_s, "backing": w.backing}
                      for w in plan.waypoints],
        "expanded": plan.expanded,
        "heuristic": plan.heuristic,
        "plan_ms": plan.plan_ms,
        **plan.drive.figures(),
    }


def _summary(mission: Mission, plan: Plan, auto: bool) -> str:
    g, m = mission.grid, plan.metrics
    lines = [
        f"mission {mission.name} ({mission.source}): {g.width}x{g.height} cells of {g.resolution} m",
        (f"{plan.algorithm} over the car lattice (8 headings, arcs of at least {plan.car_turn_radius_m:g} m), "
         if plan.car_turn_radius_m is not None else f"{plan.algorithm}, {plan.connectivity}-connected, ")
        + ("cost: travel time (no pivots: the arcs are driven at cruise speed)"
           if plan.cost == "time" and plan.car_turn_radius_m is not None else
           f"cost: travel time (a 90-degree pivot loses what {plan.turn_cost_m:.2f} m of driving takes)"
           if plan.cost == "time" else
           f"turn cost {plan.turn_cost_m:.2f} m" + (" (auto, from the vehicle's pivot time)" if auto else "")),
        f"route: {m.length_m:.2f} m, {m.turns} turn{'' if m.turns == 1 else 's'} ({m.heading_change_deg:.0f} deg), "
        f"cost {m.cost_m:.2f} m, "
        f"{len(plan.waypoints)} waypoints, predicted travel {plan.predicted_travel_s:.1f} s",
        f"search: {plan.expanded} expansions in {plan.plan_ms:.1f} ms (heuristic: {plan.heuristic})",
    ]
    mended = plan.drive.repaired
    if mended:
        lines.append(f"waypoints re-chosen {mended} time{'' if mended == 1 else 's'} so that the vehicle drives "
                     "them clear (WP_RADIUS, cut corners)")
    if plan.drive.faults:
        lines.append(f"warning: {plan.drive.warning()}")
    if mission.vehicle.steering == "ackermann" and plan.car_turn_radius_m is None:
        lines.append(f"warning: vehicle.steering is ackermann, but {plan.algorithm} plans pivot turns the vehicle "
                     "cannot make (amended plans for a car)")
    if backing := backing_phrase(plan.backing):
        lines.append(f"{backing} (MAV_CMD_DO_SET_REVERSE in its mission)")
    lines.append("   #  cell          lat            lon              eta s")
    lines += [f"{i:4d}  {f'({w.x},{w.y})':12s}  {w.lat:.8f}  {w.lon:.8f}  {w.eta_s:7.1f}"
              + ("  backing up" if w.backing else "") for i, w in enumerate(plan.waypoints)]
    return "\n".join(lines)


def fleet_json(mission: Mission, fleet: FleetPlan) -> dict:
    """The `plan --json` object of a fleet mission: every rover's timed route and the fleet's figures."""
    return {
        "mission": mission.name,
        "source": mission.source,
        "resolution_m": mission.grid.resolution,
        "rovers": [{"name": v.name, "sysid": v.sysid, "start": list(v.start), "goals": [list(g) for g in v.goals],
                    "cells": r.cells.tolist(), "arrive_s": r.arrive_s.tolist(),
                    "leave_s": [t if t != float("inf") else None for t in r.leave_s.tolist()],
                    "travel_s": r.travel_s, "alone_s": r.alone_s, "waits_s": r.waits_s, "expanded": r.expanded}
                   for v, r in zip(mission.fleet, fleet.routes, strict=True)],
        "sum_s": fleet.sum_s,
        "lower_bound_s": fleet.lower_bound_s,
        "makespan_s": fleet.makespan_s,
        "method": fleet.method,
        "priority_escalations": fleet.restarts,
        "plan_ms": fleet.planning_s * 1000.0,
    }


def _fleet_summary(mission: Mission, fleet: FleetPlan) -> str:
    g = mission.grid
    rows = [[v.name, str(v.sysid), str(len(r.cells)), f"{r.travel_s:.1f}", f"{r.alone_s:.1f}", f"{r.waits_s:.1f}"]
            for v, r in zip(mission.fleet, fleet.routes, strict=True)]
    return "\n".join([
        f"fleet mission {mission.name} ({mission.source}): {len(mission.fleet)} rovers on {g.width}x{g.height} "
        f"cells of {g.resolution} m, planned together in {fleet.planning_s * 1000:.0f} ms ({fleet.method}"
        f"{f' after {fleet.restarts} priority escalations' if fleet.restarts else ''})",
        *text_table(["rover", "sysid", "cells", "travel s", "alone s", "waits s"], rows),
        f"sum of travel times {fleet.sum_s:.1f} s (lower bound {fleet.lower_bound_s:.1f} s: "
        f"{fleet.sum_s / fleet.lower_bound_s:.3f}x), makespan {fleet.makespan_s:.1f} s",
    ])


def _plan_fleet(args: argparse.Namespace, mission: Mission) -> int:
    from rover_planner.mission.plan import plan_fleet_mission
    from rover_planner.planning.sipp import warm_up

    for option, value in (("--out", args.out), ("--algorithm", args.algorithm),
                          ("--turn-cost", args.turn_cost), ("--compare", args.compare or None)):
        if value is not None:
            raise InputError(mission.source, option, "", "not for a fleet mission (yet): its rovers are planned "
                             "together, on the travel-time cost")
    warm_up()
    try:
        fleet = plan_fleet_mission(mission, args.connectivity)
    except PlanningError as e:
        raise type(e)(f"{mission.source}: {e}") from None
    if args.png:
        from rover_planner.mission.render import render_fleet_png  # matplotlib is slow to import: only when drawing

        render_fleet_png(args.png, mission, fleet)
    print(json.dumps(fleet_json(mission, fleet)) if args.json else _fleet_summary(mission, fleet))
    if args.png and not args.json:
        print(f"wrote image: {Path(args.png)}")
    return 0


def prepare_core() -> None:
    """Load (or, the first time, compile) the search core before anything is timed."""
    from rover_planner.planning.car_lattice import lattice_is_compiled
    from rover_planner.planning.driven_route import mending_is_compiled
    from rover_planner.planning.planner import warm_up
    from rover_planner.planning.search_core import core_is_compiled

    if not (core_is_compiled() and mending_is_compiled() and lattice_is_compiled()):
        print("rover-planner: compiling the planner core (first run only, a few seconds)...", file=sys.stderr,
              flush=True)
    warm_up()


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse unusable output paths before planning, so nothing is half-written."""
    from rover_planner.mission.waypoint_files import check_waypoint_path

    if args.out:
        check_waypoint_path(args.out)
    check_output("--png", args.png, ".png")


def check_output(option: str, path: str | None, suffix: str | None = None) -> None:
    """An output file the command will write: the right kind, in a folder that exists."""
    if not path:
        return
    if suffix and Path(path).suffix.lower() != suffix:
        raise InputError(path, option, "", f"must name a {suffix} file")
    if not Path(path).resolve().parent.is_dir():
        raise InputError(path, option, "", "its folder does not exist")


def cmd_plan(args: argparse.Namespace) -> int:
    from rover_planner.mission.geo import GeoPoint
    from rover_planner.mission.plan import home_point, plan_mission
    from rover_planner.mission.waypoint_files import WaypointMission, write_waypoint_file

    _check_outputs(args)
    mission = load_mission(args.mission)
    prepare_core()
    if mission.fleet:
        return _plan_fleet(args, mission)
    try:
        plan = plan_mission(mission, args.algorithm, args.connectivity, args.turn_cost)
        plans = [plan]
        if args.png and args.compare:
            for other in ("astar", "amended"):
                if other != plan.algorithm:
                    plans.append(plan_mission(mission, other, args.connectivity, args.turn_cost))
    except PlanningError as e:
        raise type(e)(f"{mission.source}: {e}") from None
    if args.out:
        route = WaypointMission(home_point(mission), [GeoPoint(w.lat, w.lon, 0.0) for w in plan.waypoints[1:]],
                                plan.gears)
        write_waypoint_file(args.out, route, cruise_speed_m_s=mission.vehicle.speed_m_s)
    if args.png:
        from rover_planner.mission.render import render_png  # matplotlib is slow to import: only when drawing

        render_png(args.png, mission, plans)
    if args.json:
        print(json.dumps(plan_json(mission, plan)))
    else:
        auto = args.turn_cost == "auto" or (args.turn_cost is None and mission.planner.turn_cost_m is None)
        print(_summary(mission, plan, auto))
        for label, path in (("waypoints", args.out), ("image", args.png)):
            if path:
                print(f"wrote {label}: {Path(path)}")
    return 0
