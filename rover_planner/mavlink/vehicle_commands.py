"""Vehicle commands, ground-station side: find the vehicle, arm, set the mode, start the mission.

We identify as a ground station (sysid 255 by default) and target the vehicle's own
sysid/compid, learnt from its HEARTBEAT, which also tells the autopilot (ArduPilot keeps
home at mission item 0; others do not) and, for ArduPilot Rover, the mode numbers.

Example:
    >>> ROVER_MODES["AUTO"], ROVER_MODES["HOLD"]
    (10, 4)
"""

from __future__ import annotations

import contextlib
import math
import os
import stat
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.common.errors import VehicleError
from rover_planner.mavlink.lockstep import link_clock, recv

ROVER_MODES = {"MANUAL": 0, "ACRO": 1, "STEERING": 3, "HOLD": 4, "LOITER": 5, "AUTO": 10, "RTL": 11,
               "SMART_RTL": 12, "GUIDED": 15}
ACK_TIMEOUT_S = 1.5
RETRIES = 5



def use_mavlink2() -> None:
    """Speak MAVLink 2 from the first frame: pymavlink starts a link in MAVLink 1 (which cannot be
    signed) unless MAVLINK20 is set; ArduPilot and the stub answer MAVLink 2 either way."""
    os.environ.setdefault("MAVLINK20", "1")


@dataclass(frozen=True)
class Vehicle:
    """A vehicle found by its HEARTBEAT."""

    sysid: int
    compid: int
    autopilot: int
    vehicle_type: int

    @property
    def ardupilot(self) -> bool:
        return self.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA


LINK_SCHEMES = ("udpin:", "udpout:", "udp:", "udpbcast:", "tcp:", "tcpin:")


def check_link_url(url: str, option: str = "--connect") -> None:
    """Refuse what is not a live link: given a file, pymavlink would read it as a log, or run it.

    >>> check_link_url("udpin:0.0.0.0:14550")
    >>> check_link_url("/etc/hostname")
    Traceback (most recent call last):
    ...
    rover_planner.common.errors.VehicleError: --connect /etc/hostname: not a link: expected udpin:, udpout:, udp:, \
udpbcast:, tcp:, tcpin: or a serial device
    """
    if url.startswith(LINK_SCHEMES) or (url.upper().startswith("COM") and url[3:].isdigit()):
        return
    with contextlib.suppress(OSError):
        if stat.S_ISCHR(os.stat(url).st_mode):
            return  # a serial port (/dev/ttyUSB0, /dev/serial/by-id/...)
    raise VehicleError(f"{option} {url}: not a link: expected {', '.join(LINK_SCHEMES)} or a serial device")


def connect(url: str, gcs_sysid: int = 255, compid: int = mavlink.MAV_COMP_ID_MISSIONPLANNER,
            option: str = "--connect") -> Any:
    """A pymavlink connection (`udpin:`, `udpout:`, `tcp:`, serial) identifying as a ground station."""
    check_link_url(url, option)
    use_mavlink2()
    try:
        return mavutil.mavlink_connection(url, source_system=gcs_sysid, source_component=compid,
                                          dialect="ardupilotmega", autoreconnect=True)
    except (OSError, ValueError) as e:
        raise VehicleError(f"{option} {url}: {getattr(e, 'strerror', None) or e}") from None


def wait_vehicle(conn: Any, timeout_s: float = 10.0, alive: Callable[[], bool] = lambda: True) -> Vehicle:
    """The first vehicle (not a GCS) whose HEARTBEAT arrives within `timeout_s`; our own
    heartbeats make a udpout or udpin vehicle aware of us meanwhile. Gives up early once `alive()`
    is false (a simulator we started has exited)."""
    deadline = time.monotonic() + timeout_s
    clock = link_clock(conn)  # beats in the vehicle's time when lock-stepped: the same frames on any machine
    next_beat = -math.inf
    while time.monotonic() < deadline and alive():
        if clock() >= next_beat:
            conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            next_beat = clock() + 1.0
        msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.25)
        if msg is not None and msg.type != mavlink.MAV_TYPE_GCS and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID:
            return Vehicle(msg.get_srcSystem(), msg.get_srcComponent(), msg.autopilot, msg.type)
    raise VehicleError(f"no vehicle heartbeat within {timeout_s:g} s")


