"""A recorded log turned into metrics: what the rover drove, what the planner did, how the link held up.

One linear pass over the MCAP file (`log_reader`); only the messages the metrics need
are decoded from JSON, everything else is counted by channel. Times are the vehicle's
(`time_boot_ms`, simulated time for the SITL stub) except `wall_s`, the span of the log.

- track: the vehicle's GLOBAL_POSITION_INT from its first valid fix on. A sample at lat = lon = 0
  (what ArduPilot sends while it boots, before any fix) is dropped, and in a log with GPS_RAW_INT
  so is every sample before the first GPS_RAW_INT with fix_type >= 3 (a 3D fix); every metric
  below, and the plot, use only what is left.
- moving / pivoting / stopped: per GLOBAL_POSITION_INT interval, ground speed >= 0.1 m/s
  is moving; slower with |yaw rate| >= 3 deg/s (ATTITUDE) is pivoting; else stopped.
- turns: spells of |yaw rate| >= 10 deg/s whose net heading change is at least 20 deg.
- uploads: MISSION_COUNT sent to the vehicle up to its MISSION_ACK; "resent" counts the
  repeated MISSION_COUNTs plus every MISSION_ITEM_INT sent more than once (the planner's own
  "retries" counts its timeouts); one without an ACK is "unanswered".
- clearance: from the rover's centre to the nearest blocked cell of the last `/map`, or its edge
  grid (the planner's knowledge at the end, discovered obstacles included), per track
  sample. Besides the least, spells (runs of consecutive samples) count how often the
  rover came too close: "clearance violations" within the vehicle's radius (the attached
  mission's `vehicle.radius_m`; none counted when the log lacks it), "collision spells"
  with the centre inside a blocked cell.
- link quality: MAVLink sequence gaps per link, sysid and compid of what was received.

Example:
    >>> import numpy as np
    >>> blocked = np.zeros((5, 5), bool); blocked[2, 4] = True
    >>> clearances(blocked, 1.0, np.array([[0.5, 2.5], [2.5, 2.5], [4.2, 2.9]])).tolist()
    [3.5, 1.5, 0.0]
"""

from __future__ import annotations

import base64
import json
import math
from collections import Counter, defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from rover_planner.mission.geo import GeoPoint, geo_to_enu_arrays
from rover_planner.planning.clearance import edge_clearance
from rover_planner.telemetry.log_reader import LogReader, from_vehicle, is_raw, to_vehicle

MOVING_M_S = 0.1
PIVOT_DEG_S = 3.0
TURN_DEG_S = 10.0
TURN_MIN_DEG = 20.0
FIX_3D = 3  # GPS_FIX_TYPE_3D_FIX (pymavlink's dialect costs a quarter second to import for one number)
MAX_GAP_S = 5.0  # longer silences (a lost link) are not counted as moving, pivoting or stopped


@dataclass
class Upload:
    """One mission upload as seen on the link."""

    items: int
    seconds: float  # from the first MISSION_COUNT to the vehicle's MISSION_ACK (or the last item sent)
    resent: int  # messages sent again: MISSION_COUNTs and MISSION_ITEM_INTs beyond the first of each
    accepted: bool
    answered: bool = True  # False: no MISSION_ACK before the log ended or the next upload began


@dataclass
class LinkQuality:
    link: str
    sysid: int
    compid: int
    received: int  # distinct frames
    lost: int
    duplicates: int = 0

    @property
    def loss(self) -> float:
        return self.lost / (self.received + self.lost) if self.received + self.lost else 0.0


@dataclass
class Track:
    """The driven trajectory: vehicle time, metres east/north of the map origin, ground speed, heading."""

    t: np.ndarray
    east: np.ndarray
    north: np.ndarray
    speed: np.ndarray
    heading: np.ndarray


