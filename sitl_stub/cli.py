"""The `rover-sitl` command: a simulated ArduPilot Rover on a MAVLink UDP link.

Example:
    >>> main(["--mission", "no-such-mission.yaml"])
    2
"""

from __future__ import annotations

import argparse
import signal
import sys
from collections.abc import Sequence

from rover_planner.common.cli_parser import OneLineParser
from rover_planner.common.errors import LogFileError, RoverPlannerError
from rover_planner.mavlink.signing import resolve_key, signing_options, sysid_list
from rover_planner.mission.schema import load_mission
from rover_planner.telemetry.recorder import DEFAULT_MAX_BYTES, Recorder
from rover_planner.telemetry.run_log import RunLog
from sitl_stub.link import Impairment, Link, parse_url
from sitl_stub.sim import Simulator, run_vehicles


def _probability(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a probability, not {text!r}") from None
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1, not {text}")
    return value


def _number(lo: float, hi: float, lo_open: bool = False):
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected a number, not {text!r}") from None
        if not (lo < value if lo_open else lo <= value) or not value <= hi:
            raise argparse.ArgumentTypeError(f"must be between {lo:g} and {hi:g}, not {text}")
        return value

    return parse


def _url(text: str) -> str:
    try:
        parse_url(text)
    except ValueError as e:
        raise argparse.ArgumentTypeError(str(e)) from None
    return text


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="rover-sitl", description="A simulated ArduPilot Rover speaking MAVLink over UDP.")
    p.add_argument("--mission", required=True, help="mission YAML: its world, start pose and vehicle settings")
    p.add_argument("--connect", type=_url, default="udpout:127.0.0.1:14550",
                   help="udpin:HOST:PORT (listen) or udpout:HOST:PORT (send to, as ArduPilot SITL does); "
                        "default udpout:127.0.0.1:14550. A fleet mission's rovers take PORT, PORT+1, .. in the "
                        "order of its vehicles: (udpin port 0: a free port each)")
    p.add_argument("--sysid", type=_number(1, 255), metavar="1-255",
                   help="the vehicle's MAVLink system id (default 1; a fleet mission's rovers have theirs)")
    clock = p.add_mutually_exclusive_group()
    clock.add_argument("--speedup", type=_number(0.1, 1000.0), default=1.0,
                       help="simulated seconds per wall second (0.1-1000), free-running: the default, for any GCS")
    clock.add_argument("--lockstep", action="store_true",
                       help="advance only as far as the ground station grants (rover-planner's own drives; "
                            "see docs/sitl.md), as fast as both can go")
    p.add_argument("--seed", type=int, default=0, help="seed of the link impairments")
    p.add_argument("--loss", type=_probability, default=0.0, help="probability a packet is dropped")
    p.add_argument("--duplicate", type=_probability, default=0.0, help="probability a packet is sent twice")
    p.add_argument("--reorder", type=_probability, default=0.0, help="probability a packet swaps with the next")
    p.add_argument("--latency", type=_number(0.0, 10_000.0), default=0.0, metavar="MS",
                   help="delay of every packet, ms (0-10000)")
    p.add_argument("--duration", type=_number(0.0, 1e9, lo_open=True), help="stop after this many simulated seconds")
    p.add_argument("--boot-s", type=_number(0.0, 3600.0), default=2.0, metavar="S",
                   help="simulated seconds in INITIALISING before HOLD (default 2; 0: none)")
    p.add_argument("--ready-s", type=_number(0.0, 3600.0), default=5.0, metavar="S",
                   help="simulated seconds until GPS fix, EKF origin and home; arming waits (default 5; 0: none)")
    p.add_argument("--frame", choices=("skid", "ackermann"),
                   help="skid: pivots on the spot; ackermann: steers, turns no tighter than TURN_RADIUS (default: "
                        "the mission's vehicle.steering, TURN_RADIUS its turn_radius_m)")
    p.add_argument("--report-collisions", action="store_true",
                   help="on a collision send STATUSTEXT 'collision at x,y' and HOLD (default: silent, as a real "
                        "autopilot knows nothing of it)")
    p.add_argument("--log", metavar="FILE.mcap", help="record every frame sent and received to this MCAP file")
    signing_options(p)
    p.add_argument("--gcs-sysid", type=sysid_list, metavar="ID[,ID...]",
                   help="only these systems may command the vehicle (others are heard, and ignored)")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        mission = load_mission(args.mission)
    except RoverPlannerError as e:
        print(f"rover-sitl: error: {e}", file=sys.stderr)
        return e.exit_code
    impairment = Impairment(args.loss, args.duplicate, args.reorder, args.latency)
    recorder = None
    try:
        key = resolve_key(args.signing_key, args.signing_passphrase, args.signing_key_file)
        if args.log:
            if not args.log.lower().endswith(".mcap"):
                raise LogFileError(args.log, "--log", "", "must name a .mcap file")
            recorder = Recorder(args.log, warn=lambda text: print(f"rover-sitl: warning: {text}", file=sys.stderr),
                                max_bytes=DEFAULT_MAX_BYTES)
            RunLog(recorder, mission).session("rover-sitl", ["rover-sitl", *(sys.argv[1:] if argv is None else argv)])
    except RoverPlannerError as e:
        print(f"rover-sitl: error: {e}", file=sys.stderr)
        return e.exit_code
    rovers = range(len(mission.fleet)) if mission.fleet else range(1)
    if mission.fleet and args.sysid is not None:
        print("rover-sitl: error: --sysid: a fleet mission gives each rover its own (vehicles[i].sysid)",
              file=sys.stderr)
        return 2
    kind, host, port = parse_url(args.connect)
    links: list[Link] = []
    try:
        for i in rovers:
            sysid = mission.fleet[i].sysid if mission.fleet else int(args.sysid or 1)
            url = f"{kind}:{host}:{port + i if port else 0}"
            if port + i > 65535:
                raise OSError(f"port {port + i} (rover {i + 1}) is out of range")
            links.append(Link(url, sysid, 1, impairment, args.seed + 1000 * i, recorder, key,
                              name=f"udp{sysid}" if mission.fleet else "udp"))
    except OSError as e:
        print(f"rover-sitl: error: --connect {args.connect}: {getattr(e, 'strerror', None) or e}", file=sys.stderr)
        for link in links:
            link.close()
        if recorder is not None:
            recorder.close()
        return 2
    sims = [Simulator(mission.rover(i), link, sysid=link.mav.srcSystem, speedup=args.speedup,
                      gcs_sysids=args.gcs_sysid, lockstep=args.lockstep, boot_s=args.boot_s, ready_s=args.ready_s,
                      frame=args.frame, report_collisions=args.report_collisions)
            for i, link in zip(rovers, links, strict=True)]
    for sim in sims:
        sim.others = [o for o in sims if o is not sim]
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: sims[0].stop())
    g = mission.world
    for sim in sims:
        print(f"rover-sitl: vehicle {sim.sysid} on {sim.link.url} (bound {sim.link.address[0]}:"
              f"{sim.link.address[1]}), world {g.width}x{g.height} cells of {g.resolution} m, "
              f"{'lock-step' if args.lockstep else f'speedup {args.speedup:g}x'}", flush=True)
    try:
        run_vehicles(sims, args.duration)
    finally:
        for link in links:
            link.close()
        if recorder is not None:
            recorder.close()
    for sim in sims:
        stats = sim.link.stats
        rovers_hit = f" ({sim.rover_collisions} with other rovers)" if mission.fleet else ""
        print(f"rover-sitl: vehicle {sim.sysid} stopped at {sim.t:.1f} s simulated: {sim.vehicle.distance:.1f} m "
              f"driven, {sim.collisions + sim.rover_collisions} collisions{rovers_hit}, {stats.received} messages "
              f"in, {stats.sent} out, {stats.bad} bad, {stats.flooded} over a peer's rate limit", flush=True)
    return 0
