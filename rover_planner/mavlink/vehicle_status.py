"""What the vehicle says of itself, and waiting until it is ready: booted, located, and able to arm.

A real autopilot is not ready when its first HEARTBEAT arrives. ArduPilot Rover boots in
mode INITIALISING (custom_mode 16) with system_status BOOT or CALIBRATING, refuses a
mission with MAV_MISSION_NO_SPACE until its storage is up, sends GLOBAL_POSITION_INT at
lat/lon 0 until its EKF has a GPS fix, and refuses to arm while its gyros or EKF settle,
saying why in STATUSTEXT ("PreArm: ..." periodically, "Arm: ..." in answer to an arm
command). A ground station that has met real vehicles (QGroundControl's "Ready To Arm")
waits for all of that, shows what it waits for, and retries arming while the reasons are
the kind that clear by themselves.

`StatusWatch` observes every message on a connection (a pymavlink message hook, so that
nothing another wait receives is lost to it); `wait_ready` and `arm_when_ready` wait on it
in the link's clock (simulated time when lock-stepped).

Example:
    >>> transient("PreArm: EKF3 waiting for GPS config data"), transient("PreArm: Hardware safety switch")
    (True, False)
    >>> chunks = statustext_chunks("no route: vehicle 1 refused MAV_CMD_DO_SET_MODE: MAV_RESULT_FAILED")
    >>> [len(c) for c in chunks], b"".join(chunks).decode()[:9]
    ([50, 16], 'no route:')
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import VehicleError
from rover_planner.mavlink.lockstep import link_clock, pause, recv
from rover_planner.mavlink.vehicle_commands import Vehicle, arm, request_message

ROVER_INITIALISING = 16  # Rover's mode while it boots (Rover/mode.h, Mode::Number::INITIALISING)
BOOTING_STATES = (mavlink.MAV_STATE_UNINIT, mavlink.MAV_STATE_BOOT, mavlink.MAV_STATE_CALIBRATING)
# Arming refusals that clear by themselves as sensors settle and the EKF converges; anything else
# (a safety switch, a throttle not at neutral, a fence, a low battery) needs a person.
_TRANSIENT = re.compile(r"EKF|AHRS|gyro|accel|GPS|compass|waiting|settl|initiali[sz]|inconsistent|not healthy|"
                        r"position|home|still booting|calibrat", re.IGNORECASE)
QUIET_S = 1.0  # a wait shorter than this is not worth a line on the terminal
REASON_WAIT_S = 0.5  # how long after a refusal its STATUSTEXT reason may still arrive
ARM_RETRY_S = 1.0
REPORTS_KEPT = 20


def transient(reason: str) -> bool:
    """Whether an arming refusal's reason is one that clears by itself (EKF, gyros, GPS settling)."""
    return bool(_TRANSIENT.search(reason))


def statustext_chunks(text: str, width: int = 50) -> list[bytes]:
    """`text` cut into STATUSTEXT-sized pieces (MAVLink 2 sends them with one id and chunk_seq 0, 1, ...); a
    chunk shorter than `width` ends the text, so a long one that fills its last chunk gets an empty one."""
    data = text.encode("utf-8", "replace")
    chunks = [data[i:i + width] for i in range(0, max(len(data), 1), width)]
    return [*chunks, b""] if len(chunks) > 1 and len(chunks[-1]) == width else chunks


