"""The `rover-planner` command line: parse arguments, call the core, print results.

Every RoverPlannerError becomes one line on stderr and its exit code (2 bad
input, 3 no route); nothing the user did wrong prints a traceback.

Example:
    >>> main(["plan", "no-such-mission.yaml"])
    2
"""

from __future__ import annotations

import argparse
import json
import math
import signal
import sys
import time
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

from rover_planner import __version__
from rover_planner.common.cli_parser import OneLineParser
from rover_planner.common.errors import InputError, LogFileError, PlanningError, RoverPlannerError
from rover_planner.mavlink.signing import resolve_key, signing_options
from rover_planner.mavlink.signing import sysid_list as _sysids
from rover_planner.mission.schema import Mission, load_mission
from rover_planner.planning.settings import ALGORITHMS

if TYPE_CHECKING:
    from rover_planner.mission.geo import GeoPoint
    from rover_planner.mission.plan import Plan
    from rover_planner.telemetry.recorder import Recorder

# Each command imports what it uses: numba (planning) and pymavlink take a third of a second to load,
# which `replay` and `--help` need not wait for.


def _turn_cost(text: str) -> float | str:
    if text == "auto":
        return text
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected metres or 'auto', not {text!r}") from None
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of metres >= 0, not {text}")
    return value



def _positive_mb(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 1.0):
        raise argparse.ArgumentTypeError(f"expected a size in MB of at least 1, not {text!r}")
    return value


