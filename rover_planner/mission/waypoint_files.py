"""Mission waypoint files for ground control stations: QGC WPL 110 text and QGroundControl `.plan` JSON.

Both formats describe the same ArduPilot mission: item 0 is home (absolute altitude),
followed by one MAV_CMD_NAV_WAYPOINT per route turning point (altitude relative to home). A route
that backs up (a car where it cannot turn round) also has a MAV_CMD_DO_SET_REVERSE before each
stretch in one gear and a hold time on each waypoint where the gear changes (mission/reversing.py);
read back, those give the same route and gears.

QGC WPL 110 (`.waypoints` / `.txt`), as read by pymavlink `MAVWPLoader.load` (what
MAVProxy `wp load` calls) and QGroundControl `MissionItem::load(QTextStream&)`:

- line 1 is exactly `QGC WPL 110`; every following line is one item of 12 TAB-separated
  columns INDEX CURRENT_WP COORD_FRAME COMMAND PARAM1..PARAM4 X/LAT Y/LON Z/ALT AUTOCONTINUE.
  QGC splits on "\\t" only and rejects the whole file on any other line (no comments,
  no blank lines), so the writer emits nothing else.
- row 0 is home: frame 0 (MAV_FRAME_GLOBAL), command 16, current 1 (as in the
  mavlink.io file-format example); route rows: current 0, frame 3
  (MAV_FRAME_GLOBAL_RELATIVE_ALT), command 16, autocontinue 1.
- pymavlink's own `save` uses `%f` (1e-6 deg, ~11 cm); we write lat/lon with 8 decimals
  so the 1e-7 deg resolution of MISSION_ITEM_INT survives.

The reader is a little more lenient than QGC where pymavlink is (blank lines, `#` comment
lines, any whitespace between columns, a Mission Planner home row with command 0) and strict
about everything that would change the route.

Example:
    >>> import pathlib, tempfile
    >>> mission = WaypointMission(GeoPoint(52.0, 4.0, 3.5), [GeoPoint(52.0001, 4.0002, 0.0)])
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "route.waypoints"
    >>> write_waypoint_file(path, mission)
    >>> header, home_row, route_row = path.read_text().splitlines()
    >>> header, home_row.split("\\t")[:4], home_row.split("\\t")[8:]
    ('QGC WPL 110', ['0', '1', '0', '16'], ['52.00000000', '4.00000000', '3.500000', '1'])
    >>> read_waypoint_file(path) == mission
    True
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rover_planner.common.errors import WaypointFileError
from rover_planner.mission.geo import GeoPoint
from rover_planner.mission.reversing import gear_changes
from rover_planner.planning.travel_time import CUSP_HOLD_S

__all__ = [
    "WaypointMission",
    "check_waypoint_path",
    "read_plan",
    "read_waypoint_file",
    "read_wpl",
    "write_plan",
    "write_waypoint_file",
    "write_wpl",
]

WPL_HEADER = "QGC WPL 110"
WPL_SUFFIXES = (".waypoints", ".txt")
PLAN_SUFFIXES = (".plan",)

# MAVLink enum values (common.xml); spelled out so this module does not need pymavlink.
MAV_FRAME_GLOBAL = 0
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_DO_SET_REVERSE = 194
# A do-command has no position: GCSs write it in the mission frame, some in a global one.
_DO_FRAMES = (MAV_FRAME_GLOBAL, MAV_FRAME_MISSION, MAV_FRAME_GLOBAL_RELATIVE_ALT)
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_TYPE_GROUND_ROVER = 10

# QGroundControlQmlGlobal::AltMode: 0 Mixed, 1 Relative, 2 Absolute, ...
_QGC_ALTITUDE_MODE_RELATIVE = 1
# Versions QGC accepts on load: PlanMasterController (1), MissionController (2),
# GeoFenceController and RallyPointController (2).
_PLAN_FILE_VERSION = 1
_MISSION_VERSION = 2
_GEOFENCE_VERSION = 2
_RALLY_VERSION = 2

_WPL_COLUMNS = (
    "INDEX",
    "CURRENT_WP",
    "COORD_FRAME",
    "COMMAND",
    "PARAM1",
    "PARAM2",
    "PARAM3",
    "PARAM4",
    "X/LAT",
    "Y/LON",
    "Z/ALT",
    "AUTOCONTINUE",
)


@dataclass(frozen=True)
class WaypointMission:
    """An ArduPilot mission: home plus route turning points.

    `home.alt` is absolute (AMSL) as ArduPilot stores home; every waypoint's `alt` is
    relative to home, which is what frame 3 means and what a ground rover wants (0.0).

    Example:
        >>> m = WaypointMission(GeoPoint(52.0, 4.0, 3.5), [GeoPoint(52.0001, 4.0002)])
        >>> len(m.waypoints)
        1
    """

    home: GeoPoint  # ArduPilot home (mission item 0)
    waypoints: list[GeoPoint]  # route turning points, alt relative to home
    backing: list[bool] | None = None  # per waypoint: the leg to it is driven backing up; None: none is


# --------------------------------------------------------------------------- dispatch


def write_waypoint_file(path: str | Path, mission: WaypointMission, cruise_speed_m_s: float = 2.0) -> None:
    """Write `mission` in the format named by the suffix: `.waypoints`/`.txt` -> WPL, `.plan` -> plan.

    `cruise_speed_m_s` is only stored in `.plan` files (WPL has no place for it).

    Example:
        >>> try:
        ...     write_waypoint_file("route.kml", WaypointMission(GeoPoint(52.0, 4.0), []))
        ... except WaypointFileError as e:
        ...     print(e.value, e.reason.split(";")[0])
        '.kml' unknown waypoint file type
    """
    kind = _kind(path)
    if kind == "wpl":
        write_wpl(path, mission)
    else:
        write_plan(path, mission, cruise_speed_m_s)


def read_waypoint_file(path: str | Path) -> WaypointMission:
    """Read a `.waypoints`/`.txt` (QGC WPL 110) or `.plan` (QGroundControl) mission file.

    Example:
        >>> read_waypoint_file("does-not-exist.plan")
        Traceback (most recent call last):
        ...
        rover_planner.common.errors.WaypointFileError: does-not-exist.plan: file not found
    """
    return read_wpl(path) if _kind(path) == "wpl" else read_plan(path)


def check_waypoint_path(path: str | Path) -> None:
    """Raise WaypointFileError now if `path` has an unknown suffix or its folder is missing.

    Example:
        >>> check_waypoint_path("route.plan")
        >>> try:
        ...     check_waypoint_path("/no/such/folder/route.plan")
        ... except WaypointFileError as e:
        ...     print(e.reason)
        cannot write: folder /no/such/folder does not exist
    """
    _kind(path)
    folder = Path(path).resolve().parent
    if not folder.is_dir():
        raise WaypointFileError(str(path), None, "", f"cannot write: folder {Path(path).parent} does not exist")


def _kind(path: str | Path) -> str:
    suffix = Path(path).suffix.lower()
    if suffix in WPL_SUFFIXES:
        return "wpl"
    if suffix in PLAN_SUFFIXES:
        return "plan"
    raise WaypointFileError(
        str(path),
        None,
        repr(suffix),
        "unknown waypoint file type; use .waypoints or .txt (QGC WPL 110) or .plan (QGroundControl)",
    )


# --------------------------------------------------------------------------- QGC WPL 110


def write_wpl(path: str | Path, mission: WaypointMission) -> None:
    """Write `mission` as a QGC WPL 110 file that QGroundControl and MAVProxy `wp load` accept.

    Example:
        >>> import pathlib, tempfile
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "m.waypoints"
        >>> write_wpl(p, WaypointMission(GeoPoint(52.0, 4.0, 3.5), [GeoPoint(52.0001, 4.0002)]))
        >>> p.read_text().splitlines()[2].split("\\t")[:4]
        ['1', '0', '3', '16']
    """
    source = str(path)
    _check_mission(source, mission)
    rows = [WPL_HEADER]
    rows.append(_wpl_row(0, current=1, frame=MAV_FRAME_GLOBAL, point=mission.home))
    commands, cusps = gear_changes(mission.backing)
    for i, point in enumerate(mission.waypoints):
        if i in commands:
            rows.append(_wpl_row(len(rows) - 1, 0, MAV_FRAME_MISSION, GeoPoint(0.0, 0.0, 0.0),
                                 MAV_CMD_DO_SET_REVERSE, float(commands[i])))
        rows.append(_wpl_row(len(rows) - 1, current=0, frame=MAV_FRAME_GLOBAL_RELATIVE_ALT, point=point,
                             param1=CUSP_HOLD_S if i in cusps else 0.0))
    _write_text(source, "\n".join(rows) + "\n")


def _wpl_row(seq: int, current: int, frame: int, point: GeoPoint, command: int = MAV_CMD_NAV_WAYPOINT,
             param1: float = 0.0) -> str:
    # params 2-4 of NAV_WAYPOINT (acceptance radius, pass radius, yaw) stay 0 = "use the vehicle
    # defaults"; param1 is its hold time; the %f width matches what pymavlink writes.
    return (
        f"{seq}\t{current}\t{frame}\t{command}\t"
        f"{param1:f}\t{0.0:f}\t{0.0:f}\t{0.0:f}\t"
        f"{point.lat:.8f}\t{point.lon:.8f}\t{point.alt:.6f}\t1"
    )


def read_wpl(path: str | Path) -> WaypointMission:
    """Read a QGC WPL 110 file whose items are MAV_CMD_NAV_WAYPOINT and MAV_CMD_DO_SET_REVERSE.

    Row 0 must be home (frame 0); every other row a frame-3 waypoint with autocontinue 1, or a
    DO_SET_REVERSE (param1 0 or 1) that sets the gear of the legs after it. A waypoint's PARAM1..PARAM4
    (hold time, radii, yaw) must be numbers but are not kept (the holds where the gear changes are
    written again from the gears).

    Example:
        >>> import pathlib, tempfile
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "m.waypoints"
        >>> _ = p.write_text("QGC WPL 110\\n0\\t0\\t0\\t16\\t0\\t0\\t0\\t0\\t52.0\\t4.0\\t3.5\\t1\\n")
        >>> read_wpl(p)
        WaypointMission(home=GeoPoint(lat=52.0, lon=4.0, alt=3.5), waypoints=[], backing=None)
    """
    source = str(path)
    lines = _read_text(source).splitlines()
    first = lines[0].strip() if lines else ""
    if first != WPL_HEADER:
        reason = "file is empty" if not lines else "not a QGC WPL 110 waypoint file"
        raise WaypointFileError(
            source, "line 1", repr(first), f"{reason}; the first line must be {WPL_HEADER!r}"
        )

    home: GeoPoint | None = None
    waypoints: list[GeoPoint] = []
    gears = _Gears()
    seq = 0
    for lineno, raw in enumerate(lines[1:], start=2):
        text = raw.strip()
        if not text or text.startswith("#"):
            continue  # pymavlink skips these too, so hand-edited MAVProxy files still load
        command, param1, point = _parse_wpl_row(source, lineno, text, seq=seq)
        seq += 1
        if command == MAV_CMD_DO_SET_REVERSE:
            gears.set(source, f"line {lineno} PARAM1", param1)
        elif home is None:
            home = point
        else:
            waypoints.append(point)
            gears.waypoint()

    if home is None:
        raise WaypointFileError(
            source, None, "", "no mission items; row 0 (home) is required after the header"
        )
    return WaypointMission(home=home, waypoints=waypoints, backing=gears.backing())


class _Gears:
    """The gear each waypoint's leg is driven in, as the DO_SET_REVERSE items before it set it."""

    def __init__(self) -> None:
        self.reverse = False
        self.said = False
        self.legs: list[bool] = []

    def set(self, source: str, where: str, param1: float) -> None:
        if param1 not in (0.0, 1.0):
            raise WaypointFileError(source, where, param1, "MAV_CMD_DO_SET_REVERSE takes 0 (forward) or 1 (reverse)")
        self.reverse, self.said = param1 == 1.0, True

    def waypoint(self) -> None:
        self.legs.append(self.reverse)

    def backing(self) -> list[bool] | None:
        return self.legs if self.said else None


