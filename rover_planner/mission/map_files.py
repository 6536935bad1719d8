"""Map sources read from disk or text: inline ASCII, ROS map_server, Moving AI `.map`.

Every loader returns `blocked[y, x]` with row 0 at the south (images and Moving
AI files store the north row first, so they are flipped here) and raises
MapError naming the file, the line or field, and the value on bad input.

Example:
    >>> parse_ascii("..#\\n...", "inline").astype(int).tolist()   # last row is y = 0
    [[0, 0, 0], [0, 0, 1]]
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml
from PIL import Image, UnidentifiedImageError

from rover_planner.common.errors import MapError
from rover_planner.planning.grid import MAX_CELLS

MOVINGAI_PASSABLE = frozenset(".GS")
MOVINGAI_BLOCKED = frozenset("@OTW")


def _check_size(source: str, width: int, height: int) -> None:
    if width <= 0 or height <= 0:
        raise MapError(source, "size", f"{width}x{height}", "a map needs at least one cell")
    if width * height > MAX_CELLS:
        raise MapError(source, "size", f"{width}x{height}", f"more than the {MAX_CELLS} cells a map may have")


def parse_ascii(text: str, source: str, field: str = "map.ascii") -> np.ndarray:
    """Rows of `.` (free) and `#` (blocked), north row first; the last row is y = 0."""
    rows = [line.strip() for line in text.strip("\n").splitlines() if line.strip()]
    if not rows:
        raise MapError(source, field, "''", "no rows")
    width = len(rows[0])
    _check_size(source, width, len(rows))
    for i, row in enumerate(rows):
        if len(row) != width:
            raise MapError(source, f"{field} row {i + 1}", repr(row), f"has {len(row)} cells, the first has {width}")
        bad = set(row) - {".", "#"}
        if bad:
            raise MapError(
                source, f"{field} row {i + 1}", repr(sorted(bad)[0]), "use '.' for free and '#' for blocked"
            )
    grid = np.array([[c == "#" for c in row] for row in rows], dtype=bool)
    return grid[::-1].copy()


def load_movingai(path: Path) -> np.ndarray:
    """A Moving AI benchmark `.map` (octile). Its row r is our y = height - 1 - r."""
    src = str(path)
    try:
        lines = path.read_text(encoding="ascii").splitlines()
    except (OSError, UnicodeDecodeError) as e:
        raise MapError(src, None, "", f"cannot read Moving AI map: {e}") from None
    header: dict[str, str] = {}
    i = 0
    while i < len(lines) and lines[i].strip() != "map":
        parts = lines[i].split()
        if len(parts) != 2:
            raise MapError(src, f"line {i + 1}", repr(lines[i]), "expected 'type octile', 'height H', 'width W', 'map'")
        header[parts[0]] = parts[1]
        i += 1
    for key in ("height", "width"):
        if key not in header:
            raise MapError(src, key, "missing", "the header must give height and width before 'map'")
        if not header[key].isdigit():
            raise MapError(src, key, header[key], "not a whole number")
    height, width = int(header["height"]), int(header["width"])
    _check_size(src, width, height)
    rows = lines[i + 1 : i + 1 + height]
    if len(rows) != height:
        raise MapError(src, "height", height, f"the file has only {len(rows)} map rows")
    extra = [line for line in lines[i + 1 + height :] if line.strip()]
    if extra:
        raise MapError(src, "height", height, f"the file has {height + len(extra)} map rows")
    grid = np.zeros((height, width), dtype=bool)
    for r, row in enumerate(rows):
        row = row.rstrip("\r\n")
        if len(row) != width:
            raise MapError(src, f"line {i + 2 + r}", f"{len(row)} cells", f"width is {width}")
        bad = set(row) - MOVINGAI_PASSABLE - MOVINGAI_BLOCKED
        if bad:
            raise MapError(src, f"line {i + 2 + r}", repr(sorted(bad)[0]), "not a Moving AI terrain character")
        grid[r] = [c in MOVINGAI_BLOCKED for c in row]
    return grid[::-1].copy()


@dataclass(frozen=True)
class RosMap:
    """A ROS map_server map: occupancy, cell size, and the map-frame pose of its lower-left pixel."""

    blocked: np.ndarray
    unknown: np.ndarray
    resolution: float
    origin_xy: tuple[float, float]


def _ros_number(src: str, meta: dict, key: str, default: float | None = None) -> float:
    value = meta.get(key, default)
    if value is None:
        raise MapError(src, key, "missing", "required by the ROS map_server format")
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise MapError(src, key, repr(value), "must be a finite number")
    return float(value)


def load_ros_map(path: Path) -> RosMap:
    """A ROS map_server map: `map.yaml` naming a PGM/PNG image, read as map_server's trinary mode."""
    src = str(path)
    try:
        meta = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as e:
        raise MapError(src, None, "", f"cannot read ROS map yaml: {e}") from None
    except yaml.YAMLError as e:
        raise MapError(src, None, "", f"not valid YAML: {str(e).splitlines()[0]}") from None
    if not isinstance(meta, dict):
        raise MapError(src, None, repr(meta)[:40], "a ROS map yaml must be a mapping")
    known = {"image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh", "mode"}
    for key in meta:
        if key not in known:
            raise MapError(src, str(key), repr(meta[key]), f"unknown ROS map field; known: {', '.join(sorted(known))}")
    if not isinstance(meta.get("image"), str):
        raise MapError(src, "image", repr(meta.get("image")), "must name the PGM/PNG image file")
    resolution = _ros_number(src, meta, "resolution")
    if resolution <= 0:
        raise MapError(src, "resolution", resolution, "must be > 0 metres per cell")
    origin = meta.get("origin", [0.0, 0.0, 0.0])
    if not (isinstance(origin, list) and len(origin) == 3
            and all(isinstance(v, int | float) and not isinstance(v, bool) and np.isfinite(v) for v in origin)):
        raise MapError(src, "origin", repr(origin), "must be [x, y, yaw]")
    negate = meta.get("negate", 0)
    if negate not in (0, 1):
        raise MapError(src, "negate", repr(negate), "must be 0 or 1")
    occ_t = _ros_number(src, meta, "occupied_thresh", 0.65)
    free_t = _ros_number(src, meta, "free_thresh", 0.196)
    if not 0 <= free_t <= occ_t <= 1:
        raise MapError(src, "free_thresh", free_t, f"need 0 <= free_thresh <= occupied_thresh ({occ_t}) <= 1")
    mode = meta.get("mode", "trinary")
    if mode not in ("trinary", "scale", "raw"):
        raise MapError(src, "mode", repr(mode), "must be trinary, scale or raw")

    image_path = (path.parent / meta["image"]).resolve()
    try:
        with Image.open(image_path) as img:
            _check_size(str(image_path), img.width, img.height)
            pixels = np.asarray(img.convert("RGB"), dtype=np.float64).mean(axis=2)
    except FileNotFoundError:
        raise MapError(src, "image", meta["image"], f"file not found ({image_path})") from None
    except Image.DecompressionBombError:
        raise MapError(src, "image", meta["image"], f"image is larger than the {MAX_CELLS} cells a map may have") \
            from None
    except (UnidentifiedImageError, OSError, ValueError) as e:
        raise MapError(src, "image", meta["image"], f"unreadable image: {e}") from None
    # raw: pixel values are occupancy percentages, as map_server publishes them.
    occupancy = pixels / 100.0 if mode == "raw" else pixels / 255.0 if negate else (255.0 - pixels) / 255.0
    blocked = occupancy > occ_t
    unknown = ~blocked & (occupancy >= free_t)
    return RosMap(blocked[::-1].copy(), unknown[::-1].copy(), resolution, (float(origin[0]), float(origin[1])))
