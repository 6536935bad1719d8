"""The commands that drive a vehicle: `upload` (a route to a vehicle, verified), `run` (the main job),
`serve` (beside a ground station) and `compare` (each algorithm driven in the simulator).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from rover_planner.cli.plan import check_output, prepare_core
from rover_planner.common.errors import InputError, LogFileError
from rover_planner.common.text_table import text_table
from rover_planner.mavlink.signing import resolve_key
from rover_planner.mission.schema import Mission, load_mission

if TYPE_CHECKING:
    from rover_planner.mission.geo import GeoPoint
    from rover_planner.operations.fleet_drive import FleetSummary
    from rover_planner.operations.mission_runner import RunSummary
    from rover_planner.telemetry.live_view import LiveView
    from rover_planner.telemetry.recorder import Recorder


def load_one_rover(path: str) -> Mission:
    """A mission the vehicle commands drive: one rover (a fleet mission is refused in one line)."""
    from rover_planner.operations.drive import one_rover

    return one_rover(load_mission(path))


def _route_for_upload(path: str) -> tuple[GeoPoint, list[GeoPoint], str, Mission | None, list[bool] | None]:
    """Home and route from a mission (planned now) or a waypoint file, what it was, the mission, and which legs
    back up (None: none)."""
    from rover_planner.mission.geo import GeoPoint
    from rover_planner.mission.reversing import backing_phrase
    from rover_planner.mission.waypoint_files import read_waypoint_file

    if _is_mission(path):
        from rover_planner.mission.plan import home_point, plan_mission

        mission = load_one_rover(path)
        prepare_core()
        plan = plan_mission(mission)
        route = [GeoPoint(w.lat, w.lon, 0.0) for w in plan.waypoints[1:]]
        what = ", ".join(filter(None, [f"planned {plan.algorithm}: {plan.metrics.length_m:.1f} m",
                                       backing_phrase(plan.backing)]))
        return home_point(mission), route, what, mission, plan.gears
    wp = read_waypoint_file(path)
    what = ", ".join(filter(None, [f"read {len(wp.waypoints)} waypoints", backing_phrase(wp.backing)]))
    return wp.home, wp.waypoints, what, None, wp.backing


def _transfer_progress(done: int, total: int) -> None:
    """Progress of a long transfer on a terminal: one line, rewritten."""
    if total >= 50 and sys.stderr.isatty() and (done % 25 == 0 or done == total):
        print(f"\r  {done}/{total} items", end="\n" if done == total else "", file=sys.stderr, flush=True)


def _signing_key(args: argparse.Namespace) -> bytes | None:
    return resolve_key(args.signing_key, args.signing_passphrase, args.signing_key_file)


def _open_live(args: argparse.Namespace) -> LiveView | None:
    """The live view of `--live` (None without it), announced on stderr."""
    if getattr(args, "live", None) is None:
        return None
    from rover_planner.telemetry.live_view import LiveView

    view = LiveView(*args.live)
    print(f"rover-planner: live view on {view.url} (Foxglove: Open connection, Foxglove WebSocket)", file=sys.stderr,
          flush=True)
    return view


def _close_live(view: LiveView | None) -> None:
    if view is not None:
        view.close()
        print(f"rover-planner: {view.summary()}", file=sys.stderr, flush=True)


def _open_recorder(args: argparse.Namespace, command: str) -> Recorder | None:
    """The MCAP log of this command (before any link is opened, so a bad path stops nothing midway), with the
    live view of `--live` beside it."""
    from rover_planner.telemetry.recorder import DEFAULT_MAX_BYTES, Recorder, default_log_path

    if args.no_log:
        return None
    path = Path(args.log) if args.log else default_log_path(command)
    if path.suffix.lower() != ".mcap":
        raise LogFileError(str(path), "--log", "", "must name a .mcap file")
    max_bytes = int(args.log_max_mb * 2**20) if args.log_max_mb else DEFAULT_MAX_BYTES
    live = _open_live(args)
    try:
        return Recorder(path, exclusive=not args.log, max_bytes=max_bytes, live=live)
    except LogFileError:
        _close_live(live)
        raise


def _close_recorder(rec: Recorder | None) -> None:
    if rec is not None:
        if rec.live is not None:  # drained first, so the log's metadata holds what the viewers missed
            _close_live(rec.live)
            rec.metadata("live_view", {"url": rec.live.url, "streamed": rec.live.forwarded,
                                       "thinned": rec.live.thinned, "dropped": rec.live.dropped})
        rec.close()
        if rec.failed:
            print(f"rover-planner: log {rec.path} holds what was recorded before: {rec.failed}", file=sys.stderr,
                  flush=True)
        else:
            print(f"rover-planner: log {rec.path} ({rec.messages} messages)", file=sys.stderr, flush=True)


def cmd_upload(args: argparse.Namespace) -> int:
    from rover_planner.mavlink.mission_protocol import MissionClient, mission_items
    from rover_planner.mavlink.vehicle_commands import ROVER_MODES, mission_start
    from rover_planner.mavlink.vehicle_status import arm_when_ready, wait_ready
    from rover_planner.operations.drive import vehicle_link
    from rover_planner.planning.travel_time import CUSP_HOLD_S
    from rover_planner.telemetry.run_log import RunLog

    home, route, what, mission, backing = _route_for_upload(args.route)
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
            wait_ready(conn, vehicle, args.ready_timeout, show=print)
            items = mission_items(home, route, vehicle.ardupilot, backing, CUSP_HOLD_S)
            client = MissionClient(conn, vehicle.sysid, vehicle.compid, progress=_transfer_progress)
            report = client.upload(items, patience_s=args.ready_timeout)
            client.verify(items)
            text = (f"{what}; uploaded {report.items} items ({report.bytes} bytes, {report.retries} retries) to "
                    f"vehicle {vehicle.sysid} in {report.seconds:.2f} s, verified")
            if log is not None:
                log.event("upload", "info", text, items=report.items, retries=report.retries,
                          seconds=report.seconds, bytes=report.bytes)
            print(text)
            if args.start:
                client.start_over(leave_auto=conn.status_watch.of(vehicle.sysid).mode == ROVER_MODES["AUTO"])
                arm_when_ready(conn, vehicle, args.arm_timeout, show=print)
                mission_start(conn, vehicle)
                print("armed, mission started from item 1 (AUTO)")
        finally:
            conn.close()
    finally:
        _close_recorder(rec)
    return 0


def _is_mission(path: str) -> bool:
    return Path(path).suffix.lower() in (".yaml", ".yml")


def cmd_run(args: argparse.Namespace) -> int:
    from rover_planner.operations.drive import DriveOptions, drive
    from rover_planner.operations.fleet_drive import drive_fleet
    from rover_planner.telemetry.run_log import RunLog

    mission = load_mission(args.mission)
    links = len(args.connect.split(",")) if args.connect else 0
    if mission.fleet and args.connect and links != len(mission.fleet):
        raise InputError(args.mission, "vehicles", f"{len(mission.fleet)} rovers",
                         f"--connect names {links} link(s): give one per rover, in this order, comma-separated")
    prepare_core()
    settings = replace(mission.planner, algorithm=args.algorithm or mission.planner.algorithm,
                       connectivity=args.connectivity or mission.planner.connectivity)
    rec = _open_recorder(args, "run")
    log = RunLog(rec, mission)
    log.session("run", args.argv)
    options = DriveOptions(connect_url=args.connect, speedup=args.speedup, lockstep=args.lockstep,
                           gcs_sysid=args.gcs_sysid, wait_s=args.wait, timeout_s=args.timeout,
                           ready_timeout_s=args.ready_timeout, arm_timeout_s=args.arm_timeout,
                           signing_key=_signing_key(args))
    try:
        # A fleet mission: every rover driven together (operations/fleet_drive.py).
        s = (drive_fleet if mission.fleet else drive)(mission, Path(args.mission), settings, args.known, log, options)
    except KeyboardInterrupt:
        print("\nrover-planner: interrupted", file=sys.stderr)
        return 130
    finally:
        _close_recorder(rec)
    if mission.fleet:
        _print_fleet(s)  # type: ignore[arg-type]
        return 0
    predicted = f" (predicted {s.predicted_travel_s:.1f} s)" if s.predicted_travel_s is not None else ""
    print(f"goal reached: {s.travel_s:.1f} s travel{predicted}, {s.distance_m:.1f} m, {s.turns} turns, "
          f"{s.replans} replans, {s.collisions} collisions, {_violations(s)}, planning {s.planning_ms:.0f} ms, "
          f"{s.uploads} uploads; "
          f"{s.clock} clock, {s.realtime_factor:.0f}x real time")
    return 0


def _print_fleet(s: FleetSummary) -> None:
    """A fleet's run: a row per rover and the fleet's, then its makespan, sums and rover-rover clearance."""
    rows = [[name, f"{r.travel_s:.1f}", f"{w:.1f}", f"{r.distance_m:.1f}", str(r.turns), str(r.replans),
             str(r.collisions), str(r.clearance_violations), str(r.uploads)]
            for name, r, w in zip(s.names, s.rovers, s.waits_s, strict=True)]
    rows.append(["fleet", f"{s.sum_s:.1f}", f"{sum(s.waits_s):.1f}", f"{sum(r.distance_m for r in s.rovers):.1f}",
                 str(sum(r.turns for r in s.rovers)), str(s.fleet_replans), str(sum(r.collisions for r in s.rovers)),
                 str(sum(r.clearance_violations for r in s.rovers)), str(sum(r.uploads for r in s.rovers))])
    print("\n".join(text_table(["rover", "travel s", "waits s", "distance m", "turns", "replans", "collisions",
                                "clearance violations", "uploads"], rows)))
    closest = f" (closest {s.min_rover_gap_m:.2f} m apart)" if s.min_rover_gap_m is not None else ""
    print(f"fleet done: {len(s.names)} rovers, makespan {s.makespan_s:.1f} s, sum of travel {s.sum_s:.1f} s (planned "
          f"{s.planned_sum_s:.1f} s, lower bound {s.lower_bound_s:.1f} s), {s.rover_violations} rover-rover "
          f"violations{closest}, fleet planning {s.planning_ms:.0f} ms; {s.wall_s:.1f} s wall")


def _violations(s: RunSummary) -> str:
    least = f" (closest {s.min_clearance_m:.2f} m)" if s.min_clearance_m is not None else ""
    return f"{s.clearance_violations} clearance violations{least}"


def cmd_serve(args: argparse.Namespace) -> int:
    from rover_planner.operations.fleet_service import FleetService
    from rover_planner.operations.service import PlannerService
    from rover_planner.telemetry.run_log import RunLog

    mission = load_mission(args.mission)
    links = [url.strip() for given in args.vehicle for url in given.split(",") if url.strip()]
    if not mission.fleet and len(links) != 1:
        raise InputError("serve", "--vehicle", ",".join(links), "a mission of one rover is served over one link")
    if mission.fleet and len(links) != len(mission.fleet):
        raise InputError(args.mission, "vehicles", f"{len(mission.fleet)} rovers",
                         f"--vehicle names {len(links)} connection(s): give one per rover, in the mission's order")
    prepare_core()
    rec = _open_recorder(args, "serve")
    log = RunLog(rec, mission)
    log.session("serve", args.argv)
    try:
        key = _signing_key(args)
        if args.sign_gcs and key is None:
            raise InputError("serve", "--sign-gcs", "", "needs a signing key (--signing-key, ...)")
        options: dict[str, Any] = dict(known=args.known, sysid=args.gcs_sysid, wait_s=args.wait, log=log,
                                       signing_key=key, sign_gcs=args.sign_gcs, allowed_gcs=args.allow_gcs,
                                       ready_timeout_s=args.ready_timeout, arm_timeout_s=args.arm_timeout)
        service: FleetService | PlannerService
        if mission.fleet:
            service = FleetService(mission, links, args.gcs, **options)
            who = f"the fleet's {len(links)} vehicles ({', '.join(f'{v.name} {v.sysid}' for v in mission.fleet)})"
            what = "go-tos to each are planned around the others"
        else:
            service = PlannerService(mission, links[0], args.gcs, **options)
            who, what = f"vehicle {service.vehicle.sysid} ({links[0]})", "go-to commands are planned"
        signal.signal(signal.SIGTERM, lambda *_: service.stop())
        print(f"rover-planner: serving {who} to {', '.join(args.gcs)}; {what}", flush=True)
        try:
            service.run()
        except KeyboardInterrupt:
            pass
        finally:
            service.close()
        error = service.error() if isinstance(service, FleetService) else None
        if error is not None:
            log.event("error", "error", str(error))
            raise error
    finally:
        _close_recorder(rec)
    return 0


def cmd_compare(args: argparse.Namespace) -> int:
    from rover_planner.operations.compare import compare
    from rover_planner.operations.compare_report import compare_json, render_compare_png, table
    from rover_planner.operations.drive import DriveOptions

    check_output("--md", args.md)
    check_output("--png", args.png, ".png")
    if args.repeats < 1:
        raise InputError("compare", "--repeats", args.repeats, "must be at least 1")
    for m in args.missions:
        load_one_rover(m)  # every mission checked before the first drive
    prepare_core()
    live = _open_live(args)
    try:
        rows = compare([Path(m) for m in args.missions], args.algorithms, args.known,
                       DriveOptions(speedup=args.speedup), args.repeats, Path(args.logs) if args.logs else None,
                       progress=lambda text: print(f"rover-planner: {text}...", file=sys.stderr, flush=True),
                       live=live)
    finally:
        _close_live(live)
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
