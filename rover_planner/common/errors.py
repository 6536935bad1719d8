"""Exception classes for everything a user can get wrong or the world can refuse.

The CLI turns each of these into one line on stderr and an exit code; nothing
below the CLI prints or exits.

Example:
    >>> raise MissionError("m.yaml", "goals[0]", "[7, 99]", "outside the 10x10 map")
    Traceback (most recent call last):
    ...
    rover_planner.common.errors.MissionError: m.yaml: goals[0] = [7, 99]: outside the 10x10 map
"""

from __future__ import annotations


class RoverPlannerError(Exception):
    """Base class: a problem the user can act on, with a one-line message."""

    exit_code = 1


class InputError(RoverPlannerError):
    """Bad input: a file, a field or a value that cannot be used (exit 2)."""

    exit_code = 2

    def __init__(self, source: str, field: str | None, value: object, reason: str) -> None:
        self.source = source
        self.field = field
        self.value = value
        self.reason = reason
        shown = value not in (None, "")
        where = (f"{field} = {value}" if shown else field) if field else (f"{value}" if shown else "")
        super().__init__(f"{source}: {where}: {reason}" if where else f"{source}: {reason}")


class MissionError(InputError):
    """A mission YAML file is malformed or names impossible values."""


class MapError(InputError):
    """A map file (ASCII, ROS map_server, Moving AI) cannot be read or is too large."""


class WaypointFileError(InputError):
    """A QGC WPL 110 or QGroundControl .plan file cannot be read."""


class LogFileError(InputError):
    """An MCAP or tlog file cannot be written (unwritable path, disk full) or read."""


class PlanningError(RoverPlannerError):
    """The planner ran but could not produce a route (exit 3)."""

    exit_code = 3


class NoRouteError(PlanningError):
    """The goal cannot be reached from the start on this map."""


class PlanningLimitError(PlanningError):
    """The search hit `max_planning_time` or `max_expansions` before finishing."""


class PaperMethodStuck(PlanningError):
    """The paper's literal quadrant method dead-ended although it may be reachable."""


class LinkError(RoverPlannerError):
    """The vehicle is not there, stopped answering, or refused what we asked (exit 4)."""

    exit_code = 4


class VehicleError(LinkError):
    """No vehicle heartbeat, or a command the vehicle refused or did not acknowledge."""


class MissionTransferError(LinkError):
    """The vehicle refused a mission transfer (a named NAK, `result` its MAV_MISSION_RESULT), or went silent
    during it (`result` None)."""

    def __init__(self, text: str, result: int | None = None) -> None:
        super().__init__(text)
        self.result = result


class LinkLostError(LinkError):
    """No heartbeat for longer than the link timeout, or the simulator exited."""
