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
from sitl_stub.sim import Simulator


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
                        "default udpout:127.0.0.1:14550")
    p.add_argument("--sysid", type=_number(1, 255), default=1, metavar="1-255")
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
    p.add_argument("--frame", choices=("skid", "ackermann"), default="skid",
                   help="skid: pivots on the spot (default); ackermann: steers, turns no tighter than TURN_RADIUS")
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
    try:
        link = Link(args.connect, int(args.sysid), 1, impairment, args.seed, recorder, key)
    except OSError as e:
        print(f"rover-sitl: error: --connect {args.connect}: {e.strerror or e}", file=sys.stderr)
        if recorder is not None:
            recorder.close()
        return 2
    sim = Simulator(mission, link, sysid=int(args.sysid), speedup=args.speedup, gcs_sysids=args.gcs_sysid,
                    lockstep=args.lockstep, boot_s=args.boot_s, ready_s=args.ready_s, frame=args.frame,
                    report_collisions=args.report_collisions)
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: sim.stop())
    g = mission.world
    print(f"rover-sitl: vehicle {args.sysid} on {args.connect} (bound {link.address[0]}:{link.address[1]}), "
          f"world {g.width}x{g.height} cells of {g.resolution} m, "
          f"{'lock-step' if args.lockstep else f'speedup {args.speedup:g}x'}", flush=True)
    try:
        sim.run(args.duration)
    finally:
        link.close()
        if recorder is not None:
            recorder.close()
    v = sim.vehicle
    print(f"rover-sitl: stopped at {sim.t:.1f} s simulated: {v.distance:.1f} m driven, {sim.collisions} collisions, "
          f"{link.stats.received} messages in, {link.stats.sent} out, {link.stats.bad} bad, "
          f"{link.stats.flooded} over a peer's rate limit", flush=True)
    return 0