def _parse_wpl_row(source: str, lineno: int, text: str, seq: int) -> tuple[int, float, GeoPoint]:
    where = f"line {lineno}"
    cells = text.split()
    if len(cells) != len(_WPL_COLUMNS):
        raise WaypointFileError(
            source,
            where,
            f"{len(cells)} columns",
            f"expected {len(_WPL_COLUMNS)} tab-separated columns: {' '.join(_WPL_COLUMNS)}",
        )
    values = dict(zip(_WPL_COLUMNS, cells, strict=True))

    def integer(column: str) -> int:
        try:
            return int(values[column])
        except ValueError:
            raise WaypointFileError(
                source, f"{where} {column}", repr(values[column]), "not an integer"
            ) from None

    def number(column: str) -> float:
        try:
            return float(values[column])
        except ValueError:
            raise WaypointFileError(
                source, f"{where} {column}", repr(values[column]), "not a number"
            ) from None

    index = integer("INDEX")
    if index != seq:
        raise WaypointFileError(
            source,
            f"{where} INDEX",
            index,
            f"expected {seq}: items must be numbered 0, 1, 2, ... in file order",
        )
    current = integer("CURRENT_WP")
    if current not in (0, 1):
        raise WaypointFileError(source, f"{where} CURRENT_WP", current, "must be 0 or 1")

    command = integer("COMMAND")
    # pymavlink treats command 0 on row 0 as Mission Planner's home placeholder for NAV_WAYPOINT.
    home_placeholder = seq == 0 and command == 0
    frame = integer("COORD_FRAME")
    if command == MAV_CMD_DO_SET_REVERSE and seq > 0:
        _check_do_frame(source, f"{where} COORD_FRAME", frame)
        return command, number("PARAM1"), GeoPoint(0.0, 0.0, 0.0)
    if command != MAV_CMD_NAV_WAYPOINT and not home_placeholder:
        raise WaypointFileError(
            source,
            f"{where} COMMAND",
            command,
            f"unsupported command; only {MAV_CMD_NAV_WAYPOINT} (MAV_CMD_NAV_WAYPOINT) and "
            f"{MAV_CMD_DO_SET_REVERSE} (MAV_CMD_DO_SET_REVERSE) are supported",
        )

    if seq == 0 and frame != MAV_FRAME_GLOBAL:
        raise WaypointFileError(
            source,
            f"{where} COORD_FRAME",
            frame,
            f"home (row 0) must use frame {MAV_FRAME_GLOBAL} (MAV_FRAME_GLOBAL, altitude above sea level)",
        )
    if seq > 0 and frame != MAV_FRAME_GLOBAL_RELATIVE_ALT:
        raise WaypointFileError(
            source,
            f"{where} COORD_FRAME",
            frame,
            f"waypoints must use frame {MAV_FRAME_GLOBAL_RELATIVE_ALT} (MAV_FRAME_GLOBAL_RELATIVE_ALT)",
        )

    autocontinue = integer("AUTOCONTINUE")
    if autocontinue not in (0, 1):
        raise WaypointFileError(source, f"{where} AUTOCONTINUE", autocontinue, "must be 0 or 1")
    if seq > 0 and autocontinue != 1:
        # autocontinue 0 makes the rover stop at this waypoint, which WaypointMission cannot express.
        raise WaypointFileError(
            source, f"{where} AUTOCONTINUE", autocontinue, "waypoints must have autocontinue 1"
        )

    for column in ("PARAM1", "PARAM2", "PARAM3", "PARAM4"):
        number(column)
    lat, lon, alt = number("X/LAT"), number("Y/LON"), number("Z/ALT")
    _check_point(source, (f"{where} X/LAT", f"{where} Y/LON", f"{where} Z/ALT"), (lat, lon, alt))
    return command, number("PARAM1"), GeoPoint(lat, lon, alt)


