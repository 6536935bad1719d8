"""The MAVLink parameter protocol, ground-station side: read named parameters from the vehicle.

PARAM_REQUEST_READ by name (param_index -1), answered by PARAM_VALUE with that param_id;
a request whose answer does not come within the timeout is sent again, a few times.
What the vehicle does not answer is left out of the result, so a vehicle without the
parameter (not an ArduPilot Rover) is told apart from one that answered.

Example (against a running vehicle):
    read_params(conn, vehicle, ["WP_RADIUS", "WP_PIVOT_ANGLE"])  ->  {"WP_RADIUS": 2.0, "WP_PIVOT_ANGLE": 60.0}
"""

from __future__ import annotations

from typing import Any

from rover_planner.mavlink.lockstep import link_clock, recv
from rover_planner.mavlink.vehicle_commands import ACK_TIMEOUT_S, RETRIES, Vehicle


def read_params(conn: Any, vehicle: Vehicle, names: list[str], timeout_s: float = ACK_TIMEOUT_S,
                retries: int = RETRIES) -> dict[str, float]:
    """The vehicle's values of `names` (those it answered for). All are asked at once; the unanswered are
    asked again, round after round, while a round brings answers (a lossy link) or none came yet (a vehicle
    still starting), `retries` rounds at most: a name that a whole round leaves unanswered while others are
    answered is one the vehicle does not have."""
    values: dict[str, float] = {}
    clock = link_clock(conn)
    for _ in range(retries):
        missing = [n for n in names if n not in values]
        before = len(values)
        for name in missing:
            conn.mav.param_request_read_send(vehicle.sysid, vehicle.compid, name.encode(), -1)
        deadline = clock() + timeout_s
        while any(n not in values for n in missing) and clock() < deadline:
            msg = recv(conn, ["PARAM_VALUE"], deadline - clock(), lambda m: m.get_srcSystem() == vehicle.sysid)
            if msg is not None:
                values.setdefault(msg.param_id, float(msg.param_value))
        if len(values) == len(names) or (values and len(values) == before):
            break
    return {n: values[n] for n in names if n in values}