@dataclass
class LogAnalysis:
    """The metrics of one log, and the series `replay --png` draws."""

    path: str
    complete: bool
    problem: str
    mission: str
    wall_s: float = 0.0
    sim_s: float = 0.0
    distance_m: float = 0.0
    moving_s: float = 0.0
    pivoting_s: float = 0.0
    stopped_s: float = 0.0
    turns: int = 0
    waypoints_reached: int = 0
    uploads: list[Upload] = field(default_factory=list)
    plans: int = 0
    replans: int = 0
    planning_ms: list[float] = field(default_factory=list)
    obstacle_reports: int = 0
    samples_without_fix: int = 0  # GLOBAL_POSITION_INTs left out of the track (lat = lon = 0, or before the 3D fix)
    min_clearance_m: float | None = None
    clearance_radius_m: float | None = None  # the mission's vehicle.radius_m, if the log carries it
    clearance_violations: int | None = None  # spells within clearance_radius_m of a blocked cell (None: no radius)
    collision_spells: int | None = None  # spells with the centre inside a blocked cell (None: no /map)
    clearance_events: int = 0  # the planner's own "clearance" events, counted live
    collisions: int = 0
    links: list[LinkQuality] = field(default_factory=list)
    messages: dict[str, Counter] = field(default_factory=dict)  # type -> {"from vehicle": n, "to vehicle": n, ...}
    track: Track | None = None
    routes: list[np.ndarray] = field(default_factory=list)  # each plan's path, metres east/north
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    collision_points: list[tuple[float, float]] = field(default_factory=list)
    grid: tuple[np.ndarray, float] | None = None  # the last /map: blocked[y, x], resolution


def clearances(blocked: np.ndarray, resolution: float, points: np.ndarray) -> np.ndarray:
    """The distance (m) from each of `points` (east, north) to the nearest blocked cell's square: 0 inside
    one, infinity when no cell is blocked."""
    out = np.full(len(points), math.inf)
    if not blocked.any():
        return out
    h, w = blocked.shape
    cells = np.floor(points / resolution).astype(np.int64)
    # Points share the search of their cell: a window that holds the obstacle nearest the cell's
    # centre, widened by one cell, holds the obstacle nearest any point in the cell.
    for (cx, cy), rows in _groups(cells):
        k = 2
        centre = np.array([[(cx + 0.5) * resolution, (cy + 0.5) * resolution]])
        while (d := _nearest_in_window(blocked, resolution, centre, cx, cy, k)) is None and k <= max(h, w):
            k *= 2
        if d is None:
            continue
        k = max(k, int(d[0] / resolution) + 3)
        d = _nearest_in_window(blocked, resolution, points[rows], cx, cy, k)
        if d is not None:
            out[rows] = d
    return out