# --------------------------------------------------------------------------- QGroundControl .plan


def write_plan(path: str | Path, mission: WaypointMission, cruise_speed_m_s: float = 2.0) -> None:
    """Write `mission` as a QGroundControl `.plan` file for an ArduPilot rover.

    Example:
        >>> import json, pathlib, tempfile
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "m.plan"
        >>> write_plan(p, WaypointMission(GeoPoint(52.0, 4.0, 3.5), [GeoPoint(52.0001, 4.0002)]))
        >>> json.loads(p.read_text())["mission"]["items"][0]["params"]
        [0, 0, 0, 0, 52.0001, 4.0002, 0.0]
    """
    source = str(path)
    _check_mission(source, mission)
    if not (math.isfinite(cruise_speed_m_s) and cruise_speed_m_s > 0):
        raise WaypointFileError(
            source, "cruise_speed_m_s", cruise_speed_m_s, "must be a positive number of m/s"
        )

    items: list[dict[str, Any]] = []
    commands, cusps = gear_changes(mission.backing)
    for i, p in enumerate(mission.waypoints):
        if i in commands:
            # A command without a position: QGC saves no altitude keys for it (SimpleMissionItem::save).
            items.append({"autoContinue": True, "command": MAV_CMD_DO_SET_REVERSE, "doJumpId": len(items) + 1,
                          "frame": MAV_FRAME_MISSION, "params": [int(commands[i]), 0, 0, 0, 0, 0, 0],
                          "type": "SimpleItem"})
        items.append({
            "AMSLAltAboveTerrain": None,  # QGC writes NaN (unknown terrain) as null
            "Altitude": p.alt,
            "AltitudeMode": _QGC_ALTITUDE_MODE_RELATIVE,
            "autoContinue": True,
            "command": MAV_CMD_NAV_WAYPOINT,
            "doJumpId": len(items) + 1,  # QGC saves the sequence number here; home is 0
            "frame": MAV_FRAME_GLOBAL_RELATIVE_ALT,
            "params": [CUSP_HOLD_S if i in cusps else 0, 0, 0, 0, p.lat, p.lon, p.alt],
            "type": "SimpleItem",
        })
    plan = {
        "fileType": "Plan",
        "geoFence": {"circles": [], "polygons": [], "version": _GEOFENCE_VERSION},
        "groundStation": "QGroundControl",
        "mission": {
            "cruiseSpeed": cruise_speed_m_s,
            "firmwareType": MAV_AUTOPILOT_ARDUPILOTMEGA,
            "globalPlanAltitudeMode": _QGC_ALTITUDE_MODE_RELATIVE,
            # QGC only uses hoverSpeed for multirotors; a rover has one speed.
            "hoverSpeed": cruise_speed_m_s,
            "items": items,
            "plannedHomePosition": [mission.home.lat, mission.home.lon, mission.home.alt],
            "vehicleType": MAV_TYPE_GROUND_ROVER,
            "version": _MISSION_VERSION,
        },
        "rallyPoints": {"points": [], "version": _RALLY_VERSION},
        "version": _PLAN_FILE_VERSION,
    }
    # allow_nan=False: a bare NaN token is not JSON and QGC would refuse the whole file.
    _write_text(source, json.dumps(plan, indent=4, allow_nan=False) + "\n")


