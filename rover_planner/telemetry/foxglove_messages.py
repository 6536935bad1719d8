"""Foxglove well-known messages (JSON encoding) built from the planner's data: pure functions, no I/O.

Positions are in the map's local ENU frame `map` (metres; x east, y north, origin at the
south-west corner of cell (0, 0)); bytes fields are base64 as Foxglove's JSON encoding
expects. The schemas are Foxglove's own (vendored in `foxglove_schemas/` from the npm
package @foxglove/schemas 2.1.0, MIT licence), so the file opens in Foxglove with
its 3D, Map, Log and Plot panels.

Example:
    >>> pose_in_frame(1_500_000_000, 2.0, 3.0, 90.0)["pose"]["position"]
    {'x': 2.0, 'y': 3.0, 'z': 0.0}
    >>> FOXGLOVE_SCHEMAS["/vehicle/fix"]
    'foxglove.LocationFix'
"""

from __future__ import annotations

import base64
import json
import math
from functools import cache
from importlib import resources
from typing import Any

import numpy as np

FRAME = "map"
# topic -> Foxglove schema name
FOXGLOVE_SCHEMAS = {
    "/vehicle/fix": "foxglove.LocationFix",
    "/vehicle/pose": "foxglove.PoseInFrame",
    "/map": "foxglove.Grid",
    "/route": "foxglove.SceneUpdate",
    "/route/geojson": "foxglove.GeoJSON",
    "/obstacles": "foxglove.PointCloud",
    "/planner/log": "foxglove.Log",
}
LOG_LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}
_FLOAT32 = 7
_UINT8 = 1


@cache
def foxglove_schema(name: str) -> bytes:
    """The JSON Schema text Foxglove publishes for `name` (e.g. 'foxglove.Grid')."""
    schemas = resources.files("rover_planner.telemetry").joinpath("foxglove_schemas")
    return schemas.joinpath(f"{name.split('.')[1]}.json").read_bytes()


def timestamp(t_ns: int) -> dict[str, int]:
    return {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000}


def _orientation(heading_deg: float) -> dict[str, float]:
    """Quaternion of a compass heading (0 north, clockwise) as a yaw about ENU's z axis."""
    yaw = math.radians(90.0 - heading_deg)
    return {"x": 0.0, "y": 0.0, "z": math.sin(yaw / 2), "w": math.cos(yaw / 2)}


_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def location_fix(t_ns: int, lat: float, lon: float, alt: float, heading_deg: float | None = None) -> dict[str, Any]:
    """foxglove.LocationFix of the vehicle (covariance unknown)."""
    fix: dict[str, Any] = {"timestamp": timestamp(t_ns), "frame_id": "vehicle", "latitude": lat, "longitude": lon,
                           "altitude": alt, "position_covariance": [0.0] * 9, "position_covariance_type": 0}
    if heading_deg is not None:
        fix["heading"] = math.radians(heading_deg)
    return fix


def pose_in_frame(t_ns: int, east: float, north: float, heading_deg: float) -> dict[str, Any]:
    """foxglove.PoseInFrame of the vehicle in the map frame."""
    return {"timestamp": timestamp(t_ns), "frame_id": FRAME,
            "pose": {"position": {"x": east, "y": north, "z": 0.0}, "orientation": _orientation(heading_deg)}}


def occupancy_grid(t_ns: int, blocked: np.ndarray, resolution: float) -> dict[str, Any]:
    """foxglove.Grid: one uint8 `occupancy` field (0 free, 100 blocked), row 0 at the south edge."""
    w = blocked.shape[1]
    data = (blocked.astype(np.uint8) * 100).tobytes()
    return {"timestamp": timestamp(t_ns), "frame_id": FRAME, "pose": _IDENTITY, "column_count": int(w),
            "cell_size": {"x": resolution, "y": resolution}, "row_stride": int(w), "cell_stride": 1,
            "fields": [{"name": "occupancy", "offset": 0, "type": _UINT8}], "data": base64.b64encode(data).decode()}


def _point(e: float, n: float) -> dict[str, float]:
    return {"x": float(e), "y": float(n), "z": 0.0}


def _shade(index: int) -> dict[str, float]:
    """Route colours: the first plan blue, each replan a step towards orange."""
    k = min(index, 10) / 10.0
    return {"r": 0.1 + 0.9 * k, "g": 0.4 + 0.2 * k, "b": 1.0 - 0.9 * k, "a": 1.0}


def route_scene(t_ns: int, index: int, path_en: np.ndarray, waypoints_en: np.ndarray) -> dict[str, Any]:
    """foxglove.SceneUpdate adding entity `route-<index>`: the route as a line strip, waypoints as spheres."""
    color = _shade(index)
    empty: list[Any] = []
    entity = {
        "timestamp": timestamp(t_ns), "frame_id": FRAME, "id": f"route-{index}",
        "lifetime": {"sec": 0, "nsec": 0}, "frame_locked": True,
        "metadata": [{"key": "plan", "value": "initial" if index == 0 else f"replan {index}"}],
        "arrows": empty, "cubes": empty, "cylinders": empty, "triangles": empty, "texts": empty, "models": empty,
        "lines": [{"type": 0, "pose": _IDENTITY, "thickness": 0.1, "scale_invariant": False,
                   "points": [_point(e, n) for e, n in path_en], "color": color, "colors": empty, "indices": empty}],
        "spheres": [{"pose": {"position": _point(e, n), "orientation": _IDENTITY["orientation"]},
                     "size": {"x": 0.3, "y": 0.3, "z": 0.3}, "color": color} for e, n in waypoints_en],
    }
    return {"deletions": [], "entities": [entity]}


def route_geojson(waypoints_latlon: list[tuple[float, float]], index: int) -> dict[str, Any]:
    """foxglove.GeoJSON of the route (a LineString through the waypoints) for the Map panel."""
    coords = [[lon, lat] for lat, lon in waypoints_latlon]
    feature = {"type": "Feature", "geometry": {"type": "LineString", "coordinates": coords},
               "properties": {"name": f"route {index}", "style": {"color": "#1e88e5" if index == 0 else "#fb8c00"}}}
    return {"geojson": json.dumps({"type": "FeatureCollection", "features": [feature]})}


def point_cloud(t_ns: int, points_en: np.ndarray) -> dict[str, Any]:
    """foxglove.PointCloud of obstacle points (float32 x, y, z) in the map frame."""
    xyz = np.zeros((len(points_en), 3), dtype="<f4")
    if len(points_en):
        xyz[:, :2] = points_en
    return {"timestamp": timestamp(t_ns), "frame_id": FRAME, "pose": _IDENTITY, "point_stride": 12,
            "fields": [{"name": n, "offset": 4 * i, "type": _FLOAT32} for i, n in enumerate("xyz")],
            "data": base64.b64encode(xyz.tobytes()).decode()}


def log_entry(t_ns: int, level: str, message: str, name: str = "rover-planner") -> dict[str, Any]:
    """foxglove.Log line."""
    return {"timestamp": timestamp(t_ns), "level": LOG_LEVELS[level], "message": message, "name": name,
            "file": "", "line": 0}