@dataclass
class VehicleStatus:
    """The latest of what one vehicle said of itself."""

    mode: int | None = None  # custom_mode of its HEARTBEAT
    system_status: int | None = None
    armed: bool = False
    position: tuple[float, float] | None = None  # last valid GLOBAL_POSITION_INT, degrees (never lat/lon 0)
    gps_fix: int | None = None  # GPS_RAW_INT fix_type, when it sends one
    home: tuple[float, float] | None = None  # HOME_POSITION, degrees
    capabilities: int | None = None  # AUTOPILOT_VERSION's, once it answered
    ekf_flags: int | None = None  # ArduPilot's EKF_STATUS_REPORT flags, once it sent one
    texts: list[tuple[float, str]] = field(default_factory=list)  # (link clock, STATUSTEXT) latest last

    @property
    def booting(self) -> bool:
        return self.mode is None or self.mode == ROVER_INITIALISING or self.system_status in BOOTING_STATES

    @property
    def located(self) -> bool:
        return self.position is not None and (self.gps_fix is None or self.gps_fix >= mavlink.GPS_FIX_TYPE_3D_FIX)

    @property
    def mission_int(self) -> bool:
        """Whether mission items go as MISSION_ITEM_INT: by its AUTOPILOT_VERSION; every MAVLink 2 autopilot
        we know (ArduPilot, PX4) has the capability, so a vehicle that has not said is taken to have it."""
        return self.capabilities is None or bool(self.capabilities & mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT)

    def waiting_for(self, need_home: bool = False) -> str | None:
        """What the vehicle still lacks to take a mission, in words; None when it is ready. `need_home`: its
        HOME_POSITION too, which ArduPilot sends only once its EKF has an origin; before that a position comes
        from the GPS alone, and a mission started then ends ArduPilot's AR_WPNav in an internal error
        ("flow_of_ctrl") that refuses arming until it reboots."""
        if self.booting:
            mode = "INITIALISING" if self.mode in (None, ROVER_INITIALISING) else f"mode {self.mode}"
            state = mavlink.enums["MAV_STATE"][self.system_status].name[10:] if self.system_status in \
                mavlink.enums["MAV_STATE"] else "?"
            return f"booting ({mode}, {state})"
        if self.gps_fix is not None and self.gps_fix < mavlink.GPS_FIX_TYPE_3D_FIX:
            return f"a 3D GPS fix (fix type {self.gps_fix})"
        if self.position is None:
            return "a position (none sent yet, or at lat/lon 0)"
        if need_home and self.home is None:
            return "its home position (its EKF has no origin yet)"
        if self.ekf_flags is not None and (not self.ekf_flags & mavlink.EKF_POS_HORIZ_ABS or
                                           self.ekf_flags & mavlink.EKF_CONST_POS_MODE):
            # Rover refuses AUTO ("requires position") until its EKF gives an absolute position
            return f"an EKF position estimate (EKF_STATUS_REPORT flags 0x{self.ekf_flags:x})"
        return None

    def said_since(self, t: float) -> list[str]:
        return [text for when, text in self.texts if when >= t]