def read_plan(path: str | Path) -> WaypointMission:
    """Read a QGroundControl `.plan` file whose mission items are MAV_CMD_NAV_WAYPOINT and
    MAV_CMD_DO_SET_REVERSE.

    Checks the keys QGC itself requires, then that every item is a frame-3 NAV_WAYPOINT
    SimpleItem with autoContinue true, or a DO_SET_REVERSE (params[0] 0 or 1) that sets the gear of
    the legs after it. A waypoint's params 1-4 must be numbers or null but are not kept.

    Example:
        >>> import pathlib, tempfile
        >>> p = pathlib.Path(tempfile.mkdtemp()) / "m.plan"
        >>> _ = p.write_text('{"fileType": "Mission"}')
        >>> try:
        ...     read_plan(p)
        ... except WaypointFileError as e:
        ...     print(e.field, e.value)
        fileType 'Mission'
    """
    source = str(path)
    text = _read_text(source)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        bad_line = text.splitlines()[e.lineno - 1].strip() if text.strip() else ""
        raise WaypointFileError(
            source, f"line {e.lineno} column {e.colno}", repr(bad_line[:60]), f"malformed JSON: {e.msg}"
        ) from None

    plan = _obj(source, "(top level)", doc)
    file_type = plan.get("fileType")
    if file_type != "Plan":
        raise WaypointFileError(
            source, "fileType", repr(file_type), 'not a QGroundControl plan; expected "Plan"'
        )
    _require_version(source, "version", plan.get("version"), _PLAN_FILE_VERSION)
    if not isinstance(plan.get("groundStation"), str):
        # QGC's validateExternalQGCJsonFile refuses plans without it.
        raise WaypointFileError(source, "groundStation", repr(plan.get("groundStation")), "must be a string")
    for key in ("geoFence", "rallyPoints"):
        _obj(source, key, plan.get(key))

    mission = _obj(source, "mission", plan.get("mission"))
    _require_version(source, "mission.version", mission.get("version"), _MISSION_VERSION)
    _num(source, "mission.firmwareType", mission.get("firmwareType"))

    home_value = mission.get("plannedHomePosition")
    if not (isinstance(home_value, list) and len(home_value) == 3):
        raise WaypointFileError(
            source,
            "mission.plannedHomePosition",
            _short(home_value),
            "must be [latitude, longitude, altitude]",
        )
    lat, lon, alt = (_num(source, "mission.plannedHomePosition", v) for v in home_value)
    key = "mission.plannedHomePosition"
    _check_point(source, (f"{key}[0]", f"{key}[1]", f"{key}[2]"), (lat, lon, alt))
    home = GeoPoint(lat, lon, alt)

    items = mission.get("items")
    if not isinstance(items, list):
        raise WaypointFileError(source, "mission.items", _short(items), "must be a list of mission items")
    waypoints: list[GeoPoint] = []
    gears = _Gears()
    for i, item in enumerate(items):
        where = f"mission.items[{i}]"
        point = _parse_plan_item(source, where, item)
        if point is None:
            gears.set(source, f"{where}.params[0]", _num(source, f"{where}.params[0]", item["params"][0]))
        else:
            waypoints.append(point)
            gears.waypoint()
    return WaypointMission(home=home, waypoints=waypoints, backing=gears.backing())


