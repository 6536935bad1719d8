"""COMMAND_LONG / COMMAND_INT, SET_MODE and REQUEST_DATA_STREAM, answered as ArduPilot Rover does.

Each command gets a COMMAND_ACK addressed to its sender. What a command does is the
vehicle's business (`Controller`); this module only decodes, dispatches and answers.
Commands it does not know are answered MAV_RESULT_UNSUPPORTED.

Example:
    >>> class Fake:
    ...     def set_mode(self, mode): return mode in (0, 4, 10)
    >>> sent = []
    >>> server = CommandServer(Fake(), lambda msg, peer: sent.append(msg))
    >>> server.handle(mavlink.MAVLink_command_long_message(1, 1, 176, 0, 1, 10, 0, 0, 0, 0, 0), (255, 190))
    True
    >>> sent[-1].command, sent[-1].result == mavlink.MAV_RESULT_ACCEPTED
    (176, True)
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

from pymavlink.dialects.v20 import ardupilotmega as mavlink

ACCEPTED = mavlink.MAV_RESULT_ACCEPTED
DENIED = mavlink.MAV_RESULT_DENIED
FAILED = mavlink.MAV_RESULT_FAILED
UNSUPPORTED = mavlink.MAV_RESULT_UNSUPPORTED
FORCE_ARM_MAGIC = 21196  # param2 of ARM_DISARM that skips the checks


class Controller(Protocol):
    """What the vehicle offers its command server."""

    def arm(self, armed: bool, force: bool) -> tuple[int, str]: ...
    def set_mode(self, mode: int) -> bool: ...
    def mission_start(self, first: int, last: int) -> int: ...
    def do_set_mission_current(self, seq: int, reset: bool) -> int: ...
    def change_speed(self, speed: float, speed_type: float) -> bool: ...
    def reposition(self, lat: float, lon: float, speed: float, change_mode: bool) -> bool: ...
    def send_message(self, message_id: int, peer: Any) -> bool: ...
    def set_interval(self, message_id: int, interval_us: float) -> bool: ...
    def statustext(self, severity: int, text: str) -> None: ...


class CommandServer:
    """Decodes commands from ground stations and acknowledges each one."""

    def __init__(self, vehicle: Controller, send: Callable[[Any, Any], None]) -> None:
        self.vehicle = vehicle
        self.send = send

    def handle(self, msg: Any, peer: Any) -> bool:
        kind = msg.get_type()
        if kind == "COMMAND_LONG":
            result = self._run(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5,
                                             msg.param6, msg.param7], peer)
        elif kind == "COMMAND_INT":
            # COMMAND_INT carries x, y as degrees * 1e7.
            result = self._run(msg.command, [msg.param1, msg.param2, msg.param3, msg.param4, msg.x / 1e7,
                                             msg.y / 1e7, msg.z], peer)
        elif kind == "SET_MODE":
            # ArduPilot answers SET_MODE with a COMMAND_ACK whose command is the message id (11), and a refused
            # mode with FAILED (GCS_MAVLINK::_set_mode_common).
            result = ACCEPTED if self.vehicle.set_mode(msg.custom_mode) else FAILED
            self.send(mavlink.MAVLink_command_ack_message(mavlink.MAVLINK_MSG_ID_SET_MODE, result, 0, 0,
                                                          msg.get_srcSystem(), msg.get_srcComponent()), peer)
            return True
        elif kind == "REQUEST_DATA_STREAM":
            self._data_stream(msg)
            return True
        else:
            return False
        self.send(mavlink.MAVLink_command_ack_message(msg.command, result, 0, 0, msg.get_srcSystem(),
                                                      msg.get_srcComponent()), peer)
        return True

    def _run(self, command: int, p: list[float], peer: Any) -> int:
        v = self.vehicle
        if command in _INTEGER_PARAM and not math.isfinite(p[_INTEGER_PARAM[command]]):
            return DENIED  # a NaN or infinite mode, item or message id means nothing
        if command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] not in (0.0, 1.0):
                return UNSUPPORTED  # as ArduPilot: exactly 1 arms, exactly 0 disarms
            result, why = v.arm(p[0] == 1.0, p[1] == FORCE_ARM_MAGIC)
            if result != ACCEPTED and why:
                v.statustext(mavlink.MAV_SEVERITY_CRITICAL, why)  # AP_Arming::check_failed: CRITICAL
            return result
        if command == mavlink.MAV_CMD_DO_SET_MODE:
            return ACCEPTED if v.set_mode(int(p[1])) else FAILED  # _set_mode_common
        if command == mavlink.MAV_CMD_MISSION_START:
            return v.mission_start(int(p[0]), int(p[1]) if math.isfinite(p[1]) else 1)
        if command == mavlink.MAV_CMD_DO_SET_MISSION_CURRENT:
            return v.do_set_mission_current(int(p[0]), p[1] == 1.0)
        if command == mavlink.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return ACCEPTED if v.set_mode(RTL) else FAILED  # GCS_MAVLINK_Rover::handle_command_int_packet
        if command == mavlink.MAV_CMD_DO_CHANGE_SPEED:
            return ACCEPTED if math.isfinite(p[1]) and v.change_speed(p[1], p[0]) else DENIED
        if command == mavlink.MAV_CMD_DO_REPOSITION:
            change_mode = math.isfinite(p[1]) and int(p[1]) & mavlink.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE
            speed = p[0] if math.isfinite(p[0]) else -1.0
            ok = all(math.isfinite(c) for c in p[4:6]) and v.reposition(p[4], p[5], speed, bool(change_mode))
            return ACCEPTED if ok else DENIED
        if command == mavlink.MAV_CMD_REQUEST_MESSAGE:
            return ACCEPTED if v.send_message(int(p[0]), peer) else DENIED
        if command == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            return ACCEPTED if math.isfinite(p[1]) and v.set_interval(int(p[0]), p[1]) else DENIED
        return UNSUPPORTED

    def _data_stream(self, msg: Any) -> None:
        """The legacy stream groups ArduPilot still honours, mapped to message intervals."""
        rate = msg.req_message_rate if msg.start_stop else 0
        interval = 1e6 / rate if rate > 0 else -1.0
        for message_id in STREAM_GROUPS.get(msg.req_stream_id, ()):
            self.vehicle.set_interval(message_id, interval)
        if msg.req_stream_id == mavlink.MAV_DATA_STREAM_ALL:
            for ids in STREAM_GROUPS.values():
                for message_id in ids:
                    self.vehicle.set_interval(message_id, interval)


RTL = 11
M = mavlink
# Commands whose parameter (by index) is a whole number: mode, item, message id.
_INTEGER_PARAM = {M.MAV_CMD_DO_SET_MODE: 1, M.MAV_CMD_MISSION_START: 0, M.MAV_CMD_DO_SET_MISSION_CURRENT: 0,
                  M.MAV_CMD_REQUEST_MESSAGE: 0, M.MAV_CMD_SET_MESSAGE_INTERVAL: 0}
STREAM_GROUPS: dict[int, tuple[int, ...]] = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS, M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                        M.MAVLINK_MSG_ID_MISSION_CURRENT, M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE,),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_SYSTEM_TIME, M.MAVLINK_MSG_ID_DISTANCE_SENSOR),
}
