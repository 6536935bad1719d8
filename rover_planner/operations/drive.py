"""One mission driven end to end over MAVLink: the bundled simulator started when no vehicle is named,
the link recorded, the run followed to its last goal, and everything closed again; `run` and `compare`
both drive this way.

On an error or Ctrl-C the rover is told to HOLD, the error goes into the log, and it is raised again
(a simulator that died is reported as such, with its last words).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import InputError, LinkLostError, RoverPlannerError
from rover_planner.mavlink.lockstep import LockStep
from rover_planner.mavlink.signing import sign_connection
from rover_planner.mavlink.vehicle_commands import connect, request_message, wait_vehicle
from rover_planner.mavlink.vehicle_status import status_watch
from rover_planner.mission.schema import Mission
from rover_planner.operations.mission_runner import MissionRun, RunSummary, known_grid
from rover_planner.operations.sitl_process import SitlProcess
from rover_planner.planning.settings import PlannerSettings
from rover_planner.telemetry.recorder import Recorder
from rover_planner.telemetry.run_log import RunLog

# The first heartbeat of a simulator we started, which is ours and alive: a Python process importing numpy
# and pymavlink and loading its compiled kernels took over 10 s on 2 busy cores (a sweep's 4 cases at once,
# or `nice` under 2 busy loops). It is waited for while it runs; if it exits, at once. Lock-stepped, how long
# it took changes nothing of the drive.
STARTED_SIMULATOR_WAIT_S = 60.0


@dataclass(frozen=True)
class DriveOptions:
    """How to reach the vehicle and how long to wait for it."""

    connect_url: str | None = None  # None: start the bundled simulator
    speedup: float | None = None  # the started simulator's free-running speed-up; None: lock-stepped
    lockstep: bool = False  # with connect_url: the vehicle is a simulator started with --lockstep
    gcs_sysid: int = 255
    wait_s: float = 10.0  # for the vehicle's first heartbeat (a started simulator: at least 60 s while it runs)
    timeout_s: float = 600.0
    ready_timeout_s: float = 60.0  # for the vehicle to boot and find its position
    arm_timeout_s: float = 60.0  # for its arming checks to pass
    signing_key: bytes | None = None  # sign the link (and the simulator started, with the same key)
    sitl_args: tuple[str, ...] = ()  # more arguments for the started simulator (link impairments: --loss, --seed)


def one_rover(mission: Mission) -> Mission:
    """`mission`, if it has one rover: a fleet mission (`vehicles:`) is refused (InputError, exit 2) where a
    command has no fleet's part yet."""
    if mission.fleet:
        raise InputError(mission.source, "vehicles", f"{len(mission.fleet)} rovers",
                         "a fleet mission is planned, driven and served (rover-planner plan, run, serve), not "
                         "yet uploaded or compared")
    return mission


def vehicle_link(url: str, gcs_sysid: int, wait_s: float, rec: Recorder | None,
                 signing_key: bytes | None = None, lockstep: bool = False,
                 alive: Callable[[], bool] = lambda: True, name: str = "vehicle",
                 compid: int = mavlink.MAV_COMP_ID_MISSIONPLANNER, option: str = "--connect") -> tuple[Any, Any]:
    """Connect, record the link, find the vehicle, and ask it for its AUTOPILOT_VERSION (for the log; asked
    with or without one, so that recording does not change what goes over the link). `lockstep`: grant the
    (simulated) vehicle its time whenever we wait for it (mavlink/lockstep.py); `alive`: whether the vehicle
    can still answer (a simulator we started has not exited); `name`: the link's in the recording; `compid`:
    ours on the link; `option`: what errors name the URL by."""
    conn = connect(url, gcs_sysid, compid, option)
    if signing_key is not None:
        sign_connection(conn, signing_key)
    if lockstep:
        LockStep(conn)
    if rec is not None:
        rec.attach(conn, name, url)  # after the LockStep: each grant goes out before the recording is written
    status_watch(conn)  # before the first HEARTBEAT: what the vehicle says of itself, from its first word
    try:
        vehicle = wait_vehicle(conn, wait_s, alive)
    except RoverPlannerError:
        conn.close()
        raise
    request_message(conn, vehicle, mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    return conn, vehicle


def drive(mission: Mission, mission_path: Path, settings: PlannerSettings, known: str, log: RunLog,
          options: DriveOptions = DriveOptions(), show: Callable[[str], None] | None = None) -> RunSummary:
    """Plan, upload, arm, AUTO and follow `mission` to its last goal, replanning on what the rover sees."""
    one_rover(mission)
    sitl = None if options.connect_url else SitlProcess(mission_path, options.speedup, list(options.sitl_args),
                                                        signing_key=options.signing_key)
    url = options.connect_url or sitl.url  # type: ignore[union-attr]
    stepped = options.lockstep if options.connect_url else options.speedup is None
    conn = None
    run = None
    try:
        alive = (lambda: sitl.exited() is None) if sitl is not None else (lambda: True)
        wait_s = options.wait_s
        if sitl is not None:
            sitl.wait_ready()
            wait_s = max(wait_s, STARTED_SIMULATOR_WAIT_S)
        conn, vehicle = vehicle_link(url, options.gcs_sysid, wait_s, log.recorder, options.signing_key,
                                     stepped, alive)
        run = MissionRun(conn, vehicle, mission, settings, known_grid(mission, known), timeout_s=options.timeout_s,
                         alive=alive, show=show, log=log, ready_timeout_s=options.ready_timeout_s,
                         arm_timeout_s=options.arm_timeout_s)
        summary = run.run()
        summary.clock = ("lock-step" if stepped else f"free-running {options.speedup:g}x" if sitl is not None
                         else "the vehicle's")
    except KeyboardInterrupt:
        if run is not None:
            run.hold()
        log.event("interrupted", "warning", "interrupted (Ctrl-C); the rover is told to HOLD")
        raise
    except RoverPlannerError as e:
        if run is not None:
            run.hold()
        err = e
        if sitl is not None and sitl.exited() not in (None, 0):
            err = LinkLostError(f"the simulator exited with code {sitl.exited()}: {sitl.error()}")
        log.event("error", "error", str(err))
        raise err from None
    finally:
        if run is not None:
            log.grid(run.known, now=True)  # the grid as it ended, discoveries of the last second included
        if conn is not None:
            conn.close()
        if sitl is not None:
            sitl.stop()
    log.event("done", "info", f"goal reached: {summary.travel_s:.1f} s travel, {summary.distance_m:.1f} m")
    return summary
