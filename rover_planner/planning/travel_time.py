"""The predicted travel time of a waypoint route: when the vehicle reaches each waypoint.

The same motion model the travel-time cost prices (turn_cost.py), applied to the waypoints
the vehicle is given: it starts at rest; along each leg it accelerates at ATC_ACCEL_MAX up
to WP_SPEED and brakes at the same rate (ArduPilot's ATC_DECEL_MAX 0) to arrive stopped
where it must stop: before a heading change above WP_PIVOT_ANGLE, where it then waits
WP_PIVOT_DELAY and rotates at WP_PIVOT_RATE, and at the last waypoint. A gentler corner
is driven through at the speed the rover has there. A leg too short to reach cruise speed
is a triangle of the two ramps. With a start heading, a pivot onto the first leg counts. A car
that backs up faces away from the way it drives on those legs; where it changes gear it arrives
stopped and waits CUSP_HOLD_S (the hold time its mission gives that waypoint).

Example:
    >>> from rover_planner.planning.turn_cost import PivotModel
    >>> m = PivotModel(speed_m_s=2.0, accel_m_s2=1.0, pivot_rate_deg_s=90.0, pivot_angle_deg=60.0,
    ...                pivot_delay_s=0.0)
    >>> # 10 m east, a 90-degree pivot, 10 m north: 2 s up, 3 s cruising, 2 s down, 1 s pivoting, twice.
    >>> predict_arrivals(np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]]), 90.0, m).tolist()
    [0.0, 7.0, 15.0]
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from rover_planner.planning.moves import angle_between
from rover_planner.planning.turn_cost import PivotModel

# Seconds a car waits where it changes gear: NAV_WAYPOINT's hold time (whole seconds in ArduPilot's
# storage), which also makes ArduPilot stop there instead of cornering through (ModeAuto::do_nav_wp).
CUSP_HOLD_S = 1.0


@njit(cache=True)
def leg_time_s(length: float, v0: float, v1: float, cruise: float, accel: float) -> tuple[float, float]:
    """Seconds to drive `length` metres entering at `v0` and leaving at no more than `v1` (m/s), accelerating
    and braking at `accel` up to `cruise`; and the speed it leaves at (v1, or less if the leg is too short
    to get there from v0)."""
    if length <= 0.0:
        return 0.0, min(v0, v1)
    # The highest speed reachable between the ramps: v0 up at accel, down to v1 at accel by the end.
    peak = math.sqrt(max((2.0 * accel * length + v0 * v0 + v1 * v1) / 2.0, 0.0))
    if peak < v0:  # came in too fast to brake in time: slow down all the way, as well as it can
        return 2.0 * length / (v0 + v1), v1
    if peak < v1:  # cannot even reach v1: one ramp up all the way
        v_end = math.sqrt(v0 * v0 + 2.0 * accel * length)
        return (v_end - v0) / accel, v_end
    top = min(peak, cruise)
    up = max(top - v0, 0.0) / accel
    down = max(top - v1, 0.0) / accel
    ramps = (top * top - v0 * v0) / (2.0 * accel) + (top * top - v1 * v1) / (2.0 * accel)
    return up + down + max(length - ramps, 0.0) / top, v1


def predict_arrivals(points_m: np.ndarray, start_heading: float | None, model: PivotModel,
                     backing: np.ndarray | None = None) -> np.ndarray:
    """Seconds from the start until the vehicle reaches each of `points_m` ((N, 2) metres east and north;
    the first is where it starts, stopped); `backing[i]`: leg i (to point i + 1) is driven backing up."""
    points = np.asarray(points_m, dtype=float).reshape(-1, 2)
    arrivals = np.zeros(len(points))
    if len(points) < 2:
        return arrivals
    d = np.diff(points, axis=0)
    lengths = np.hypot(d[:, 0], d[:, 1])
    back = np.zeros(len(d), dtype=bool) if backing is None else np.asarray(backing, dtype=bool)
    bearings = (np.degrees(np.arctan2(d[:, 0], d[:, 1])) + 180.0 * back) % 360.0  # where the vehicle faces
    turns = angle_between(bearings[:-1], bearings[1:])
    pivots = model.pivots(turns)
    cusps = back[:-1] != back[1:]
    stops = np.append(pivots | cusps, True)  # stopped at the end of leg i?
    pauses = np.append(np.where(pivots, model.pivot_delay_s + turns / model.pivot_rate_deg_s, 0.0)
                       + CUSP_HOLD_S * cusps, 0.0)
    t0 = 0.0 if start_heading is None else float(model.start_s(angle_between(start_heading, bearings[0])))
    arrivals[1:] = _drive(lengths, stops, pauses, t0, model.speed_m_s, model.accel_m_s2)
    return arrivals


@njit(cache=True)
def _drive(lengths: np.ndarray, stops: np.ndarray, pauses: np.ndarray, t: float, cruise: float,
           accel: float) -> np.ndarray:
    """Arrival time at the end of each leg: the speed carries over corners driven through, no faster than lets
    the vehicle stop where it must further on (ArduPilot's S-curves end every leg at rest: a short leg before
    a stop is entered slowly)."""
    n = len(lengths)
    cap = np.empty(n)  # the most speed leg i may end at
    for i in range(n - 1, -1, -1):
        cap[i] = 0.0 if stops[i] else min(cruise, math.sqrt(cap[i + 1] ** 2 + 2.0 * accel * lengths[i + 1]))
    out = np.empty(n)
    v = 0.0
    for i in range(n):
        leg_s, v = leg_time_s(lengths[i], v, cap[i], cruise, accel)
        t += leg_s
        out[i] = t
        t += pauses[i]
    return out
