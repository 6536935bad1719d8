"""Mission files: YAML naming a map, a geo-reference, a start pose, goals and settings.

Loading is strict: an unknown field, a wrong type, a missing file, or a start or
goal off the map or inside an obstacle raises MissionError (or MapError) naming
the file, the field and the value. The format is documented in docs/missions.md.

Example:
    >>> m = parse_mission('''
    ... origin: {lat: 52.0, lon: 4.37}
    ... map: {size: [10, 10], resolution: 1.0, obstacles: [{segment: [[2, 5], [6, 5]]}]}
    ... start: [0, 0]
    ... goal: [7, 6]
    ... ''', "inline.yaml")
    >>> m.grid.width, m.goals, m.planner.algorithm, int(m.grid.blocked.sum())
    (10, [(7, 6)], 'amended', 5)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rover_planner.common.errors import InputError, MissionError
from rover_planner.mission.geo import GeoPoint
from rover_planner.mission.map_files import load_movingai, load_ros_map, parse_ascii
from rover_planner.planning.grid import MAX_CELLS, GridMap
from rover_planner.planning.settings import ALGORITHMS, STEERINGS, PlannerSettings, VehicleSettings
from rover_planner.planning.shapes import circle_mask, polygon_mask, rect_mask, segment_mask
from rover_planner.planning.turn_cost import COSTS

Cell = tuple[int, int]


@dataclass(frozen=True)
class FleetVehicle:
    """One rover of a fleet mission (`vehicles:`): its name, MAVLink system id, start pose, goals and settings."""

    name: str
    sysid: int
    start: Cell
    start_heading: float | None
    goals: list[Cell]
    vehicle: VehicleSettings


@dataclass(frozen=True)
class Mission:
    """A loaded, validated mission. `grid` is what the planner knows, `world` the ground truth. A fleet
    mission (`vehicles:`) lists its rovers in `fleet`; `start`, `start_heading`, `goals` and `vehicle` are then
    the first rover's."""

    source: str
    name: str
    origin: GeoPoint
    grid: GridMap
    world: GridMap
    start: Cell
    start_heading: float | None
    goals: list[Cell]
    planner: PlannerSettings = field(default_factory=PlannerSettings)
    vehicle: VehicleSettings = field(default_factory=VehicleSettings)
    files: list[Path] = field(default_factory=list)
    fleet: list[FleetVehicle] = field(default_factory=list)

    def rover(self, i: int) -> Mission:
        """The mission as rover `i` of its fleet drives it: that rover's start pose, goals and vehicle settings
        (a mission without `vehicles:` is its own rover 0)."""
        if not self.fleet:
            return self
        r = self.fleet[i]
        return replace(self, start=r.start, start_heading=r.start_heading, goals=list(r.goals), vehicle=r.vehicle)


class _Reader:
    """Typed access to a YAML mapping that names the file and dotted field in every error (`error`: the
    class raised; sweep specs read with it too, as `FieldReader`)."""

    error: type[InputError] = MissionError

    def __init__(self, source: str, data: Any, where: str, allowed: set[str]) -> None:
        self.source = source
        self.where = where
        if not isinstance(data, dict):
            raise self.error(source, where or None, _show(data), "must be a mapping")
        for key in data:
            if key not in allowed:
                raise self.error(source, self.at(str(key)), _show(data[key]),
                                 f"unknown field; expected one of {', '.join(sorted(allowed))}")
        self.data = data

    def at(self, key: str) -> str:
        return f"{self.where}.{key}" if self.where else key

    def fail(self, key: str, reason: str) -> InputError:
        return self.error(self.source, self.at(key), _show(self.data.get(key)), reason)

    def has(self, key: str) -> bool:
        return key in self.data

    def number(self, key: str, default: float | None = None, *, lo: float | None = None,
               hi: float | None = None, positive: bool = False) -> float:
        value = self.data.get(key, default)
        if value is None:
            raise self.fail(key, "is required")
        if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
            raise self.fail(key, "must be a number")
        if positive and value <= 0:
            raise self.fail(key, "must be > 0")
        if lo is not None and hi is not None and not lo <= value <= hi:
            raise self.fail(key, f"must be between {lo:g} and {hi:g}")
        if lo is not None and value < lo:
            raise self.fail(key, f"must be >= {lo:g}")
        return float(value)

    def integer(self, key: str, default: int, *, choices: tuple[int, ...] | None = None, lo: int = 1) -> int:
        value = self.data.get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            hint = " (YAML reads 5e7 as text: write 50000000)" if isinstance(value, str) else ""
            raise self.fail(key, "must be a whole number" + hint)
        if choices and value not in choices:
            raise self.fail(key, f"must be one of {', '.join(map(str, choices))}")
        if value < lo:
            raise self.fail(key, f"must be >= {lo}")
        return value

    def text(self, key: str, default: str | None = None, *, choices: tuple[str, ...] | None = None) -> str:
        value = self.data.get(key, default)
        if not isinstance(value, str):
            raise self.fail(key, "must be a string" if key in self.data else "is required")
        if choices and value not in choices:
            raise self.fail(key, f"must be one of {', '.join(choices)}")
        return value

    def flag(self, key: str, default: bool) -> bool:
        value = self.data.get(key, default)
        if not isinstance(value, bool):
            raise self.fail(key, "must be true or false")
        return value

    def sub(self, key: str, allowed: set[str]) -> _Reader:
        return _Reader(self.source, self.data.get(key, {}), self.at(key), allowed)