def _algorithms(text: str) -> list[str]:
    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [n for n in names if n not in ALGORITHMS]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"expected names from {', '.join(ALGORITHMS)}, not {text!r}")
    return list(dict.fromkeys(names))


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of `rover-planner` and its subcommands."""
    parser = OneLineParser(prog="rover-planner", description="MAVLink mission planner for ground rovers.")
    parser.add_argument("--version", action="version", version=f"rover-planner {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=OneLineParser)
    plan = sub.add_parser("plan", help="plan a mission file into a route and waypoints")
    plan.add_argument("mission", help="mission YAML file")
    plan.add_argument("--algorithm", choices=ALGORITHMS, help="override planner.algorithm (default: amended)")
    plan.add_argument("--connectivity", type=int, choices=(4, 8), help="override planner.connectivity")
    plan.add_argument("--turn-cost", type=_turn_cost, metavar="METRES|auto",
                      help="override planner.turn_cost_m; auto derives it from the vehicle's pivot time")
    plan.add_argument("--json", action="store_true", help="print one JSON object instead of the summary")
    plan.add_argument("--out", metavar="FILE", help="write waypoints: .waypoints/.txt (QGC WPL 110) or .plan (QGC)")
    plan.add_argument("--png", metavar="FILE", help="render the map and route to a PNG image")
    plan.add_argument("--compare", action="store_true",
                      help="with --png: overlay the astar and amended routes (and paper, if chosen)")

    up = sub.add_parser("upload", help="plan (for a mission file) and upload a route to a vehicle, then verify it")
    up.add_argument("route", help="mission YAML, or a .waypoints/.txt (QGC WPL 110) or .plan file")
    up.add_argument("--connect", required=True, help="pymavlink connection: udpin:/udpout:HOST:PORT, tcp:, serial")
    up.add_argument("--start", action="store_true", help="arm and switch to AUTO after the upload")
    _link_options(up)

    run = sub.add_parser("run", help="the main job: plan, upload, drive, replan around what the rover sees")
    run.add_argument("mission", help="mission YAML file")
    run.add_argument("--connect", help="vehicle connection; without it the bundled simulator is started")
    run.add_argument("--speedup", type=float, default=20.0, help="simulator speed-up when it is started (default 20)")
    run.add_argument("--algorithm", choices=ALGORITHMS, help="override planner.algorithm")
    run.add_argument("--connectivity", type=int, choices=(4, 8), help="override planner.connectivity")
    run.add_argument("--known", choices=("map", "none", "world"), default="map",
                     help="what the planner knows at the start: the mission's map (default), nothing (the paper's "
                          "unknown environment), or the true world")
    run.add_argument("--timeout", type=float, default=600.0, help="give up after this many wall seconds")
    _link_options(run)

    serve = sub.add_parser("serve", help="route MAVLink between a vehicle and ground stations, planning their go-tos")
    serve.add_argument("--mission", required=True, help="mission YAML: the map to plan on, the vehicle's settings")
    serve.add_argument("--vehicle", required=True, help="the vehicle's connection (pymavlink string)")
    serve.add_argument("--gcs", action="append", required=True,
                       help="a ground station's connection, e.g. udpout:127.0.0.1:14550 for QGroundControl; repeat")
    serve.add_argument("--known", choices=("map", "none", "world"), default="map", help="what the planner knows")
    serve.add_argument("--sign-gcs", action="store_true",
                       help="with a signing key: sign the GCS links too, and drop unsigned frames from them")
    serve.add_argument("--allow-gcs", type=_sysids, metavar="ID[,ID...]",
                       help="only ground stations with these sysids may command the vehicle through us")
    _link_options(serve)

    replay = sub.add_parser("replay", help="analyse recorded MCAP logs; plot, export or re-broadcast one")
    replay.add_argument("logs", nargs="+", metavar="LOG.mcap", help="one log (summary) or several (comparison)")
    replay.add_argument("--json", action="store_true", help="print JSON (an object, or a list for several logs)")
    replay.add_argument("--png", metavar="FILE", help="draw the map, routes, track, obstacles, speed and heading")
    replay.add_argument("--udp", metavar="URL", help="re-send the vehicle's frames to a ground station, "
                                                     "e.g. udpout:127.0.0.1:14550")
    replay.add_argument("--rate", choices=("1", "10", "max"), default="1", help="with --udp: pace (default 1x)")
    replay.add_argument("--tlog", metavar="OUT.tlog", help="export the vehicle link as a MAVLink telemetry log")

    cmp = sub.add_parser("compare", help="plan and drive missions with each algorithm; tabulate what turns cost")
    cmp.add_argument("missions", nargs="+", metavar="MISSION", help="mission YAML files")
    cmp.add_argument("--algorithms", type=_algorithms, default=["astar", "amended", "paper"],
                     help="comma-separated, from astar, amended, paper (default: all three)")
    cmp.add_argument("--known", choices=("none", "full", "map"), default="none",
                     help="what the planner knows at the start: nothing (default; the paper's unknown "
                          "environment, obstacles found by the lidar), the true world, or the mission's map")
    cmp.add_argument("--speedup", type=float, default=20.0, help="simulator speed-up (default 20)")
    cmp.add_argument("--repeats", type=int, default=5, help="plans timed per row; the median is shown (default 5)")
    cmp.add_argument("--md", metavar="FILE", help="also write the table as Markdown")
    cmp.add_argument("--png", metavar="FILE", help="a grouped bar chart of travel time and turns")
    cmp.add_argument("--json", action="store_true", help="print JSON instead of the table")
    cmp.add_argument("--logs", metavar="DIR", help="keep each drive's MCAP log in this folder")

    imp = sub.add_parser("import-tlog", help="convert a MAVLink telemetry log (.tlog) to an MCAP log")
    imp.add_argument("tlog", help="MAVProxy / QGroundControl .tlog file")
    imp.add_argument("out", metavar="OUT.mcap", help="the MCAP log to write")
    return parser


def _link_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--gcs-sysid", type=int, default=255, choices=range(1, 256), metavar="1-255",
                   help="our MAVLink system id as a ground station (default 255)")
    p.add_argument("--wait", type=float, default=10.0, help="seconds to wait for the vehicle's heartbeat")
    log = p.add_mutually_exclusive_group()
    log.add_argument("--log", metavar="FILE.mcap",
                     help="record the links and the planner's topics to this MCAP file "
                          "(default: logs/<command>-<time>.mcap)")
    log.add_argument("--no-log", action="store_true", help="record nothing")
    p.add_argument("--log-max-mb", type=_positive_mb, metavar="MB",
                   help="cut the log into parts of about this size: FILE.mcap, FILE.2.mcap, ... (default 1024)")
    signing_options(p)


def plan_json(mission: Mission, plan: Plan) -> dict:
    """The `plan --json` object."""
    m = plan.metrics
    return {
        "mission": mission.name,
        "source": mission.source,
        "algorithm": plan.algorithm,
        "connectivity": plan.connectivity,
        "turn_cost_m": plan.turn_cost_m,
        "resolution_m": mission.grid.resolution,
        "length_m": m.length_m,
        "turns": m.turns,
        "heading_change_deg": m.heading_change_deg,
        "cost": m.cost_m,
        "start": list(mission.start),
        "start_heading": mission.start_heading,
        "goals": [list(g) for g in mission.goals],
        "cells": plan.cells.tolist(),
        "waypoints": [{"x": w.x, "y": w.y, "lat": w.lat, "lon": w.lon} for w in plan.waypoints],
        "expanded": plan.expanded,
        "plan_ms": plan.plan_ms,
        **plan.drive.figures(),
    }


def _summary(mission: Mission, plan: Plan, auto: bool) -> str:
    g, m = mission.grid, plan.metrics
    lines = [
        f"mission {mission.name} ({mission.source}): {g.width}x{g.height} cells of {g.resolution} m",
        f"{plan.algorithm}, {plan.connectivity}-connected, turn cost {plan.turn_cost_m:.2f} m"
        + (" (auto, from the vehicle's pivot time)" if auto else ""),
        f"route: {m.length_m:.2f} m, {m.turns} turn{'' if m.turns == 1 else 's'} ({m.heading_change_deg:.0f} deg), "
        f"cost {m.cost_m:.2f} m, "
        f"{len(plan.waypoints)} waypoints",
        f"search: {plan.expanded} expansions in {plan.plan_ms:.1f} ms",
    ]
    mended = plan.drive.repaired
    if mended:
        lines.append(f"waypoints re-chosen {mended} time{'' if mended == 1 else 's'} so that the vehicle drives "
                     "them clear (WP_RADIUS, cut corners)")
    if plan.drive.faults:
        lines.append(f"warning: {plan.drive.warning()}")
    lines.append("   #  cell          lat            lon")
    lines += [f"{i:4d}  {f'({w.x},{w.y})':12s}  {w.lat:.8f}  {w.lon:.8f}" for i, w in enumerate(plan.waypoints)]
    return "\n".join(lines)


def _prepare_core() -> None:
    """Load (or, the first time, compile) the search core before anything is timed."""
    from rover_planner.planning.driven_route import mending_is_compiled
    from rover_planner.planning.planner import warm_up
    from rover_planner.planning.search_core import core_is_compiled

    if not (core_is_compiled() and mending_is_compiled()):
        print("rover-planner: compiling the planner core (first run only, a few seconds)...", file=sys.stderr,
              flush=True)
    warm_up()


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse unusable output paths before planning, so nothing is half-written."""
    from rover_planner.mission.waypoint_files import check_waypoint_path

    if args.out:
        check_waypoint_path(args.out)
    _check_output("--png", args.png, ".png")


