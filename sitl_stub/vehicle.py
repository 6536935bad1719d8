"""The rover's motion: a skid-steer vehicle in the plane following waypoints as ArduPilot does.

Pure and deterministic: `step()` advances the state by a fixed simulated time step.
Positions are metres east/north of the map's south-west corner; headings are compass
degrees (0 = north, clockwise). When the heading error to the leg exceeds
WP_PIVOT_ANGLE the rover brakes to a stop, waits WP_PIVOT_DELAY, rotates in place at
WP_PIVOT_RATE until within 5 degrees, then drives; otherwise it steers along the line
from the previous waypoint to the next (a lookahead point on the leg), its turn rate
limited by ATC_STR_RAT_MAX and its speed changes by ATC_ACCEL_MAX. A waypoint is
reached inside WP_RADIUS or on crossing the line through it perpendicular to the leg. Told to
back up (MAV_CMD_DO_SET_REVERSE in a mission), it drives tail first by the same rules, its tail
aimed where its nose was (AR_WPNav's bearing + 180); a change of direction brakes to a stop first.

Example:
    >>> import numpy as np
    >>> from sitl_stub.params import Params
    >>> v = VehicleState(x=0.5, y=0.5, heading=90.0)
    >>> leg = Leg((0.5, 0.5), (5.5, 0.5))
    >>> for _ in range(400):
    ...     reached = step(v, leg, Params.defaults(), 0.02)
    ...     if reached: break
    >>> reached, round(v.x, 1) >= 3.5
    (True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from sitl_stub.params import Params

PIVOT_DONE_DEG = 5.0  # ArduPilot ends a pivot within 5 degrees of the target heading


@dataclass
class VehicleState:
    """Where the rover is and how it moves; `pivot_wait` counts down WP_PIVOT_DELAY."""

    x: float
    y: float
    heading: float
    speed: float = 0.0
    turn_rate: float = 0.0  # deg/s, positive clockwise
    pivoting: bool = False
    pivot_wait: float = 0.0
    distance: float = 0.0  # odometer, metres
    pivot_time: float = 0.0  # seconds spent turning in place
    backing: bool = False  # moving (or last moved) tail first


def course(v: VehicleState) -> float:
    """The compass direction the rover moves in: its heading, or behind it while backing up."""
    return (v.heading + 180.0 * v.backing) % 360.0


@dataclass(frozen=True)
class Leg:
    """A straight leg from `origin` to `target` (metres), and how far past the target along the route the
    rover must stop (0: at the target; inf: further than braking needs). It is never faster than lets it stop
    there: ArduPilot's S-curves end every leg at rest, so a short leg before a stop is entered slowly."""

    origin: tuple[float, float]
    target: tuple[float, float]
    stop_after_m: float = 0.0

    @property
    def stop_at_target(self) -> bool:
        return self.stop_after_m == 0.0


def wrap180(angle: float) -> float:
    """An angle in degrees folded into [-180, 180)."""
    return (angle + 180.0) % 360.0 - 180.0


def bearing(dx: float, dy: float) -> float:
    """Compass bearing (degrees) of the vector (dx east, dy north)."""
    return math.degrees(math.atan2(dx, dy)) % 360.0


def _approach(value: float, target: float, max_change: float) -> float:
    return target if abs(target - value) <= max_change else value + math.copysign(max_change, target - value)


def leg_progress(v: VehicleState, leg: Leg) -> tuple[float, float, float]:
    """Along-track distance travelled, leg length, and signed cross-track error (metres)."""
    (ox, oy), (tx, ty) = leg.origin, leg.target
    lx, ly = tx - ox, ty - oy
    length = math.hypot(lx, ly)
    if length < 1e-9:
        return 0.0, 0.0, 0.0
    ux, uy = lx / length, ly / length
    px, py = v.x - ox, v.y - oy
    return px * ux + py * uy, length, px * uy - py * ux


STOPPED_M_S = 0.1  # a leg that ends in a stop is done inside the radius only once this slow


def reached(v: VehicleState, leg: Leg, radius: float) -> bool:
    """Inside the acceptance radius (and slowed down, if the leg ends in a stop), or past the
    finish line through the target."""
    along, length, _ = leg_progress(v, leg)
    inside = math.hypot(leg.target[0] - v.x, leg.target[1] - v.y) <= radius
    return (inside and (not leg.stop_at_target or v.speed <= STOPPED_M_S)) or along >= length


