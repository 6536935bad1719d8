"""The `rover-planner` command line: parse arguments, run the subcommand, turn errors into exit codes.

Every RoverPlannerError becomes one line on stderr and its exit code (2 bad
input, 3 no route); nothing the user did wrong prints a traceback. Each
subcommand's handler lives beside the others of its kind: plan.py (plan),
vehicle.py (upload, run, serve, compare), logs.py (replay, import-tlog, logs index/query),
sweep.py (sweep, sweep report).

Example:
    >>> main(["plan", "no-such-mission.yaml"])
    2
"""

from __future__ import annotations

import argparse
import math
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

from rover_planner import __version__
from rover_planner.cli.logs import cmd_import_tlog, cmd_layout, cmd_logs_index, cmd_logs_query, cmd_replay
from rover_planner.cli.plan import cmd_plan
from rover_planner.cli.sweep import cmd_sweep, cmd_sweep_report
from rover_planner.cli.vehicle import cmd_compare, cmd_run, cmd_serve, cmd_upload
from rover_planner.common.cli_parser import OneLineParser
from rover_planner.common.errors import RoverPlannerError
from rover_planner.mavlink.signing import signing_options
from rover_planner.mavlink.signing import sysid_list as _sysids
from rover_planner.planning.settings import ALGORITHMS
from rover_planner.telemetry.live_view import DEFAULT_HOST, DEFAULT_PORT, live_address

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