def _check_output(option: str, path: str | None, suffix: str | None = None) -> None:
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
    _prepare_core()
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
        route = WaypointMission(home_point(mission), [GeoPoint(w.lat, w.lon, 0.0) for w in plan.waypoints[1:]])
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


def _route_for_upload(path: str) -> tuple[GeoPoint, list[GeoPoint], str, Mission | None]:
    """Home and route from a mission (planned now) or a waypoint file, what it was, and the mission."""
    from rover_planner.mission.geo import GeoPoint
    from rover_planner.mission.waypoint_files import read_waypoint_file

    if _is_mission(path):
        from rover_planner.mission.plan import home_point, plan_mission

        mission = load_mission(path)
        _prepare_core()
        plan = plan_mission(mission)
        route = [GeoPoint(w.lat, w.lon, 0.0) for w in plan.waypoints[1:]]
        return home_point(mission), route, f"planned {plan.algorithm}: {plan.metrics.length_m:.1f} m", mission
    wp = read_waypoint_file(path)
    return wp.home, wp.waypoints, f"read {len(wp.waypoints)} waypoints", None


def _transfer_progress(done: int, total: int) -> None:
    """Progress of a long transfer on a terminal: one line, rewritten."""
    if total >= 50 and sys.stderr.isatty() and (done % 25 == 0 or done == total):
        print(f"\r  {done}/{total} items", end="\n" if done == total else "", file=sys.stderr, flush=True)


