"""The stub's parameters: ArduPilot Rover names and defaults, and the values a mission sets.

Values are floats, as MAVLink's PARAM_VALUE carries them; integers travel C-cast
into the float (ArduPilot's encoding, what MAVProxy and QGroundControl expect from it).

Example:
    >>> p = Params.defaults()
    >>> p["WP_SPEED"], p.set("WP_SPEED", 1.5), p["WP_SPEED"]
    (2.0, True, 1.5)
    >>> p.set("NO_SUCH_PARAM", 1.0)
    False
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from rover_planner.mission.schema import Mission

REAL32 = mavlink.MAV_PARAM_TYPE_REAL32
INT8 = mavlink.MAV_PARAM_TYPE_INT8
INT16 = mavlink.MAV_PARAM_TYPE_INT16

# name: (default, MAVLink type, limits); ArduPilot Rover 4.x defaults, except pivoting on by default.
DEFAULTS: dict[str, tuple[float, int, tuple[float, float]]] = {
    "WP_SPEED": (2.0, REAL32, (0.0, 100.0)),
    "WP_RADIUS": (2.0, REAL32, (0.01, 100.0)),
    "WP_PIVOT_ANGLE": (60.0, INT16, (0.0, 360.0)),
    "WP_PIVOT_RATE": (60.0, INT16, (1.0, 360.0)),
    "WP_PIVOT_DELAY": (0.0, REAL32, (0.0, 60.0)),
    "ATC_ACCEL_MAX": (1.0, REAL32, (0.01, 10.0)),
    "ATC_STR_RAT_MAX": (120.0, REAL32, (1.0, 1000.0)),
    "CRUISE_SPEED": (2.0, REAL32, (0.0, 100.0)),
    "FS_GCS_ENABLE": (0.0, INT8, (0.0, 2.0)),  # 1: GCS failsafe on; 2: on, but AUTO carries on
    "FS_ACTION": (2.0, INT8, (0.0, 2.0)),  # 0 nothing, 1 RTL, 2 Hold
    "FS_TIMEOUT": (1.5, REAL32, (1.0, 100.0)),  # seconds without a GCS heartbeat
    "SYSID_MYGCS": (255.0, INT16, (1.0, 255.0)),
    "SYSID_THISMAV": (1.0, INT8, (1.0, 255.0)),
    "SIM_LIDAR_RANGE": (8.0, REAL32, (0.1, 100.0)),
    "SIM_FOOTPRINT": (0.0, REAL32, (0.0, 10.0)),  # vehicle radius, metres
    # Rover/Parameters.cpp TURN_RADIUS (0.9 m): the tightest circle an Ackermann rover can drive.
    "TURN_RADIUS": (0.9, REAL32, (0.1, 100.0)),
    # The steering output, as ArduPilot knows the frame: 73/74 ThrottleLeft/ThrottleRight is skid steering,
    # 26/70 GroundSteering/Throttle is Ackermann (SRV_Channel functions; Rover's SITL rover.parm defaults).
    "SERVO1_FUNCTION": (73.0, INT16, (0.0, 200.0)),
    "SERVO3_FUNCTION": (74.0, INT16, (0.0, 200.0)),
}
SKID = (73.0, 74.0)
ACKERMANN = (26.0, 70.0)
FRAMES = {"skid": SKID, "ackermann": ACKERMANN}


@dataclass
class Params:
    """Parameter values by name, in a fixed order (PARAM_VALUE's param_index)."""

    values: dict[str, float] = field(default_factory=dict)

    @classmethod
    def defaults(cls) -> Params:
        return cls({name: spec[0] for name, spec in DEFAULTS.items()})

    @classmethod
    def for_mission(cls, mission: Mission, sysid: int, frame: str | None = None) -> Params:
        """Defaults overridden by the mission's vehicle settings (which name the same things); the frame
        `frame`, or the mission's `vehicle.steering`."""
        frame = frame or mission.vehicle.steering
        p = cls.defaults()
        v = mission.vehicle
        p.values.update(
            WP_SPEED=v.speed_m_s, CRUISE_SPEED=v.speed_m_s, ATC_ACCEL_MAX=v.accel_m_s2,
            WP_PIVOT_RATE=v.pivot_rate_deg_s, WP_PIVOT_ANGLE=v.pivot_angle_deg, WP_PIVOT_DELAY=v.pivot_delay_s,
            WP_RADIUS=v.acceptance_radius_m(mission.grid.resolution),
            SIM_FOOTPRINT=v.radius_m, SYSID_THISMAV=float(sysid),
            SERVO1_FUNCTION=FRAMES[frame][0], SERVO3_FUNCTION=FRAMES[frame][1], TURN_RADIUS=v.turn_radius_m,
        )
        return p

    @property
    def skid_steering(self) -> bool:
        """As AP_MotorsUGV::have_skid_steering(): both ThrottleLeft and ThrottleRight are assigned."""
        return (self.values["SERVO1_FUNCTION"], self.values["SERVO3_FUNCTION"]) == SKID

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def names(self) -> list[str]:
        return list(self.values)

    def type_of(self, name: str) -> int:
        return DEFAULTS[name][1]

    def set(self, name: str, value: float) -> bool:
        """Set a known parameter, clamped to its limits; False for an unknown name or NaN."""
        if name not in DEFAULTS or value != value:
            return False
        lo, hi = DEFAULTS[name][2]
        value = min(max(float(value), lo), hi)
        if DEFAULTS[name][1] != REAL32:
            value = float(round(value))  # integer parameters hold whole numbers, C-cast into the float
        self.values[name] = value
        return True