FieldReader = _Reader


def _show(value: Any) -> str:
    if value is None:
        return ""
    text = repr(value) if isinstance(value, str) else str(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _points(r: _Reader, key: str, value: Any, count: int | None) -> list[tuple[float, float]]:
    ok = isinstance(value, list) and (count is None or len(value) == count) and all(
        isinstance(p, list) and len(p) == 2
        and all(isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v) for v in p)
        for p in value
    )
    if not ok:
        n = "a point" if count == 1 else f"{count} points" if count else "a list of points"
        raise MissionError(r.source, key, _show(value[0] if count == 1 and isinstance(value, list) else value),
                           f"must be {n} [x, y] of finite numbers, in cells")
    return [(float(x), float(y)) for x, y in value]


def _obstacle_mask(r: _Reader, items: Any, shape: tuple[int, int], where: str) -> np.ndarray:
    if not isinstance(items, list):
        raise MissionError(r.source, where, _show(items), "must be a list of shapes")
    mask = np.zeros(shape, dtype=bool)
    for i, item in enumerate(items):
        at = f"{where}[{i}]"
        if not (isinstance(item, dict) and len(item) == 1):
            raise MissionError(r.source, at, _show(item), "must be one of {segment: ..}, {rect: ..}, {polygon: ..}, "
                               "{circle: {center: [x, y], radius: r}}")
        (kind, value), = item.items()
        key = f"{at}.{kind}"
        if kind == "segment":
            mask |= segment_mask(shape, *_points(r, key, value, 2))
        elif kind == "rect":
            mask |= rect_mask(shape, *_points(r, key, value, 2))
        elif kind == "polygon":
            pts = _points(r, key, value, None)
            if len(pts) < 3:
                raise MissionError(r.source, key, _show(value), "a polygon needs at least 3 points")
            mask |= polygon_mask(shape, pts)
        elif kind == "circle":
            c = _Reader(r.source, value, key, {"center", "radius"})
            if "center" not in c.data:
                raise c.fail("center", "is required: [x, y] in cells")
            centre = _points(r, f"{key}.center", [c.data["center"]], 1)[0]
            mask |= circle_mask(shape, centre, c.number("radius", lo=0.0))
        else:
            raise MissionError(r.source, at, kind, "unknown shape; use segment, rect, polygon or circle")
    return mask


_MAP_FIELDS = {"size", "ascii", "file", "resolution", "unknown", "obstacles"}