def _signing_key(args: argparse.Namespace) -> bytes | None:
    return resolve_key(args.signing_key, args.signing_passphrase, args.signing_key_file)


def _open_recorder(args: argparse.Namespace, command: str) -> Recorder | None:
    """The MCAP log of this command (before any link is opened, so a bad path stops nothing midway)."""
    from rover_planner.telemetry.recorder import DEFAULT_MAX_BYTES, Recorder, default_log_path

    if args.no_log:
        return None
    path = Path(args.log) if args.log else default_log_path(command)
    if path.suffix.lower() != ".mcap":
        raise LogFileError(str(path), "--log", "", "must name a .mcap file")
    max_bytes = int(args.log_max_mb * 2**20) if args.log_max_mb else DEFAULT_MAX_BYTES
    return Recorder(path, exclusive=not args.log, max_bytes=max_bytes)


def _close_recorder(rec: Recorder | None) -> None:
    if rec is not None:
        rec.close()
        if rec.failed:
            print(f"rover-planner: log {rec.path} holds what was recorded before: {rec.failed}", file=sys.stderr,
                  flush=True)
        else:
            print(f"rover-planner: log {rec.path} ({rec.messages} messages)", file=sys.stderr, flush=True)


def cmd_upload(args: argparse.Namespace) -> int:
    from rover_planner.mavlink.mission_protocol import MissionClient, mission_items
    from rover_planner.mavlink.vehicle_commands import arm, mission_start
    from rover_planner.operations.drive import vehicle_link
    from rover_planner.telemetry.run_log import RunLog

    home, route, what, mission = _route_for_upload(args.route)
    rec = _open_recorder(args, "upload")
    log = RunLog(rec, mission) if mission is not None else None
    if log is not None:
        log.session("upload", args.argv)
    elif rec is not None:
        rec.metadata("rover-planner", {"command": "upload", "argv": " ".join(args.argv), "route": args.route})
        rec.attach_file(args.route)
    try:
        conn, vehicle = vehicle_link(args.connect, args.gcs_sysid, args.wait, rec, _signing_key(args))
        try:
            items = mission_items(home, route, vehicle.ardupilot)
            client = MissionClient(conn, vehicle.sysid, vehicle.compid, progress=_transfer_progress)
            report = client.upload(items)
            client.verify(items)
            text = (f"{what}; uploaded {report.items} items ({report.bytes} bytes, {report.retries} retries) to "
                    f"vehicle {vehicle.sysid} in {report.seconds:.2f} s, verified")
            if log is not None:
                log.event("upload", "info", text, items=report.items, retries=report.retries,
                          seconds=report.seconds, bytes=report.bytes)
            print(text)
            if args.start:
                arm(conn, vehicle)
                mission_start(conn, vehicle)
                print("armed, mission started (AUTO)")
        finally:
            conn.close()
    finally:
        _close_recorder(rec)
    return 0


def _is_mission(path: str) -> bool:
    return Path(path).suffix.lower() in (".yaml", ".yml")