def step(v: VehicleState, leg: Leg | None, p: Params, dt: float, speed_limit: float | None = None,
         reverse: bool = False) -> bool:
    """Advance `v` by `dt` seconds towards `leg`'s target (or brake to a stop when None), tail first if
    `reverse`.

    Returns True when the target is reached during this step.
    """
    accel = p["ATC_ACCEL_MAX"]
    if leg is not None and reverse != v.backing and v.speed > 0.0:
        leg = None  # the other way: a stop first (the speed controller's target passes through zero)
    if leg is None:
        v.speed = _approach(v.speed, 0.0, accel * dt)
        v.turn_rate = 0.0
        v.pivoting = False
        _move(v, dt)
        return False
    v.backing = reverse
    if reached(v, leg, p["WP_RADIUS"]):
        return True
    if not reverse:
        return _drive(v, leg, p, dt, speed_limit)
    # Backing up is driving with the tail as the nose: steer and pivot the way the rover moves.
    v.heading, v.backing = course(v), False
    try:
        return _drive(v, leg, p, dt, speed_limit)
    finally:
        v.heading, v.backing = (v.heading + 180.0) % 360.0, True


def _drive(v: VehicleState, leg: Leg, p: Params, dt: float, speed_limit: float | None) -> bool:
    """One step along `leg` nose first (`v.heading` the way it moves)."""
    accel = p["ATC_ACCEL_MAX"]
    tx, ty = leg.target
    to_target = bearing(tx - v.x, ty - v.y)
    error = wrap180(to_target - v.heading)
    ackermann = not p.skid_steering
    if not ackermann and not v.pivoting and abs(error) > p["WP_PIVOT_ANGLE"] > 0:
        v.pivoting, v.pivot_wait = True, p["WP_PIVOT_DELAY"]
    if v.pivoting:
        v.speed = _approach(v.speed, 0.0, accel * dt)
        if v.speed > 0.0:
            v.turn_rate = 0.0
        elif v.pivot_wait > 0.0:
            v.pivot_wait -= dt
            v.turn_rate = 0.0
        elif abs(error) <= PIVOT_DONE_DEG:
            v.pivoting = False
            v.turn_rate = 0.0
        else:
            rate = p["WP_PIVOT_RATE"]
            v.turn_rate = math.copysign(min(rate, abs(error) / dt), error)
            v.heading = (v.heading + v.turn_rate * dt) % 360.0
            v.pivot_time += dt
        _move(v, dt)
        return False
    # Steer for a point on the leg ahead of the rover's projection onto it (line tracking).
    along, length, _ = leg_progress(v, leg)
    lookahead = max(2.0 * p["WP_RADIUS"], 0.5 * max(v.speed, 0.5))
    if length > 1e-9:
        t = min(length, along + lookahead) / length
        ax = leg.origin[0] + t * (tx - leg.origin[0])
        ay = leg.origin[1] + t * (ty - leg.origin[1])
        error = wrap180(bearing(ax - v.x, ay - v.y) - v.heading)
    max_rate = p["ATC_STR_RAT_MAX"]
    cruise = p["WP_SPEED"] if speed_limit is None else speed_limit
    if ackermann:
        # Wheels that steer, not a tank: like ArduPilot's rover it slows into a sharp corner (down to a
        # fifth of cruise at 90 degrees or more off), which tightens the turn, but it still overshoots.
        cruise *= max(0.2, math.cos(math.radians(min(abs(error), 90.0))))
    remaining = math.hypot(tx - v.x, ty - v.y)
    if leg.stop_after_m < math.inf:
        # Brake so as to arrive (nearly) stopped where it must stop: v^2 = 2 a d, planned at 80% of the limit
        # so the rate-limited speed can follow the curve down instead of lagging it past the stop.
        to_stop = max(remaining, 0.0) + leg.stop_after_m
        cruise = min(cruise, math.sqrt(2.0 * 0.8 * accel * to_stop) + 0.02)
    if ackermann:
        # The path's curvature is at most 1 / TURN_RADIUS: the heading turns no faster than the step's
        # speed / TURN_RADIUS, none at all standing still (no pivots: WP_PIVOT_ANGLE means nothing).
        v.speed = _approach(v.speed, cruise, accel * dt)
        max_rate = min(max_rate, math.degrees(v.speed / p["TURN_RADIUS"]))
    v.turn_rate = max(-max_rate, min(max_rate, error / max(dt, 0.25)))
    v.heading = (v.heading + v.turn_rate * dt) % 360.0
    if not ackermann:
        v.speed = _approach(v.speed, cruise, accel * dt)
    _move(v, dt)
    return reached(v, leg, p["WP_RADIUS"])


def _move(v: VehicleState, dt: float) -> None:
    r = math.radians(course(v))
    d = v.speed * dt
    v.x += d * math.sin(r)
    v.y += d * math.cos(r)
    v.distance += d
