"""What a run records beside the MAVLink frames: Foxglove topics and planner events, plus session metadata.

`RunLog(None, mission)` records nothing, so the runner calls it unconditionally. The
occupancy grid is written at the start, before every plan, and otherwise at most once
per second while lidar reports add cells (a 4096x4096 map is 16 MiB per copy): a second of
`clock`, which the runner sets to its link's, so that a lock-stepped drive logs the same grids
on any machine.

Example:
    >>> from rover_planner.mission.schema import load_mission
    >>> log = RunLog(None, load_mission("missions/paper_setup1.yaml"))
    >>> log.event("plan", "info", "nothing is recorded without a recorder")
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Callable
from importlib import metadata as package_metadata
from pathlib import Path
from typing import Any

import numpy as np

from rover_planner.mavlink.signing import redacted
from rover_planner.mission import geo
from rover_planner.mission.schema import Mission
from rover_planner.telemetry import foxglove_messages as fox
from rover_planner.telemetry.log_topics import EVENTS_TOPIC
from rover_planner.telemetry.recorder import Recorder, file_sha256

GRID_EVERY_S = 1.0


class RunLog:
    """Publishes a run's poses, grid, routes, obstacles and events to `recorder` (None: nowhere). A fleet's
    rover (`rover`: its name) publishes under `/fleet/<name>/` (its /vehicle/pose as /fleet/<name>/vehicle/pose),
    its events on the one events topic with its name."""

    def __init__(self, recorder: Recorder | None, mission: Mission, rover: str | None = None) -> None:
        self.recorder = recorder
        self.mission = mission
        self.rover = rover
        self.prefix = f"/fleet/{rover}" if rover else ""
        self.routes = 0
        self._clock: Callable[[], float] = time.monotonic  # what the grid's once a second counts (use_clock)
        self._grid_t = -math.inf  # `clock()` of the last grid written
        self._pending_grid: np.ndarray | None = None  # changed since written: due within a second

    def session(self, command: str, argv: list[str]) -> None:
        """Metadata (versions, command line, mission and its hash) and the mission's files as attachments."""
        rec = self.recorder
        if rec is None:
            return
        versions = {name: _version(name) for name in ("rover-planner", "pymavlink", "mcap", "numpy")}
        src = Path(self.mission.source)
        info = {"command": command, "argv": " ".join(redacted(argv)), "python": sys.version.split()[0],
                "mission": str(src), "mission_name": self.mission.name,
                "resolution_m": str(self.mission.grid.resolution),
                "origin": f"{self.mission.origin.lat},{self.mission.origin.lon},{self.mission.origin.alt}"}
        if src.is_file():
            info["mission_sha256"] = file_sha256(src)
        rec.metadata("rover-planner", {**info, **{f"version.{k}": v for k, v in versions.items()}})
        for path in dict.fromkeys(self.mission.files):
            if Path(path).is_file():
                rec.attach_file(path, "application/yaml" if Path(path).suffix in (".yaml", ".yml") else
                                "application/octet-stream")

    def position(self, lat: float, lon: float, alt: float, east: float, north: float, heading: float) -> None:
        rec = self.recorder
        if rec is None:
            return
        t = time.time_ns()
        rec.publish(self.prefix + "/vehicle/fix", fox.location_fix(t, lat, lon, alt, heading), t)
        rec.publish(self.prefix + "/vehicle/pose", fox.pose_in_frame(t, east, north, heading), t)
        if self._pending_grid is not None and self._clock() - self._grid_t >= GRID_EVERY_S:
            self._write_grid(self._pending_grid, t)

    def use_clock(self, clock: Callable[[], float]) -> None:
        """Count the grid's once a second in `clock` (a lock-stepped link's: simulated seconds)."""
        self._clock, self._grid_t = clock, -math.inf

    def grid(self, known: np.ndarray, now: bool = False) -> None:
        """The planner's grid changed: write it now (`now`) or within a second."""
        if self.recorder is None:
            return
        t = time.time_ns()
        if now or self._clock() - self._grid_t >= GRID_EVERY_S:
            self._write_grid(known, t)
        else:
            self._pending_grid = known

    def _write_grid(self, known: np.ndarray, t: int) -> None:
        assert self.recorder is not None
        self._grid_t = self._clock()
        self._pending_grid = None
        self.recorder.publish(self.prefix + "/map", fox.occupancy_grid(t, known, self.mission.grid.resolution),
                              t)

    def route(self, cells: np.ndarray, waypoints: np.ndarray) -> None:
        """A new plan: the path (cells) and the waypoints (cells) as a scene entity and as GeoJSON."""
        rec = self.recorder
        if rec is None:
            return
        t = time.time_ns()
        res = self.mission.grid.resolution
        scene = fox.route_scene(t, self.routes, (cells + 0.5) * res, (waypoints + 0.5) * res)
        rec.publish(self.prefix + "/route", scene, t)
        points = geo.cells_to_geo(self.mission.origin, waypoints, res)
        rec.publish(self.prefix + "/route/geojson", fox.route_geojson([(p.lat, p.lon) for p in points], self.routes),
                    t)
        self.routes += 1

    def obstacles(self, points_en: np.ndarray) -> None:
        if self.recorder is not None and len(points_en):
            t = time.time_ns()
            self.recorder.publish(self.prefix + "/obstacles", fox.point_cloud(t, points_en), t)

    def event(self, kind: str, level: str, text: str, **figures: Any) -> None:
        """A planner event: a foxglove.Log line for people, its figures on /planner/events for analysis."""
        rec = self.recorder
        if rec is None:
            return
        t = time.time_ns()
        rec.publish("/planner/log", fox.log_entry(t, level, f"{self.rover}: {text}" if self.rover else text), t)
        rover = {"rover": self.rover} if self.rover else {}
        rec.publish(EVENTS_TOPIC, {"kind": kind, "message": text, **rover, **figures}, t)


def _version(dist: str) -> str:
    try:
        return package_metadata.version(dist)
    except package_metadata.PackageNotFoundError:
        return "unknown"