def _load_map(r: _Reader, base: Path, resolution_hint: float | None) -> tuple[np.ndarray, float, list[Path]]:
    """The occupancy of a `map` (or `world`) section and its resolution."""
    sources = [k for k in ("size", "ascii", "file") if r.has(k)]
    if len(sources) != 1:
        raise MissionError(r.source, r.where, ", ".join(sources) or "none",
                           "give exactly one of size, ascii or file")
    files: list[Path] = []
    resolution = r.number("resolution", positive=True) if r.has("resolution") else resolution_hint
    if r.has("size"):
        size = r.data["size"]
        if not (isinstance(size, list) and len(size) == 2
                and all(isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in size)):
            raise r.fail("size", "must be [width, height] in cells")
        if size[0] * size[1] > MAX_CELLS:
            raise r.fail("size", f"more than the {MAX_CELLS} cells a map may have")
        blocked = np.zeros((size[1], size[0]), dtype=bool)
    elif r.has("ascii"):
        blocked = parse_ascii(r.text("ascii"), r.source, r.at("ascii"))
    else:
        path = (base / r.text("file")).resolve()
        if not path.is_file():
            raise r.fail("file", f"file not found ({path})")
        files.append(path)
        if path.suffix in (".yaml", ".yml"):
            ros = load_ros_map(path)
            if resolution is not None and abs(resolution - ros.resolution) > 1e-9:
                raise r.fail("resolution", f"differs from the ROS map's resolution {ros.resolution}")
            resolution = ros.resolution
            files.append((path.parent / yaml.safe_load(path.read_text())["image"]).resolve())
            unknown = r.text("unknown", "blocked", choices=("blocked", "free"))
            blocked = ros.blocked | ros.unknown if unknown == "blocked" else ros.blocked
        elif path.suffix == ".map":
            blocked = load_movingai(path)
        else:
            raise r.fail("file", "expected a ROS map_server .yaml or a Moving AI .map")
    if resolution is None:
        raise r.fail("resolution", "is required (metres per cell)")
    if r.has("unknown") and not (r.has("file") and str(r.data["file"]).endswith((".yaml", ".yml"))):
        raise r.fail("unknown", "only applies to ROS map_server maps")
    if r.has("obstacles"):
        blocked = blocked | _obstacle_mask(r, r.data["obstacles"], blocked.shape, r.at("obstacles"))
    return blocked, resolution, files


def _cell(r: _Reader, key: str, value: Any, grid: GridMap) -> Cell:
    if not (isinstance(value, list) and len(value) == 2 and all(isinstance(v, int) and not isinstance(v, bool)
                                                                 for v in value)):
        raise MissionError(r.source, key, _show(value), "must be a cell [x, y] of whole numbers")
    x, y = value
    if not grid.contains(x, y):
        raise MissionError(r.source, key, _show(value), f"outside the {grid.width}x{grid.height} map")
    if grid.blocked[y, x]:
        raise MissionError(r.source, key, _show(value), "inside an obstacle")
    return x, y


_TOP_FIELDS = {"name", "description", "origin", "map", "world", "start", "start_heading", "goal", "goals",
               "planner", "vehicle", "vehicles"}
_VEHICLE_FIELDS = {"radius_m", "speed_m_s", "accel_m_s2", "pivot_rate_deg_s", "pivot_angle_deg", "pivot_delay_s",
                   "wp_radius_m", "tracking_m", "overshoot_m", "steering", "turn_radius_m", "reverse"}
_FLEET_FIELDS = {"name", "sysid", "start", "start_heading", "goal", "goals", "vehicle"}


def _vehicle(v: _Reader, base: VehicleSettings) -> VehicleSettings:
    """A `vehicle:` section over `base` (the defaults, or a fleet's shared settings)."""
    overshoot = v.data.get("overshoot_m", "auto" if base.overshoot_m is None else base.overshoot_m)
    return VehicleSettings(
        radius_m=v.number("radius_m", base.radius_m, lo=0.0),
        speed_m_s=v.number("speed_m_s", base.speed_m_s, positive=True),
        accel_m_s2=v.number("accel_m_s2", base.accel_m_s2, positive=True),
        pivot_rate_deg_s=v.number("pivot_rate_deg_s", base.pivot_rate_deg_s, positive=True),
        pivot_angle_deg=v.number("pivot_angle_deg", base.pivot_angle_deg, lo=0.0, hi=180.0),
        pivot_delay_s=v.number("pivot_delay_s", base.pivot_delay_s, lo=0.0),
        wp_radius_m=v.number("wp_radius_m", positive=True) if v.has("wp_radius_m") else base.wp_radius_m,
        tracking_m=v.number("tracking_m", base.tracking_m, lo=0.0),
        overshoot_m=None if overshoot == "auto" else v.number("overshoot_m", overshoot, lo=0.0),
        steering=v.text("steering", base.steering, choices=STEERINGS),
        turn_radius_m=v.number("turn_radius_m", base.turn_radius_m, positive=True),
        reverse=v.flag("reverse", base.reverse),
    )


def _other_mission(m: _Reader, base: Path) -> Mission:
    """The mission file `map.mission` names, loaded (it must have a map of its own)."""
    path = (base / m.text("mission")).resolve()
    if not path.is_file():
        raise m.fail("mission", f"file not found ({path})")
    text = _read(path)
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError:
        data = None  # parse_mission says what is wrong with it
    if isinstance(data, dict) and isinstance(data.get("map"), dict) and "mission" in data["map"]:
        raise m.fail("mission", "names a mission whose map is another's: name that one")
    return _parsed(text, path)


