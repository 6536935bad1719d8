"""Which telemetry messages the stub streams, how often, in simulated time.

Defaults follow ArduPilot Rover's stream rates ("default stream rates to 1Hz", SRx_*);
the lidar's OBSTACLE_DISTANCE and DISTANCE_SENSOR come at the sensor's 10 Hz. Ground
stations ask for what they want with SET_MESSAGE_INTERVAL or REQUEST_DATA_STREAM
(interval 0 restores the default, -1 stops it).

Example:
    >>> s = Schedule()
    >>> [name for name in s.due(0.0)][:2]
    ['HEARTBEAT', 'SYS_STATUS']
    >>> s.set_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, -1), "ATTITUDE" in s.due(10.0)
    (True, False)
"""

from __future__ import annotations

from pymavlink.dialects.v20 import ardupilotmega as mavlink

DEFAULT_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "SYS_STATUS": 1.0,
    "GPS_RAW_INT": 1.0,
    "GLOBAL_POSITION_INT": 1.0,
    "LOCAL_POSITION_NED": 1.0,
    "ATTITUDE": 1.0,
    "VFR_HUD": 1.0,
    "NAV_CONTROLLER_OUTPUT": 1.0,
    "MISSION_CURRENT": 1.0,
    "SYSTEM_TIME": 1.0,
    "HOME_POSITION": 0.2,
    "EKF_STATUS_REPORT": 1.0,
    "OBSTACLE_DISTANCE": 10.0,
    "DISTANCE_SENSOR": 10.0,
}
_NAME_OF_ID = {getattr(mavlink, f"MAVLINK_MSG_ID_{name}"): name for name in DEFAULT_HZ}


class Schedule:
    """Next due time per streamed message, at intervals in simulated seconds."""

    def __init__(self) -> None:
        self.interval = {name: 1.0 / hz for name, hz in DEFAULT_HZ.items()}
        self.next = dict.fromkeys(DEFAULT_HZ, 0.0)

    def due(self, now: float) -> list[str]:
        """Names due at simulated time `now` (and reschedules them)."""
        out = []
        for name, t in self.next.items():
            if t <= now and self.interval[name] > 0:
                out.append(name)
                # Keep the phase, but never send a burst to catch up.
                self.next[name] = max(t + self.interval[name], now)
        return out

    def set_interval(self, message_id: int, interval_us: float) -> bool:
        """SET_MESSAGE_INTERVAL's semantics; False for a message the stub does not stream."""
        name = _NAME_OF_ID.get(message_id)
        if name is None:
            return False
        if interval_us == 0:
            self.interval[name] = 1.0 / DEFAULT_HZ[name]
        elif interval_us < 0:
            self.interval[name] = -1.0
        else:
            self.interval[name] = interval_us / 1e6
        return True