def _parse_plan_item(source: str, where: str, value: object) -> GeoPoint | None:
    """A waypoint's position; None for a DO_SET_REVERSE (its params checked to be a list)."""
    item = _obj(source, where, value)
    if item.get("type") != "SimpleItem":
        raise WaypointFileError(
            source,
            f"{where}.type",
            repr(item.get("type")),
            'only "SimpleItem" is supported (survey, corridor and other complex items are not)',
        )
    command = _integer(source, f"{where}.command", item.get("command"))
    if command == MAV_CMD_DO_SET_REVERSE:
        _check_do_frame(source, f"{where}.frame", _integer(source, f"{where}.frame", item.get("frame")))
        if not (isinstance(item.get("params"), list) and len(item["params"]) == 7):
            raise WaypointFileError(source, f"{where}.params", _short(item.get("params")), "must be 7 values")
        return None
    if command != MAV_CMD_NAV_WAYPOINT:
        raise WaypointFileError(
            source,
            f"{where}.command",
            command,
            f"unsupported command; only {MAV_CMD_NAV_WAYPOINT} (MAV_CMD_NAV_WAYPOINT) and "
            f"{MAV_CMD_DO_SET_REVERSE} (MAV_CMD_DO_SET_REVERSE) are supported",
        )
    frame = _integer(source, f"{where}.frame", item.get("frame"))
    if frame != MAV_FRAME_GLOBAL_RELATIVE_ALT:
        raise WaypointFileError(
            source,
            f"{where}.frame",
            frame,
            f"waypoints must use frame {MAV_FRAME_GLOBAL_RELATIVE_ALT} (MAV_FRAME_GLOBAL_RELATIVE_ALT)",
        )
    auto = item.get("autoContinue")
    if auto is not True:
        reason = (
            "must be true or false" if not isinstance(auto, bool) else "waypoints must have autoContinue true"
        )
        raise WaypointFileError(source, f"{where}.autoContinue", _short(auto), reason)

    params = item.get("params")
    if not (isinstance(params, list) and len(params) == 7):
        raise WaypointFileError(
            source,
            f"{where}.params",
            _short(params),
            "must be 7 values: param1..param4, latitude, longitude, altitude",
        )
    for p in params[:4]:
        if p is not None:  # QGC writes NaN ("leave unchanged", e.g. yaw) as null
            _num(source, f"{where}.params", p)
    lat, lon, alt = (_num(source, f"{where}.params", v) for v in params[4:])
    _check_point(source, (f"{where}.params[4]", f"{where}.params[5]", f"{where}.params[6]"), (lat, lon, alt))
    return GeoPoint(lat, lon, alt)