def _pose_and_goals(r: _Reader, grid: GridMap) -> tuple[Cell, float | None, list[Cell]]:
    """`start`, `start_heading` and `goal` or `goals` of a mission (or of one of its `vehicles`)."""
    if not r.has("start"):
        raise r.fail("start", "is required: the rover's cell [x, y]")
    start = _cell(r, r.at("start"), r.data["start"], grid)
    heading = r.number("start_heading") % 360.0 if r.has("start_heading") else None
    if r.has("goal") == r.has("goals"):
        raise MissionError(r.source, r.at("goal"), "", "give exactly one of goal: [x, y] or goals: [[x, y], ...]")
    raw_goals = [r.data["goal"]] if r.has("goal") else r.data["goals"]
    if not isinstance(raw_goals, list) or not raw_goals:
        raise r.fail("goals", "must be a non-empty list of cells")
    goals = [_cell(r, r.at("goal") if r.has("goal") else r.at(f"goals[{i}]"), g, grid)
             for i, g in enumerate(raw_goals)]
    return start, heading, goals


def _fleet(r: _Reader, grid: GridMap, base: VehicleSettings) -> list[FleetVehicle]:
    """The `vehicles:` list: each rover's name (default rover1, rover2, ..), sysid (default 1, 2, ..), start pose,
    goals and `vehicle:` settings over the mission's; two rovers may not share a name, a sysid or a start."""
    items = r.data["vehicles"]
    if not isinstance(items, list) or not items:
        raise r.fail("vehicles", "must be a non-empty list of rovers")
    fleet: list[FleetVehicle] = []
    for i, item in enumerate(items):
        v = _Reader(r.source, item, f"vehicles[{i}]", _FLEET_FIELDS)
        start, heading, goals = _pose_and_goals(v, grid)
        rover = FleetVehicle(v.text("name", f"rover{i + 1}"), v.integer("sysid", i + 1), start, heading, goals,
                             _vehicle(v.sub("vehicle", _VEHICLE_FIELDS), base))
        if not 1 <= rover.sysid <= 255:
            raise v.fail("sysid", "must be between 1 and 255")
        for j, other in enumerate(fleet):
            for key, mine, theirs in (("name", rover.name, other.name), ("sysid", rover.sysid, other.sysid),
                                      ("start", rover.start, other.start)):
                if mine == theirs:
                    raise MissionError(r.source, v.at(key), _show(list(mine) if key == "start" else mine),
                                       f"the same as vehicles[{j}] ({other.name})'s")
            last, other_last = (rover.goals or [rover.start])[-1], (other.goals or [other.start])[-1]
            if last == other_last:  # both would stay there
                raise MissionError(r.source, v.at("goals" if v.has("goals") else "goal"), _show(list(last)),
                                   f"the last goal of vehicles[{j}] ({other.name}) too: both would stay there")
            apart = math.dist(rover.start, other.start) * grid.resolution
            if apart < rover.vehicle.radius_m + other.vehicle.radius_m:
                raise MissionError(r.source, v.at("start"), _show(list(rover.start)),
                                   f"{apart:.2f} m from vehicles[{j}] ({other.name})'s: their footprints overlap")
        fleet.append(rover)
    return fleet