def _bounded(lo: float, hi: float, expected: str) -> Callable[[str], float]:
    """An argument type: a finite number from `lo` to `hi`, else one line saying what was `expected`."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not (math.isfinite(value) and lo <= value <= hi):
            raise argparse.ArgumentTypeError(f"expected {expected}, not {text!r}")
        return value

    return parse


_positive_mb = _bounded(1.0, math.inf, "a size in MB of at least 1")
_speedup = _bounded(0.1, 1000.0, "a speed-up from 0.1 to 1000")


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
    run.add_argument("--connect", help="vehicle connection (a fleet mission: one per rover in the order of its "
                                       "vehicles:, comma-separated); without it the bundled simulator is started")
    run.add_argument("--speedup", type=_speedup, metavar="N",
                     help="run the started simulator free, N times real time (default: lock-stepped, as fast as "
                          "the CPU allows, the same drive on any machine)")
    run.add_argument("--lockstep", action="store_true",
                     help="with --connect: the vehicle is a rover-sitl started with --lockstep; grant it its time")
    run.add_argument("--algorithm", choices=ALGORITHMS, help="override planner.algorithm")
    run.add_argument("--connectivity", type=int, choices=(4, 8), help="override planner.connectivity")
    run.add_argument("--known", choices=("map", "none", "world"), default="map",
                     help="what the planner knows at the start: the mission's map (default), nothing (the paper's "
                          "unknown environment), or the true world")
    run.add_argument("--timeout", type=float, default=600.0, help="give up after this many wall seconds")
    _link_options(run)
    _live_option(run)

    serve = sub.add_parser("serve", help="route MAVLink between a vehicle (or a fleet) and ground stations, planning "
                           "their go-tos")
    serve.add_argument("--mission", required=True, help="mission YAML: the map to plan on, the vehicle's settings "
                       "(a fleet mission: its rovers, each go-to planned around the others)")
    serve.add_argument("--vehicle", required=True, action="append",
                       help="the vehicle's connection (pymavlink string); for a fleet mission one per rover, in the "
                       "mission's order (comma-separated, or --vehicle again)")
    serve.add_argument("--gcs", action="append", required=True,
                       help="a ground station's connection, e.g. udpout:127.0.0.1:14550 for QGroundControl; repeat")
    serve.add_argument("--known", choices=("map", "none", "world"), default="map", help="what the planner knows")
    serve.add_argument("--sign-gcs", action="store_true",
                       help="with a signing key: sign the GCS links too, and drop unsigned frames from them")
    serve.add_argument("--allow-gcs", type=_sysids, metavar="ID[,ID...]",
                       help="only ground stations with these sysids may command the vehicle through us")
    _link_options(serve)
    _live_option(serve)

    replay = sub.add_parser("replay", help="analyse recorded MCAP logs; plot, export or re-broadcast one")
    replay.add_argument("logs", nargs="+", metavar="LOG.mcap", help="one log (summary) or several (comparison)")
    replay.add_argument("--json", action="store_true", help="print JSON (an object, or a list for several logs)")
    replay.add_argument("--png", metavar="FILE", help="draw the map, routes, track, obstacles, speed and heading")
    replay.add_argument("--udp", metavar="URL", help="re-send the vehicle's frames to a ground station, "
                                                     "e.g. udpout:127.0.0.1:14550")
    replay.add_argument("--rate", choices=("1", "10", "max"), default="1",
                        help="with --udp or --live: pace (default 1x)")
    replay.add_argument("--tlog", metavar="OUT.tlog", help="export the vehicle link as a MAVLink telemetry log")
    _live_option(replay, "stream the log's topics to Foxglove at --rate")

    cmp = sub.add_parser("compare", help="plan and drive missions with each algorithm; tabulate what turns cost")
    cmp.add_argument("missions", nargs="+", metavar="MISSION", help="mission YAML files")
    cmp.add_argument("--algorithms", type=_algorithms, default=["astar", "amended", "paper"],
                     help="comma-separated, from astar, amended, paper (default: all three)")
    cmp.add_argument("--known", choices=("none", "full", "map"), default="none",
                     help="what the planner knows at the start: nothing (default; the paper's unknown "
                          "environment, obstacles found by the lidar), the true world, or the mission's map")
    cmp.add_argument("--speedup", type=_speedup, metavar="N",
                     help="run the simulator free, N times real time (default: lock-stepped)")
    cmp.add_argument("--repeats", type=int, default=5, help="plans timed per row; the median is shown (default 5)")
    cmp.add_argument("--md", metavar="FILE", help="also write the table as Markdown")
    cmp.add_argument("--png", metavar="FILE", help="a grouped bar chart of travel time and turns")
    cmp.add_argument("--json", action="store_true", help="print JSON instead of the table")
    cmp.add_argument("--logs", metavar="DIR", help="keep each drive's MCAP log in this folder")
    _live_option(cmp)

    lay = sub.add_parser("layout", help="write the Foxglove layout for the logs and the live view (Import from file)")
    lay.add_argument("--out", required=True, metavar="FILE.json", help="the layout file to write")

    imp = sub.add_parser("import-tlog", help="convert a MAVLink telemetry log (.tlog) to an MCAP log")
    imp.add_argument("tlog", help="MAVProxy / QGroundControl .tlog file")
    imp.add_argument("out", metavar="OUT.mcap", help="the MCAP log to write")
    _sweep_parsers(sub)
    _logs_parsers(sub)
    return parser


def _sql_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--format", choices=("table", "csv", "json"), default="table",
                   help="how --sql prints its result (default: an aligned table)")


def _sweep_parsers(sub: Any) -> None:
    sw = sub.add_parser("sweep", help="run a sweep spec's cases on local processes or Ray; rows to Parquet "
                                      "(`sweep report RESULTS` tabulates them)",
                        epilog="then: rover-planner sweep report RESULTS [--sql QUERY] (docs/sweep.md)")
    sw.add_argument("spec", metavar="SPEC.yaml", help="the sweep spec (docs/sweep.md)")
    sw.add_argument("--out", required=True, metavar="RESULTS", help="the results folder (resumed if it exists)")
    sw.add_argument("--workers", type=int, metavar="N", help="local worker processes (default: the CPU count)")
    sw.add_argument("--ray", nargs="?", const="local", metavar="ADDRESS",
                    help="run the cases as Ray tasks: on the cluster at ADDRESS (auto: the running one), or "
                         "without ADDRESS on a Ray instance started here (needs the cluster extra)")
    sw.add_argument("--logs", action="store_true", help="keep each drive's MCAP log in RESULTS/logs")
    sw.add_argument("--retry-failed", action="store_true", help="run again the cases whose row has an error")
    rep = sub.add_parser("sweep-report", prog="rover-planner sweep report",
                         help="`sweep report RESULTS`: per-axis tables and a PNG, or --sql over the rows")
    rep.add_argument("results", metavar="RESULTS", help="a sweep's results folder")
    rep.add_argument("--baseline", default="astar", help="the algorithm ratios are taken against (default astar)")
    rep.add_argument("--png", metavar="FILE", help="the plot (default: RESULTS/report.png)")
    rep.add_argument("--md", metavar="FILE", help="also write the tables as Markdown")
    rep.add_argument("--sql", metavar="QUERY", help="run this DuckDB query instead; the rows are the table `cases`")
    _sql_options(rep)


def _logs_parsers(sub: Any) -> None:
    logs = sub.add_parser("logs", help="many MCAP logs as one Parquet table: `logs index`, `logs query`")
    verbs = logs.add_subparsers(dest="logs_command", required=True, parser_class=OneLineParser)
    idx = verbs.add_parser("index", help="one row per MCAP log under LOGDIR: replay --json's figures, mission, "
                                         "vehicle, time")
    idx.add_argument("logdir", metavar="LOGDIR", help="a folder searched for *.mcap (subfolders too)")
    idx.add_argument("--out", required=True, metavar="FILE.parquet", help="the index to write")
    idx.add_argument("--workers", type=int, metavar="N", help="logs read in parallel (default: the CPU count)")
    q = verbs.add_parser("query", help="run a DuckDB query over a logs index; the rows are the table `logs`")
    q.add_argument("index", metavar="FILE.parquet", help="written by `logs index`")
    q.add_argument("--sql", required=True, metavar="QUERY", help="e.g. \"SELECT log FROM logs WHERE "
                                                                 "min_clearance_m < 0.1\"")
    _sql_options(q)


def _link_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--gcs-sysid", type=int, default=255, choices=range(1, 256), metavar="1-255",
                   help="our MAVLink system id as a ground station (default 255)")
    p.add_argument("--wait", type=float, default=10.0,
                   help="seconds to wait for the vehicle's heartbeat (default 10; a started simulator: at least "
                        "60 while it runs)")
    p.add_argument("--ready-timeout", type=float, default=60.0, metavar="S",
                   help="seconds to wait for the vehicle to finish booting and find its position (default 60)")
    p.add_argument("--arm-timeout", type=float, default=60.0, metavar="S",
                   help="seconds to keep retrying arming while its checks say sensors are settling (default 60)")
    log = p.add_mutually_exclusive_group()
    log.add_argument("--log", metavar="FILE.mcap",
                     help="record the links and the planner's topics to this MCAP file "
                          "(default: logs/<command>-<time>.mcap)")
    log.add_argument("--no-log", action="store_true", help="record nothing")
    p.add_argument("--log-max-mb", type=_positive_mb, metavar="MB",
                   help="cut the log into parts of about this size: FILE.mcap, FILE.2.mcap, ... (default 1024)")
    signing_options(p)


def _live_option(p: argparse.ArgumentParser, what: str = "stream the run's topics to Foxglove as they are recorded"
                 ) -> None:
    p.add_argument("--live", type=live_address, nargs="?", const=(DEFAULT_HOST, DEFAULT_PORT), metavar="[HOST:]PORT",
                   help=f"{what}: a Foxglove WebSocket server (default {DEFAULT_HOST}:{DEFAULT_PORT}; port 0: a "
                        "free one, printed at the start; needs the live extra)")


def _interrupt(*_: object) -> None:
    raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Run `rover-planner` with `argv` (default: sys.argv); returns the exit code."""
    parser = build_parser()
    given = list(sys.argv[1:] if argv is None else argv)
    if given[:2] == ["sweep", "report"]:  # `sweep SPEC` and `sweep report RESULTS` share the word
        given = ["sweep-report", *given[2:]]
    args = parser.parse_args(given)
    args.argv = ["rover-planner", *(sys.argv[1:] if argv is None else argv)]
    if getattr(args, "compare", False) and not args.png:
        parser.error("--compare draws on the --png image; give --png FILE too")
    if args.command == "replay" and len(args.logs) > 1 and (args.png or args.udp or args.tlog or args.live):
        parser.error("--png, --udp, --tlog and --live take a single log")
    if args.command == "replay" and args.rate != "1" and not (args.udp or args.live):
        parser.error("--rate paces --udp or --live; give one of them too")
    if args.command == "replay" and args.udp and args.live:
        parser.error("--udp and --live each play the log back; give one of them")
    if getattr(args, "live", None) and getattr(args, "no_log", False):
        parser.error("--live streams what the log records; it cannot go with --no-log")
    if args.command == "run" and args.connect and args.speedup is not None:
        parser.error("--speedup sets the simulator run starts; a vehicle named by --connect keeps its own clock")
    if args.command == "run" and args.lockstep and not args.connect:
        parser.error("--lockstep is for a vehicle named by --connect (the simulator run starts is lock-stepped)")
    if args.command in ("run", "upload", "compare", "sweep"):
        # `timeout`, systemd and docker stop send SIGTERM: stop as on Ctrl-C (HOLD, logs closed, summary written).
        signal.signal(signal.SIGTERM, _interrupt)
    try:
        return {"plan": cmd_plan, "upload": cmd_upload, "run": cmd_run, "serve": cmd_serve, "replay": cmd_replay,
                "import-tlog": cmd_import_tlog, "compare": cmd_compare, "layout": cmd_layout, "sweep": cmd_sweep,
                "sweep-report": cmd_sweep_report,
                "logs": {"index": cmd_logs_index, "query": cmd_logs_query}.get(getattr(args, "logs_command", ""))
                }[args.command](args)
    except RoverPlannerError as e:
        print(f"rover-planner: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        print("rover-planner: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 0