# --------------------------------------------------------------------------- shared helpers


def _obj(source: str, where: str, value: object) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise WaypointFileError(source, where, _short(value), "must be a JSON object")
    return value


def _num(source: str, where: str, value: object) -> float:
    # bool is an int subclass in Python, but `true` is not a number in JSON or to QGC.
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise WaypointFileError(source, where, _short(value), "not a number")
    return float(value)


def _integer(source: str, where: str, value: object) -> int:
    number = _num(source, where, value)
    if not number.is_integer():
        raise WaypointFileError(source, where, _short(value), "not an integer")
    return int(number)


def _require_version(source: str, where: str, value: object, expected: int) -> None:
    if isinstance(value, bool) or value != expected:
        raise WaypointFileError(
            source, where, _short(value), f"unsupported version; QGroundControl writes {expected}"
        )


def _short(value: object) -> str:
    text = json.dumps(value) if isinstance(value, dict | list | str | bool | None) else repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _check_point(source: str, names: tuple[str, str, str], coords: tuple[float, float, float]) -> None:
    """Raise naming the offending field unless `coords` is a real (lat, lon, alt) position."""
    (lat_name, lon_name, alt_name), (lat, lon, alt) = names, coords
    if not (math.isfinite(lat) and -90.0 <= lat <= 90.0):
        raise WaypointFileError(source, lat_name, lat, "latitude must be between -90 and 90 degrees")
    if not (math.isfinite(lon) and -180.0 <= lon <= 180.0):
        raise WaypointFileError(source, lon_name, lon, "longitude must be between -180 and 180 degrees")
    if not math.isfinite(alt):
        raise WaypointFileError(source, alt_name, alt, "altitude must be a finite number of metres")