def cmd_run(args: argparse.Namespace) -> int:
    from rover_planner.operations.drive import DriveOptions, drive
    from rover_planner.telemetry.run_log import RunLog

    mission = load_mission(args.mission)
    _prepare_core()
    settings = replace(mission.planner, algorithm=args.algorithm or mission.planner.algorithm,
                       connectivity=args.connectivity or mission.planner.connectivity)
    rec = _open_recorder(args, "run")
    log = RunLog(rec, mission)
    log.session("run", args.argv)
    options = DriveOptions(args.connect, args.speedup, args.gcs_sysid, args.wait, args.timeout, _signing_key(args))
    try:
        s = drive(mission, Path(args.mission), settings, args.known, log, options)
    except KeyboardInterrupt:
        print("\nrover-planner: interrupted; the rover is told to HOLD", file=sys.stderr)
        return 130
    finally:
        _close_recorder(rec)
    print(f"goal reached: {s.travel_s:.1f} s travel (simulated), {s.distance_m:.1f} m, {s.turns} turns, "
          f"{s.replans} replans, {s.collisions} collisions, planning {s.planning_ms:.0f} ms, {s.uploads} uploads")
    return 0


def cmd_serve(args: argparse.Namespace) -> int:
    from rover_planner.operations.service import PlannerService
    from rover_planner.telemetry.run_log import RunLog

    mission = load_mission(args.mission)
    _prepare_core()
    rec = _open_recorder(args, "serve")
    log = RunLog(rec, mission)
    log.session("serve", args.argv)
    try:
        key = _signing_key(args)
        if args.sign_gcs and key is None:
            raise InputError("serve", "--sign-gcs", "", "needs a signing key (--signing-key, ...)")
        service = PlannerService(mission, args.vehicle, args.gcs, args.known, args.gcs_sysid, args.wait, log=log,
                                 signing_key=key, sign_gcs=args.sign_gcs, allowed_gcs=args.allow_gcs)
        signal.signal(signal.SIGTERM, lambda *_: service.stop())
        print(f"rover-planner: serving vehicle {service.vehicle.sysid} ({args.vehicle}) to {', '.join(args.gcs)}; "
              "go-to commands are planned", flush=True)
        try:
            service.run()
        except KeyboardInterrupt:
            pass
        finally:
            service.close()
    finally:
        _close_recorder(rec)
    return 0


