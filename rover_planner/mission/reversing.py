"""Where a mission that backs up says so, for ArduPilot Rover: MAV_CMD_DO_SET_REVERSE and the cusps.

A route that backs up (a car where it cannot turn round, planning/car_lattice.py) is NAV_WAYPOINTs
like any other, each leg driven forward or tail first. ArduPilot Rover drives tail first after a
MAV_CMD_DO_SET_REVERSE with param1 1, forward again after one with param1 0 (ModeAuto::do_set_reverse),
and runs the do-commands between two waypoints once the first is reached
(AP_Mission::advance_current_nav_cmd). So the command goes right before the first waypoint of each
stretch in one gear. The first stretch gets one too, whatever its gear, in every mission of a car (a
route that never backs up says 0): the gear outlives the mission, and AUTO entered to resume a mission
keeps it (ModeAuto::init_reversed_flag resets it only when `mission.is_resume()` is false), so a
forward route uploaded after one that ended backing, or replanned while backing, would be driven tail
first. The waypoint
where the gear changes, the cusp, holds a moment (NAV_WAYPOINT param1, whole seconds): ArduPilot then
stops on it (ModeAuto::do_nav_wp) instead of cornering through a 180-degree turn.

Both mavlink/mission_protocol.py (the items uploaded) and mission/waypoint_files.py (.waypoints,
.plan) place them by this one rule.

Example:
    >>> gear_changes([True, False, False, True])   # backs up to waypoint 1, forward to 2 and 3, back to 4
    ({0: True, 1: False, 3: True}, {0, 2})
    >>> gear_changes([False, False]), gear_changes(None)   # a car going forward; a vehicle that has no gears
    (({0: False}, set()), ({}, set()))
"""

from __future__ import annotations

from collections.abc import Sequence


def gear_changes(backing: Sequence[bool] | None) -> tuple[dict[int, bool], set[int]]:
    """For a car's route whose leg to waypoint i (0: the first after the start) is driven backing up when
    `backing[i]`: before which waypoints a MAV_CMD_DO_SET_REVERSE goes, with its gear (True: reverse), and
    which waypoints hold (the gear changes after them). None (a vehicle that pivots): neither."""
    if backing is None or not len(backing):
        return {}, set()
    gears = [bool(b) for b in backing]
    commands = {i: g for i, g in enumerate(gears) if i == 0 or g != gears[i - 1]}
    return commands, {i - 1 for i in commands if i > 0}


def backing_phrase(backing: Sequence[bool] | None) -> str:
    """How a route that backs up says so on a terminal (`plan`, `upload`, `run`); '' for one that does not.

    Example:
        >>> backing_phrase([True, False, False]), backing_phrase([False]), backing_phrase(None)
        ('backs up where it cannot turn round: 1 of 3 legs', '', '')
    """
    if backing is None or not any(backing):
        return ""
    return f"backs up where it cannot turn round: {sum(map(bool, backing))} of {len(backing)} legs"