def command(conn: Any, vehicle: Vehicle, cmd: int, *params: float, timeout_s: float = ACK_TIMEOUT_S,
            retries: int = RETRIES, in_effect: Callable[[Any], bool] | None = None) -> None:
    """COMMAND_LONG with retries (confirmation counts up) until COMMAND_ACK; raises VehicleError unless ACCEPTED.
    `in_effect(heartbeat)`: the vehicle's HEARTBEAT showing the command done counts as its ACK, so that a
    lost ACK is not answered by a resend that lands after the vehicle has moved on (a mode change)."""
    p = [*params, *([0.0] * (7 - len(params)))]
    name = mavlink.enums["MAV_CMD"][cmd].name if cmd in mavlink.enums["MAV_CMD"] else str(cmd)
    kinds = ["COMMAND_ACK", "HEARTBEAT"] if in_effect is not None else ["COMMAND_ACK"]

    def answer(msg: Any) -> bool:  # our command's final ACK, or a HEARTBEAT showing it done
        if msg.get_srcSystem() != vehicle.sysid:
            return False
        if msg.get_type() == "HEARTBEAT":
            return in_effect is not None and in_effect(msg)
        return msg.command == cmd and msg.result != mavlink.MAV_RESULT_IN_PROGRESS

    t0 = link_clock(conn)()
    for confirmation in range(retries + 1):
        conn.mav.command_long_send(vehicle.sysid, vehicle.compid, cmd, confirmation, *p)
        ack = recv(conn, kinds, timeout_s, answer)
        if ack is None:
            continue
        if ack.get_type() == "HEARTBEAT" or ack.result == mavlink.MAV_RESULT_ACCEPTED:
            return
        result = mavlink.enums["MAV_RESULT"][ack.result].name
        raise CommandRefused(f"vehicle {vehicle.sysid} refused {name}: {result}{_said(conn, vehicle, t0)}",
                             ack.result)
    raise VehicleError(f"vehicle {vehicle.sysid} did not acknowledge {name}")


class CommandRefused(VehicleError):
    """The vehicle answered a command with a result other than ACCEPTED (`result`, a MAV_RESULT)."""

    def __init__(self, text: str, result: int) -> None:
        super().__init__(text)
        self.result = result


def _said(conn: Any, vehicle: Vehicle, since: float) -> str:
    """What the vehicle said (STATUSTEXT) while it was asked, as ArduPilot explains a refusal, e.g.
    " (the vehicle says: Flight mode change failed)"; empty if nothing (or no StatusWatch on `conn`)."""
    watch = getattr(conn, "status_watch", None)
    texts = list(dict.fromkeys(watch.of(vehicle.sysid).said_since(since))) if watch is not None else []
    return f" (the vehicle says: {'; '.join(texts)})" if texts else ""


def request_message(conn: Any, vehicle: Vehicle, msg_id: int) -> None:
    """MAV_CMD_REQUEST_MESSAGE without waiting: the answer (e.g. AUTOPILOT_VERSION for the log) arrives when it does."""
    conn.mav.command_long_send(vehicle.sysid, vehicle.compid, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, msg_id,
                               0, 0, 0, 0, 0, 0)


def arm(conn: Any, vehicle: Vehicle, armed: bool = True) -> None:
    command(conn, vehicle, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1.0 if armed else 0.0)


def mission_start(conn: Any, vehicle: Vehicle) -> None:
    """MAV_CMD_MISSION_START: the vehicle switches to AUTO. ArduPilot then resumes at its current item (as
    for AUTO; it keeps it across uploads): make item 1 current first to start from the beginning."""
    command(conn, vehicle, mavlink.MAV_CMD_MISSION_START, 0, 0)


def set_mode(conn: Any, vehicle: Vehicle, mode: str, timeout_s: float = ACK_TIMEOUT_S, retries: int = RETRIES) -> None:
    """Switch to a Rover mode by name (DO_SET_MODE with the custom mode)."""
    number = ROVER_MODES[mode]
    command(conn, vehicle, mavlink.MAV_CMD_DO_SET_MODE, mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, number,
            timeout_s=timeout_s, retries=retries, in_effect=lambda hb: hb.custom_mode == number)