class _ProgressBar:
    """A progress bar on stderr (a terminal only), shown once reading has taken more than a second."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.t0 = time.monotonic()
        self.shown = False

    def __call__(self, fraction: float) -> None:
        if sys.stderr.isatty() and time.monotonic() - self.t0 > 1.0:
            bar = "#" * int(30 * fraction)
            print(f"\r{self.label} [{bar:<30}] {100 * fraction:3.0f}%", end="", file=sys.stderr, flush=True)
            self.shown = True

    def done(self) -> None:
        if self.shown:
            print(f"\r{self.label} [{'#' * 30}] 100%", file=sys.stderr, flush=True)


def cmd_replay(args: argparse.Namespace) -> int:
    from rover_planner.telemetry.log_analysis import analyse
    from rover_planner.telemetry.log_report import comparison_table, summary_json, summary_text

    _check_output("--png", args.png, ".png")
    _check_output("--tlog", args.tlog)
    analyses = []
    for path in args.logs:
        bar = _ProgressBar(Path(path).name)
        a = analyse(path, progress=bar, series=bool(args.png))
        bar.done()
        if a.problem:
            print(f"rover-planner: warning: {path}: {a.problem}", file=sys.stderr)
        analyses.append(a)
    if args.json:
        out = [summary_json(a) for a in analyses]
        print(json.dumps(out[0] if len(out) == 1 else out))
    else:
        print(summary_text(analyses[0]) if len(analyses) == 1 else comparison_table(analyses))
    if args.png:
        from rover_planner.telemetry.log_report import render_log_png

        try:
            render_log_png(args.png, analyses[0])
        except OSError as e:
            raise InputError(args.png, "--png", "", e.strerror or str(e)) from None
        print(f"wrote image: {args.png}", file=sys.stderr)
    if args.tlog:
        from rover_planner.telemetry.tlog import export_tlog

        n = export_tlog(args.logs[0], args.tlog)
        print(f"wrote {n} frames to {args.tlog}", file=sys.stderr)
        _warn_if_none(n, args.logs[0])
    if args.udp:
        from rover_planner.telemetry.log_playback import play

        rate = None if args.rate == "max" else float(args.rate)
        print(f"replaying the vehicle's frames to {args.udp} at {args.rate}x...", file=sys.stderr, flush=True)
        bar = _ProgressBar(f"replay to {args.udp}")
        span = max(analyses[0].wall_s, 1e-9)
        n = play(args.logs[0], args.udp, rate, on_progress=lambda sent, log_s: bar(min(log_s / span, 1.0)))
        bar.done()
        print(f"sent {n} frames to {args.udp}", file=sys.stderr)
        _warn_if_none(n, args.logs[0])
    return 0


def _warn_if_none(frames: int, log: str) -> None:
    if frames == 0:
        print(f"rover-planner: warning: {log} holds no frames the vehicle sent", file=sys.stderr)


def cmd_compare(args: argparse.Namespace) -> int:
    from rover_planner.operations.compare import compare
    from rover_planner.operations.compare_report import compare_json, render_compare_png, table
    from rover_planner.operations.drive import DriveOptions

    _check_output("--md", args.md)
    _check_output("--png", args.png, ".png")
    if args.repeats < 1:
        raise InputError("compare", "--repeats", args.repeats, "must be at least 1")
    for m in args.missions:
        load_mission(m)  # every mission checked before the first drive
    _prepare_core()
    rows = compare([Path(m) for m in args.missions], args.algorithms, args.known,
                   DriveOptions(speedup=args.speedup), args.repeats, Path(args.logs) if args.logs else None,
                   progress=lambda text: print(f"rover-planner: {text}...", file=sys.stderr, flush=True))
    if args.md:
        _write_text(args.md, table(rows, markdown=True) + "\n")
    if args.png:
        render_compare_png(args.png, rows)
    print(json.dumps(compare_json(rows)) if args.json else table(rows))
    return 0


def _write_text(path: str, text: str) -> None:
    try:
        Path(path).write_text(text)
    except OSError as e:
        raise InputError(path, None, "", e.strerror or str(e)) from None


def cmd_import_tlog(args: argparse.Namespace) -> int:
    from rover_planner.telemetry.tlog import import_tlog

    if Path(args.out).suffix.lower() != ".mcap":
        raise LogFileError(args.out, None, "", "must name a .mcap file")
    n = import_tlog(args.tlog, args.out)
    print(f"imported {n} frames from {args.tlog} into {args.out}")
    if n == 0:
        print(f"rover-planner: warning: {args.tlog} holds no MAVLink frames", file=sys.stderr)
    return 0


def _interrupt(*_: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Run `rover-planner` with `argv` (default: sys.argv); returns the exit code."""
    parser = build_parser()
    args = parser.parse_args(argv)
    args.argv = ["rover-planner", *(sys.argv[1:] if argv is None else argv)]
    if getattr(args, "compare", False) and not args.png:
        parser.error("--compare draws on the --png image; give --png FILE too")
    if args.command == "replay" and len(args.logs) > 1 and (args.png or args.udp or args.tlog):
        parser.error("--png, --udp and --tlog take a single log")
    if args.command == "replay" and args.rate != "1" and not args.udp:
        parser.error("--rate paces --udp; give --udp URL too")
    if args.command in ("run", "upload", "compare"):
        # `timeout`, systemd and docker stop send SIGTERM: stop as on Ctrl-C (HOLD, logs closed, summary written).
        signal.signal(signal.SIGTERM, _interrupt)
    try:
        return {"plan": cmd_plan, "upload": cmd_upload, "run": cmd_run, "serve": cmd_serve, "replay": cmd_replay,
                "import-tlog": cmd_import_tlog, "compare": cmd_compare}[args.command](args)
    except RoverPlannerError as e:
        print(f"rover-planner: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("rover-planner: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0