def parse_mission(text: str, source: str, base: Path | None = None) -> Mission:
    """Parse and validate mission YAML `text`; `base` resolves relative map paths."""
    base = base or Path.cwd()
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark else None
        detail = getattr(e, "problem", None) or str(e).splitlines()[0]  # a ReaderError has no `problem`
        raise MissionError(source, where, "", f"not valid YAML: {detail}") from None
    if data is None:
        raise MissionError(source, None, "", "the file is empty; a mission needs origin, map, start and goal")
    r = _Reader(source, data, "", _TOP_FIELDS)

    o = r.sub("origin", {"lat", "lon", "alt"})
    if not r.has("origin"):
        raise r.fail("origin", "is required: {lat, lon, alt} of the south-west corner of cell (0, 0)")
    origin = GeoPoint(o.number("lat", lo=-90, hi=90), o.number("lon", lo=-180, hi=180), o.number("alt", 0.0))

    if not r.has("map"):
        raise r.fail("map", "is required")
    m = r.sub("map", _MAP_FIELDS | {"mission"})
    if m.has("mission"):  # another mission's map (and its world, unless this one has its own)
        if len(m.data) > 1:
            raise m.fail("mission", "takes the other mission's map whole: give no other map field beside it")
        other = _other_mission(m, base)
        blocked, resolution, files = other.grid.blocked, other.grid.resolution, list(other.files)
    else:
        blocked, resolution, files = _load_map(m, base, None)
    grid = GridMap(blocked, resolution)
    world = other.world if m.has("mission") and not r.has("world") else grid
    if r.has("world"):
        w = r.sub("world", _MAP_FIELDS)
        if any(w.has(k) for k in ("size", "ascii", "file")):
            true_blocked, true_res, more = _load_map(w, base, resolution)
            files += more
            if true_blocked.shape != blocked.shape:
                h, wd = true_blocked.shape
                raise MissionError(source, "world", f"{wd}x{h} cells", f"must match the map's {grid.width}x"
                                   f"{grid.height} cells")
            if abs(true_res - resolution) > 1e-9:
                raise w.fail("resolution", f"must match the map's {resolution} m per cell")
        else:
            if w.has("resolution") or w.has("unknown"):
                raise w.fail("resolution" if w.has("resolution") else "unknown",
                             "only with a world of its own (size, ascii or file); obstacles share the map's grid")
            true_blocked = blocked | _obstacle_mask(w, w.data.get("obstacles", []), blocked.shape, w.at("obstacles"))
        world = GridMap(true_blocked, resolution)

    fleet: list[FleetVehicle] = []
    if r.has("vehicles"):
        for key in ("start", "start_heading", "goal", "goals"):
            if r.has(key):
                raise r.fail(key, "a fleet mission gives each rover its own, under vehicles:")
    else:
        start, heading, goals = _pose_and_goals(r, grid)

    p = r.sub("planner", {"algorithm", "connectivity", "cost", "turn_cost_m", "heuristic", "margin_cost",
                          "max_planning_time_s", "max_expansions"})
    turn = p.data.get("turn_cost_m", "auto")
    # A turn cost in metres is the paper's linear one: it makes `paper` the default cost model.
    cost = p.text("cost", "time" if turn == "auto" else "paper", choices=COSTS)
    if cost == "time" and turn != "auto":
        raise p.fail("turn_cost_m", "applies to cost: paper; the time cost takes its turns from the vehicle")
    planner = PlannerSettings(
        algorithm=p.text("algorithm", "amended", choices=ALGORITHMS),
        connectivity=p.integer("connectivity", 4, choices=(4, 8)),
        cost=cost,
        turn_cost_m=None if turn == "auto" else p.number("turn_cost_m", lo=0.0),
        heuristic=p.text("heuristic", "auto", choices=("auto", "euclidean", "manhattan", "octile")),
        margin_cost=p.number("margin_cost", 2.0, lo=0.0),
        max_planning_time_s=p.number("max_planning_time_s", 30.0, positive=True),
        max_expansions=p.integer("max_expansions", 50_000_000),
    )
    if planner.heuristic == "manhattan" and planner.connectivity == 8:
        raise p.fail("heuristic", "over-estimates on 8-connected grids; use octile or auto")
    vehicle = _vehicle(r.sub("vehicle", _VEHICLE_FIELDS), VehicleSettings())
    if r.has("vehicles"):
        fleet = _fleet(r, grid, vehicle)
        start, heading, goals, vehicle = fleet[0].start, fleet[0].start_heading, fleet[0].goals, fleet[0].vehicle
    name = r.text("name", Path(source).stem)
    if r.has("description"):
        r.text("description")
    return Mission(source, name, origin, grid, world, start, heading, goals, planner, vehicle, files, fleet)


def load_mission(path: str | Path) -> Mission:
    """Read and validate the mission file at `path`."""
    path = Path(path)
    return _parsed(_read(path), path)


def _read(path: Path) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise MissionError(str(path), None, "", "mission file not found") from None
    except (OSError, UnicodeDecodeError) as e:
        raise MissionError(str(path), None, "", f"cannot read mission file: {e}") from None


def _parsed(text: str, path: Path) -> Mission:
    """The mission file at `path`, whose text is `text`, with itself first among its files."""
    mission = parse_mission(text, str(path), path.parent)
    return Mission(**{**mission.__dict__, "files": [path.resolve(), *mission.files]})