def _groups(cells: np.ndarray) -> list[tuple[tuple[int, int], np.ndarray]]:
    """Each distinct cell of `cells` and the rows that fall in it."""
    keys, inverse = np.unique(cells, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    order = np.argsort(inverse, kind="stable")
    bounds = np.searchsorted(inverse[order], np.arange(len(keys) + 1))
    return [((int(keys[i, 0]), int(keys[i, 1])), order[bounds[i]:bounds[i + 1]]) for i in range(len(keys))]


def _nearest_in_window(blocked: np.ndarray, res: float, points: np.ndarray, cx: int, cy: int,
                       k: int) -> np.ndarray | None:
    """Each point's distance to the nearest blocked cell within k cells of (cx, cy); None if there is none."""
    h, w = blocked.shape
    y0, y1, x0, x1 = max(cy - k, 0), min(cy + k + 1, h), max(cx - k, 0), min(cx + k + 1, w)
    if y0 >= y1 or x0 >= x1:
        return None
    ys, xs = np.nonzero(blocked[y0:y1, x0:x1])
    if len(ys) == 0:
        return None
    xs, ys = (xs + x0)[None, :], (ys + y0)[None, :]
    e, n = points[:, :1], points[:, 1:2]
    dx = np.maximum(np.maximum(xs * res - e, e - (xs + 1) * res), 0.0)
    dy = np.maximum(np.maximum(ys * res - n, n - (ys + 1) * res), 0.0)
    return np.sqrt(dx * dx + dy * dy).min(axis=1)


def spells(flags: np.ndarray) -> int:
    """The runs of consecutive True in `flags`.

    >>> spells(np.array([True, True, False, True, False, False, True]))
    3
    """
    return int(np.count_nonzero(flags[1:] & ~flags[:-1])) + int(len(flags) > 0 and flags[0])


# The message types decoded (everything else is only counted), by direction.
_FROM_VEHICLE = {"GLOBAL_POSITION_INT", "GPS_RAW_INT", "ATTITUDE", "MISSION_ITEM_REACHED", "STATUSTEXT", "MISSION_ACK"}
_TO_VEHICLE = {"MISSION_COUNT", "MISSION_ITEM_INT"}
_TOPICS = {"/planner/events", "/route", "/obstacles", "/map"}


class _Pass:
    """The state of the one pass over the log."""

    def __init__(self) -> None:
        self.positions: list[tuple[int, int, int, int, int]] = []  # time_boot_ms, lat, lon, vx, vy
        self.gps_raw = False  # a GPS_RAW_INT heard: its fix_type says from when positions hold
        self.first_fix: int | None = None  # len(positions) at the first GPS_RAW_INT with a 3D fix
        self.attitude: list[tuple[int, float, float]] = []  # time_boot_ms, yaw, yawspeed
        self.reached: list[int] = []
        self.collision_times: list[int] = []
        self.events: list[dict[str, Any]] = []
        self.routes: list[np.ndarray] = []
        self.obstacles: list[np.ndarray] = []
        self.last_map: bytes | None = None
        self.uploads: list[Upload] = []
        self.upload: dict[str, Any] | None = None
        self.seq: dict[tuple[str, int, int], _Sequence] = {}
        self.counts: Counter = Counter()
        self.t0: int | None = None
        self.t1 = 0
        self.vehicle_sysid: int | None = None
        self.rover: str | None = None  # one rover of a fleet's log: only its events

    def message(self, kind: str, direction: str, data: dict[str, Any], log_time: int, sysid: int = 0) -> None:
        if direction == "from":
            if kind in ("GLOBAL_POSITION_INT", "GPS_RAW_INT", "ATTITUDE"):
                if self.vehicle_sysid is None:
                    self.vehicle_sysid = sysid  # one track: the first vehicle heard, if a log holds several
                elif sysid != self.vehicle_sysid:
                    return
            if kind == "GLOBAL_POSITION_INT":
                self.positions.append((data["time_boot_ms"], data["lat"], data["lon"], data["vx"], data["vy"]))
            elif kind == "GPS_RAW_INT":
                # File order, not time: GPS_RAW_INT's time_usec is GPS (epoch) time on ArduPilot, boot time elsewhere.
                self.gps_raw = True
                if self.first_fix is None and data["fix_type"] >= FIX_3D:
                    self.first_fix = len(self.positions)
            elif kind == "ATTITUDE":
                self.attitude.append((data["time_boot_ms"], data["yaw"] or 0.0, data["yawspeed"] or 0.0))
            elif kind == "MISSION_ITEM_REACHED":
                if not self.reached or self.reached[-1] != data["seq"]:
                    self.reached.append(data["seq"])
            elif kind == "STATUSTEXT":
                if data["text"].startswith("collision at"):
                    self.collision_times.append(self.positions[-1][0] if self.positions else 0)
            elif kind == "MISSION_ACK" and data.get("mission_type", 0) == 0 and self.upload is not None:
                self.end_upload(log_time, data["type"] == 0, answered=True)
        elif kind == "MISSION_COUNT" and data.get("mission_type", 0) == 0:
            u = self.upload
            if u is not None and u["count"] == data["count"] and not u["items"]:
                u["resent"] += 1
            else:
                if u is not None:
                    self.end_upload(u["last"], False, answered=False)
                self.upload = {"t0": log_time, "last": log_time, "count": data["count"], "resent": 0,
                               "items": Counter()}
        elif kind == "MISSION_ITEM_INT" and data.get("mission_type", 0) == 0 and self.upload is not None:
            self.upload["items"][data["seq"]] += 1
            self.upload["last"] = log_time

    def end_upload(self, log_time: int, accepted: bool, answered: bool) -> None:
        u = self.upload
        assert u is not None
        self.uploads.append(Upload(u["count"], (log_time - u["t0"]) / 1e9,
                                   u["resent"] + sum(n - 1 for n in u["items"].values()), accepted, answered))
        self.upload = None


def analyse(path: str | Path, progress: Callable[[float], None] | None = None, series: bool = False,
            rover: tuple[str, str] | None = None) -> LogAnalysis:
    """Read the log at `path` once and compute its metrics (`progress(fraction)` now and then); `series`
    also collects the planned routes and the lidar points (for the PNG). `rover`: (name, link) of one rover
    of a fleet's log (`fleet_rovers`): its link, its /fleet/<name>/ topics and its events only."""
    reader = LogReader(path)
    p = _Pass()
    p.rover = rover[0] if rover else None
    handlers: dict[int, Callable[[Any], None]] = {}

    def pick(channel: Any) -> bool:
        if rover is not None and not _of_rover(channel, *rover):
            return False
        handler = _handler(p, channel, series)
        if handler is not None:
            handlers[channel.id] = handler
        return handler is not None

    counts = np.zeros(_MAX_CHANNELS, np.int64)
    key_of = np.full(_MAX_CHANNELS, -2, np.int64)  # -2: not looked at yet, -1: no sequence kept
    keys: dict[tuple[str, int, int], int] = {}
    for batch in reader.batches(pick):
        ids = batch.channel_ids
        if len(ids) == 0:
            continue
        counts += np.bincount(ids, minlength=_MAX_CHANNELS)
        p.t0 = int(batch.log_times.min()) if p.t0 is None else min(p.t0, int(batch.log_times.min()))
        p.t1 = max(p.t1, int(batch.log_times.max()))
        for cid in np.unique(ids[key_of[ids] == -2]):
            channel = reader.channels[int(cid)]
            key_of[cid] = -1 if rover is not None and not _of_rover(channel, *rover) else \
                _sequence_key(channel, keys, p)
        _sequence_gaps(p, key_of[ids], batch.sequences)
        for channel, record in batch.picked:
            handlers[channel.id](record)
        if progress is not None:
            progress(reader.position() / max(reader.size, 1))
    p.counts = Counter({cid: int(counts[cid]) for cid in np.nonzero(counts)[0]
                        if rover is None or _of_rover(reader.channels[int(cid)], *rover)})
    return _finish(p, reader)


_MAX_CHANNELS = 65536  # MCAP channel ids are uint16
_json = json.JSONDecoder().raw_decode  # straight to the C scanner: json.loads' checks cost as much again


def _sequence_key(channel: Any, keys: dict[tuple[str, int, int], int], p: _Pass) -> int:
    """The index of the (link, sysid, compid) whose MAVLink sequence this channel's received messages carry."""
    meta = channel.metadata
    if not channel.topic.startswith("/mavlink/") or is_raw(channel) or meta.get("direction") != "in":
        return -1
    key = (meta.get("link", ""), int(meta.get("sysid", 0)), int(meta.get("compid", 0)))
    if key not in keys:
        keys[key] = len(keys)
        p.seq[key] = _Sequence()
    return keys[key]


class _Sequence:
    """One sender's MAVLink sequence as received: frames, frames lost, duplicates.

    A jump forward over k numbers loses k - 1 frames; a frame that arrives after a later one (reordered)
    takes its loss back; a number seen already (within the last half cycle) is a duplicate."""

    def __init__(self) -> None:
        self.highest = -1
        self.received = 0
        self.lost = 0
        self.duplicates = 0
        self.missing: set[int] = set()

    def add_array(self, seqs: np.ndarray) -> None:
        """`add`, with the common case (every number the one after the last) done at once."""
        if len(seqs) and self.highest >= 0 and not self.missing:
            steps = np.diff(seqs, prepend=self.highest) % 256
            if (steps == 1).all():
                self.received += len(seqs)
                self.highest = int(seqs[-1])
                return
        self.add(seqs.tolist())

    def add(self, seqs: list[int]) -> None:
        for s in seqs:
            if self.highest < 0:
                self.highest, self.received = s, 1
                continue
            d = (s - self.highest) % 256
            if 0 < d < 128:
                for k in range(1, d):
                    self.missing.add((self.highest + k) % 256)
                self.lost += d - 1
                self.highest = s
                self.received += 1
                if self.missing:  # a number half a cycle behind is a duplicate now, no longer a late frame
                    self.missing = {m for m in self.missing if (s - m) % 256 < 128}
            elif s in self.missing:
                self.missing.discard(s)
                self.lost -= 1
                self.received += 1
            else:
                self.duplicates += 1


def _sequence_gaps(p: _Pass, key_rows: np.ndarray, sequences: np.ndarray) -> None:
    """Feed each sender's sequence numbers of this batch, in file order."""
    states = list(p.seq.values())
    for k in np.unique(key_rows[key_rows >= 0]):
        states[k].add_array(sequences[key_rows == k])


def fleet_rovers(path: str | Path) -> list[tuple[str, str]]:
    """The (name, link) of each rover of a fleet's log, in the mission's order ([]: not a fleet's)."""
    from mcap.reader import make_reader

    try:
        with open(path, "rb") as f:
            for record in make_reader(f).iter_metadata():
                if record.name == "fleet":
                    return list(record.metadata.items())
    except Exception:  # a damaged log: analysed whole, as any other
        return []
    return []


def _of_rover(channel: Any, name: str, link: str) -> bool:
    """Whether the channel belongs to that rover of a fleet's log: its link's frames, its /fleet/ topics, the
    shared events (filtered by their rover when read)."""
    if channel.topic.startswith("/mavlink"):
        return channel.metadata.get("link") == link
    if channel.topic.startswith("/fleet/"):
        return channel.topic.startswith(f"/fleet/{name}/")
    return channel.topic == "/planner/events"


def _handler(p: _Pass, channel: Any, series: bool) -> Callable[[Any], None] | None:
    """What to do with each message of this channel (None: count it only)."""
    topic = channel.topic
    if topic.startswith("/fleet/"):
        topic = "/" + topic.split("/", 3)[3]
    if topic in _TOPICS:
        if topic in ("/route", "/obstacles") and not series:
            return None
        return lambda record: _topic(p, topic, record)
    if not topic.startswith("/mavlink/") or is_raw(channel):
        return None
    kind = topic[len("/mavlink/"):]
    direction = "from" if from_vehicle(channel) else "to" if to_vehicle(channel) else ""
    wanted = (direction == "from" and kind in _FROM_VEHICLE) or (direction == "to" and kind in _TO_VEHICLE)
    if not wanted:
        return None
    sysid = int(channel.metadata.get("sysid", 0))
    return lambda record: p.message(kind, direction, _json(record.data.decode())[0], record.log_time, sysid)


def _topic(p: _Pass, topic: str, record: Any) -> None:
    if topic == "/map":
        p.last_map = record.data  # decoded once, at the end
        return
    data = json.loads(record.data)
    if topic == "/planner/events":
        if p.rover is None or data.get("rover") == p.rover:
            p.events.append(data)
    elif topic == "/route":
        for entity in data["entities"]:
            for line in entity["lines"]:
                p.routes.append(np.array([[q["x"], q["y"]] for q in line["points"]], dtype=float).reshape(-1, 2))
    elif topic == "/obstacles":
        xyz = np.frombuffer(base64.b64decode(data["data"]), dtype="<f4").reshape(-1, 3)
        p.obstacles.append(xyz[:, :2].astype(float))


def _finish(p: _Pass, reader: LogReader) -> LogAnalysis:
    if p.upload is not None:
        p.end_upload(p.upload["last"], False, answered=False)
    meta = reader.metadata.get("rover-planner", {})
    problem = "" if reader.complete else (f"the log ends early, cut short or damaged ({reader.error}); "
                                          "analysed what came before")
    if not any(ch.topic.startswith("/mavlink/") for ch in reader.channels.values()):
        problem = "; ".join(x for x in (problem, "it holds no MAVLink messages") if x)
    a = LogAnalysis(str(reader.path), reader.complete, problem, meta.get("mission", ""))
    a.wall_s = (p.t1 - p.t0) / 1e9 if p.t0 is not None else 0.0
    a.uploads = p.uploads
    # The planner's own count when it ran (the simulator's reports, the collisions its clearance and stall
    # watches saw: whatever the autopilot); a log without planner events (a tlog) has the simulator's only.
    hits = [e for e in p.events if e.get("kind") == "collision" or (e.get("kind") == "clearance" and e.get("inside"))]
    a.collisions = len(hits) if p.events else len(p.collision_times)
    a.waypoints_reached = len(p.reached)
    a.plans = sum(e.get("kind") == "plan" for e in p.events)
    a.replans = sum(e.get("kind") == "replan" for e in p.events)
    a.clearance_events = sum(e.get("kind") == "clearance" for e in p.events)
    a.planning_ms = [float(e["planning_ms"]) for e in p.events if e.get("kind") in ("plan", "replan")]
    a.routes = p.routes
    if p.obstacles:
        a.obstacles = np.concatenate(p.obstacles)
    a.links = [LinkQuality(link, sysid, compid, st.received, st.lost, st.duplicates)
               for (link, sysid, compid), st in sorted(p.seq.items())]
    a.messages = _message_counts(p.counts, reader)
    a.obstacle_reports = a.messages.get("OBSTACLE_DISTANCE", Counter())["from vehicle"]
    if p.last_map is not None:
        g = json.loads(p.last_map)
        cells = np.frombuffer(base64.b64decode(g["data"]), dtype=np.uint8)
        a.grid = (cells.reshape(-1, g["column_count"]) > 0, float(g["cell_size"]["x"]))
    fixed = _fixed(p)
    a.samples_without_fix = int(len(fixed) - fixed.sum())
    if fixed.any():
        a.track = _track(np.array(p.positions, dtype=float)[fixed], p.attitude, meta)
        _motion(a, a.track, p)
        if a.grid is not None:
            _clearance(a, a.track, _vehicle_radius(meta, reader.attachments))
        for t in p.collision_times:
            i = int(np.searchsorted(a.track.t, t / 1000.0, side="right")) - 1
            a.collision_points.append((float(a.track.east[max(i, 0)]), float(a.track.north[max(i, 0)])))
    return a


def _clearance(a: LogAnalysis, tr: Track, radius: float | None) -> None:
    """Least clearance and the spells too close to, or inside, a blocked cell of the last /map or its edge."""
    assert a.grid is not None
    points = np.column_stack([tr.east, tr.north])
    if not len(points):
        return
    d = np.minimum(clearances(a.grid[0], a.grid[1], points), edge_clearance(points, a.grid[0].shape, a.grid[1]))
    a.min_clearance_m = float(d.min())
    a.collision_spells = spells(d == 0.0)
    if radius is not None:
        a.clearance_radius_m = radius
        a.clearance_violations = spells(d < radius)


def _vehicle_radius(meta: dict[str, str], attachments: dict[str, bytes]) -> float | None:
    """`vehicle.radius_m` of the mission the log was recorded with (the recorder attaches its YAML, named by
    its path), None if the log lacks it: an imported tlog, a later part of a log cut by size, a mission
    that gives no radius."""
    name = Path(meta.get("mission", "")).name
    data = next((d for path, d in attachments.items() if name and Path(path).name == name), None)
    if data is None:
        return None
    try:  # only the one number: the map files a full mission check would open need not exist here
        return float(yaml.safe_load(data)["vehicle"]["radius_m"])
    except (yaml.YAMLError, KeyError, TypeError, ValueError):
        return None


def _message_counts(counts: Counter, reader: LogReader) -> dict[str, Counter]:
    out: dict[str, Counter] = defaultdict(Counter)
    for cid, n in counts.items():
        ch = reader.channels[cid]
        if not ch.topic.startswith("/mavlink/") or is_raw(ch):
            continue
        way = ("from vehicle" if from_vehicle(ch) else "to vehicle" if to_vehicle(ch) else
               f"{ch.metadata.get('link', '')} {ch.metadata.get('direction', '')}")
        out[ch.topic[len("/mavlink/"):]][way] += n
    return dict(sorted(out.items()))


def _fixed(p: _Pass) -> np.ndarray:
    """Which of `p.positions` the track keeps: those from the first valid fix on (see the module's doc)."""
    pos = np.array(p.positions, dtype=np.int64).reshape(-1, 5)
    first = 0
    if p.gps_raw:  # a log without GPS_RAW_INT (an imported tlog may lack it) has only lat = lon = 0 to go by
        first = p.first_fix if p.first_fix is not None else len(pos)
    return (np.arange(len(pos)) >= first) & ((pos[:, 1] != 0) | (pos[:, 2] != 0))


def _track(pos: np.ndarray, attitude: list[tuple[int, float, float]], meta: dict[str, str]) -> Track:
    """The track of `pos` (rows of time_boot_ms, lat, lon, vx, vy: GLOBAL_POSITION_INT's units), not empty."""
    lat, lon = pos[:, 1] / 1e7, pos[:, 2] / 1e7
    if "origin" in meta:
        o_lat, o_lon, o_alt = (float(v) for v in meta["origin"].split(","))
        origin = GeoPoint(o_lat, o_lon, o_alt)
    else:  # a log without a mission (an imported tlog): metres from the first fix
        origin = GeoPoint(float(lat[0]), float(lon[0]), 0.0)
    east, north = geo_to_enu_arrays(origin, lat, lon)
    speed = np.hypot(pos[:, 3], pos[:, 4]) / 100.0
    t = pos[:, 0] / 1000.0
    if attitude:
        att = np.array(attitude, dtype=float)
        heading = np.degrees(np.interp(t, att[:, 0] / 1000.0, np.unwrap(att[:, 1]))) % 360.0
    else:
        heading = np.degrees(np.arctan2(pos[:, 4], pos[:, 3])) % 360.0
    return Track(t, east, north, speed, heading)


def _motion(a: LogAnalysis, tr: Track, p: _Pass) -> None:
    """Distance, time moving / pivoting / stopped, and turns driven."""
    dt = np.diff(tr.t)
    ok = (dt > 0) & (dt <= MAX_GAP_S)
    a.sim_s = float(dt[dt > 0].sum())
    yaw_rate = np.zeros(len(tr.t))
    if p.attitude:
        att = np.array(p.attitude, dtype=float)
        yaw_rate = np.degrees(np.interp(tr.t, att[:, 0] / 1000.0, att[:, 2]))
    moving = tr.speed[:-1] >= MOVING_M_S
    # Distance only while moving at either end of a step: a standing GPS wanders without driving.
    driving = ok & (moving | (tr.speed[1:] >= MOVING_M_S))
    a.distance_m = float(np.hypot(np.diff(tr.east), np.diff(tr.north))[driving].sum())
    pivoting = ~moving & (np.abs(yaw_rate[:-1]) >= PIVOT_DEG_S)
    a.moving_s = float(dt[ok & moving].sum())
    a.pivoting_s = float(dt[ok & pivoting].sum())
    a.stopped_s = float(dt[ok & ~moving & ~pivoting].sum())
    a.turns = _turns(p.attitude)


def _turns(attitude: list[tuple[int, float, float]]) -> int:
    if len(attitude) < 2:
        return 0
    att = np.array(attitude, dtype=float)
    yaw = np.degrees(np.unwrap(att[:, 1]))
    turning = np.abs(np.degrees(att[:, 2])) >= TURN_DEG_S
    turns = 0
    start = None
    for i, on in enumerate(np.append(turning, False)):
        if on and start is None:
            start = max(i - 1, 0)
        elif not on and start is not None:
            if abs(yaw[min(i, len(yaw) - 1)] - yaw[start]) >= TURN_MIN_DEG:
                turns += 1
            start = None
    return turns