class StatusWatch:
    """Every vehicle's status on one connection, kept up to date from its messages (`conn.status_watch`)."""

    def __init__(self, conn: Any) -> None:
        self.clock = link_clock(conn)
        self.vehicles: dict[int, VehicleStatus] = {}
        conn.message_hooks.append(lambda _conn, msg: self.observe(msg))
        conn.status_watch = self

    def of(self, sysid: int) -> VehicleStatus:
        return self.vehicles.setdefault(sysid, VehicleStatus())

    def observe(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        s = self.of(msg.get_srcSystem())
        if kind == "HEARTBEAT" and msg.type != mavlink.MAV_TYPE_GCS:
            s.mode, s.system_status = msg.custom_mode, msg.system_status
            s.armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
        elif kind == "GLOBAL_POSITION_INT" and (msg.lat, msg.lon) != (0, 0):
            s.position = (msg.lat / 1e7, msg.lon / 1e7)
        elif kind == "GPS_RAW_INT":
            s.gps_fix = msg.fix_type
        elif kind == "HOME_POSITION":
            s.home = (msg.latitude / 1e7, msg.longitude / 1e7)
        elif kind == "AUTOPILOT_VERSION":
            s.capabilities = msg.capabilities
        elif kind == "EKF_STATUS_REPORT":
            s.ekf_flags = msg.flags
        elif kind == "STATUSTEXT":
            s.texts = [*s.texts[1 - REPORTS_KEPT:], (self.clock(), msg.text)]


def status_watch(conn: Any) -> StatusWatch:
    """The connection's StatusWatch, started on first use."""
    return getattr(conn, "status_watch", None) or StatusWatch(conn)


def wait_ready(conn: Any, vehicle: Vehicle, timeout_s: float = 60.0,
               show: Callable[[str], None] = lambda text: None) -> VehicleStatus:
    """Wait (at most `timeout_s` of the link's clock) until the vehicle has booted and has a position (an
    ArduPilot its home too), showing each new thing waited for; raises VehicleError naming what it lacks."""
    watch = status_watch(conn)
    status = watch.of(vehicle.sysid)
    t0 = watch.clock()
    deadline = t0 + timeout_s
    shown = None
    asked = -math.inf
    while (lack := status.waiting_for(need_home=vehicle.ardupilot)) is not None:
        if watch.clock() - asked >= 1.0:
            if status.home is None:  # ArduPilot answers only once it has one
                request_message(conn, vehicle, mavlink.MAVLINK_MSG_ID_HOME_POSITION)
            if vehicle.ardupilot:  # the EKF's own word on its position, whatever the streams it was set to send
                request_message(conn, vehicle, mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT)
            asked = watch.clock()
        if lack != shown and watch.clock() - t0 >= QUIET_S:
            show(f"waiting for vehicle {vehicle.sysid}: {lack}")
            shown = lack
        left = deadline - watch.clock()
        if left <= 0:
            raise VehicleError(f"vehicle {vehicle.sysid} not ready after {timeout_s:g} s: still waiting for {lack}")
        recv(conn, ["HEARTBEAT", "GLOBAL_POSITION_INT", "GPS_RAW_INT", "HOME_POSITION", "EKF_STATUS_REPORT"],
             min(left, 1.0),
             lambda m: m.get_srcSystem() == vehicle.sysid)
    if shown is not None:
        show(f"vehicle {vehicle.sysid} ready")
    return status


def arm_when_ready(conn: Any, vehicle: Vehicle, timeout_s: float = 60.0,
                   show: Callable[[str], None] = lambda text: None) -> None:
    """Arm, as QGroundControl does with a vehicle that is still settling: on a refusal, show the vehicle's
    reasons (its "PreArm: ..." / "Arm: ..." STATUSTEXT) and try again every second while they are the kind
    that clear by themselves, for at most `timeout_s`; raises VehicleError with the last reason."""
    watch = status_watch(conn)
    status = watch.of(vehicle.sysid)
    deadline = watch.clock() + timeout_s
    shown: list[str] = []
    while True:
        t0 = watch.clock()
        try:
            arm(conn, vehicle)
            return
        except VehicleError as e:
            refusal = str(e)
        reasons = _arming_reasons(conn, vehicle, status, t0)
        why = "; ".join(reasons) or refusal
        if reasons and not all(transient(r) for r in reasons) and status.waiting_for(vehicle.ardupilot) is None:
            # (while it still boots or has no position, every refusal is one that passes: "Mode not armable")
            raise VehicleError(f"vehicle {vehicle.sysid} refused to arm: {why}")
        if watch.clock() + ARM_RETRY_S > deadline:
            raise VehicleError(f"vehicle {vehicle.sysid} not ready to arm after {timeout_s:g} s: {why}")
        if reasons != shown:
            show(f"vehicle {vehicle.sysid} not ready to arm: {why}; trying again")
            shown = reasons
        pause(conn, ARM_RETRY_S)


def _arming_reasons(conn: Any, vehicle: Vehicle, status: VehicleStatus, since: float) -> list[str]:
    """The vehicle's "PreArm:"/"Arm:" reasons said since `since`, waiting briefly for one if none came."""
    def reasons() -> list[str]:
        return list(dict.fromkeys(t for t in status.said_since(since) if t.startswith(("PreArm", "Arm"))))

    if not reasons():
        recv(conn, ["STATUSTEXT"], REASON_WAIT_S,
             lambda m: m.get_srcSystem() == vehicle.sysid and m.text.startswith(("PreArm", "Arm")))
    return reasons()
