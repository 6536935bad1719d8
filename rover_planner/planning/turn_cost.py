"""The turn cost grounded in the rover: metres of driving that one 90-degree pivot costs.

An ArduPilot Rover that pivots decelerates to a stop, waits WP_PIVOT_DELAY,
rotates in place at WP_PIVOT_RATE and accelerates again. Against driving on at
WP_SPEED v with acceleration a, the stop and restart lose v / a seconds (the
ramps cover v^2 / a metres, which cruising covers in v / a of the 2 v / a they
take), and the rotation adds 90 / rate. Multiplying the lost time by v turns it
into metres, so that minimising `length + turn_cost * turns` minimises travel time.

Example:
    >>> auto_turn_cost_m(speed_m_s=2.0, accel_m_s2=1.0, pivot_rate_deg_s=60.0, pivot_delay_s=0.0)
    7.0
"""

from __future__ import annotations


def pivot_time_lost_s(speed_m_s: float, accel_m_s2: float, pivot_rate_deg_s: float, pivot_delay_s: float) -> float:
    """Seconds one 90-degree pivot adds to a route driven at `speed_m_s`."""
    return speed_m_s / accel_m_s2 + pivot_delay_s + 90.0 / pivot_rate_deg_s


def auto_turn_cost_m(speed_m_s: float, accel_m_s2: float, pivot_rate_deg_s: float, pivot_delay_s: float) -> float:
    """Distance the rover would have driven in the time a 90-degree pivot turn costs."""
    return speed_m_s * pivot_time_lost_s(speed_m_s, accel_m_s2, pivot_rate_deg_s, pivot_delay_s)