def _check_do_frame(source: str, where: str, frame: int) -> None:
    if frame not in _DO_FRAMES:
        raise WaypointFileError(source, where, frame,
                                f"a do-command must use frame {MAV_FRAME_MISSION} (MAV_FRAME_MISSION)")


def _check_mission(source: str, mission: WaypointMission) -> None:
    # Checked before writing so a bad value never produces a file a GCS would half-load.
    _check_point(source, ("home.lat", "home.lon", "home.alt"), _coords(mission.home))
    for i, p in enumerate(mission.waypoints):
        _check_point(
            source, (f"waypoints[{i}].lat", f"waypoints[{i}].lon", f"waypoints[{i}].alt"), _coords(p)
        )


def _coords(p: GeoPoint) -> tuple[float, float, float]:
    return float(p.lat), float(p.lon), float(p.alt)


def _read_text(source: str) -> str:
    try:
        # utf-8-sig: Windows editors may prepend a BOM, which would otherwise break the header check.
        with open(source, encoding="utf-8-sig") as f:
            return f.read()
    except FileNotFoundError:
        raise WaypointFileError(source, None, "", "file not found") from None
    except UnicodeDecodeError as e:
        raise WaypointFileError(source, None, "", f"not a text file (byte {e.start} is not UTF-8)") from None
    except OSError as e:
        raise WaypointFileError(source, None, "", f"cannot read: {e.strerror or e}") from None


def _write_text(source: str, text: str) -> None:
    try:
        # newline="\n": the same bytes on every OS, which QGC, MAVProxy and Mission Planner all accept.
        with open(source, "w", encoding="utf-8", newline="\n") as f:
            f.write(text)
    except OSError as e:
        raise WaypointFileError(source, None, "", f"cannot write: {e.strerror or e}") from None
