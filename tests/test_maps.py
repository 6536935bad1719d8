"""Map sources and obstacle shapes: orientation, ROS map_server semantics, supercover lines."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import MISSIONS
from hypothesis import given, settings
from hypothesis import strategies as st
from PIL import Image

from rover_planner.common.errors import MapError
from rover_planner.mission.map_files import load_movingai, load_ros_map, parse_ascii
from rover_planner.planning.astar import astar
from rover_planner.planning.grid import inflate
from rover_planner.planning.shapes import circle_mask, polygon_mask, rect_mask, segment_mask


def test_ascii_last_row_is_south() -> None:
    grid = parse_ascii("#..\n...\n..#", "t")
    assert grid[0, 2] and grid[2, 0] and grid.sum() == 2


def test_movingai_rows_are_flipped(tmp_path: Path) -> None:
    p = tmp_path / "m.map"
    p.write_text("type octile\nheight 2\nwidth 3\nmap\n@..\n..T\n")
    grid = load_movingai(p)
    assert grid.tolist() == [[False, False, True], [True, False, False]]


def _ros(tmp_path: Path, pixels: np.ndarray, **meta: object) -> Path:
    Image.fromarray(pixels.astype(np.uint8)).save(tmp_path / "m.png")
    fields = {"image": "m.png", "resolution": 0.05, "origin": [0.0, 0.0, 0.0], **meta}
    (tmp_path / "m.yaml").write_text("\n".join(f"{k}: {v}" for k, v in fields.items()))
    return tmp_path / "m.yaml"


def test_ros_map_trinary_thresholds_and_orientation(tmp_path: Path) -> None:
    # North row first in the image: black (occupied), grey 205 (unknown), white (free).
    pixels = np.array([[0, 205, 254]], dtype=np.uint8).repeat(2, axis=0)
    pixels[0, 2] = 0  # north-east pixel occupied
    m = load_ros_map(_ros(tmp_path, pixels))
    assert m.resolution == 0.05
    assert m.blocked.tolist() == [[True, False, False], [True, False, True]]
    assert m.unknown.tolist() == [[False, True, False], [False, True, False]]


def test_ros_map_negate_inverts(tmp_path: Path) -> None:
    m = load_ros_map(_ros(tmp_path, np.array([[0, 255]]), negate=1))
    assert m.blocked.tolist() == [[False, True]]


def test_bundled_outdoor_map_loads() -> None:
    m = load_ros_map(MISSIONS / "maps" / "outdoor_site.yaml")
    assert m.blocked.shape == (300, 400) and m.resolution == 0.5
    assert 0.02 < m.blocked.mean() < 0.3 and m.unknown.any()


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ("image: nope.png\nresolution: 0.1\n", "image"),
        ("image: m.png\nresolution: -1\n", "resolution"),
        ("image: m.png\nresolution: 0.1\ncolour: red\n", "colour"),
        ("image: m.png\nresolution: 0.1\nnegate: 2\n", "negate"),
        ("image: m.png\nresolution: 0.1\nfree_thresh: 0.9\noccupied_thresh: 0.5\n", "free_thresh"),
        ("image: m.png\nresolution: .inf\n", "resolution"),
        ("image: m.png\nresolution: 0.1\norigin: [0, .nan, 0]\n", "origin"),
        ("image: [\n", None),
    ],
)
def test_ros_map_errors_name_the_field(tmp_path: Path, text: str, field: str | None) -> None:
    Image.fromarray(np.zeros((2, 2), dtype=np.uint8)).save(tmp_path / "m.png")
    (tmp_path / "m.yaml").write_text(text)
    with pytest.raises(MapError) as e:
        load_ros_map(tmp_path / "m.yaml")
    assert e.value.field == field and str(tmp_path / "m.yaml") in str(e.value)


def test_huge_image_is_refused_before_decoding(tmp_path: Path) -> None:
    # A 20000x20000 PGM header with no pixel data: refused from the header alone.
    (tmp_path / "m.pgm").write_bytes(b"P5\n20000 20000\n255\n")
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.1\n")
    with pytest.raises(MapError, match="cells a map may have"):
        load_ros_map(tmp_path / "m.yaml")


def test_unreadable_image(tmp_path: Path) -> None:
    (tmp_path / "m.png").write_bytes(b"not a png at all")
    (tmp_path / "m.yaml").write_text("image: m.png\nresolution: 0.1\n")
    with pytest.raises(MapError, match="unreadable image"):
        load_ros_map(tmp_path / "m.yaml")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("type octile\nheight 2\nwidth 3\nmap\n...\n", "only 1 map rows"),
        ("type octile\nheight 1\nwidth 3\nmap\n..\n", "width is 3"),
        ("type octile\nheight 1\nwidth 3\nmap\n.x.\n", "not a Moving AI terrain"),
        ("type octile\nheight 90000\nwidth 90000\nmap\n", "more than"),
        ("type octile\nheight two\nwidth 3\nmap\n", "not a whole number"),
        ("type octile\nheight 1\nwidth 3\nmap\n...\n...\n", "has 2 map rows"),
    ],
)
def test_movingai_errors(tmp_path: Path, text: str, match: str) -> None:
    (tmp_path / "m.map").write_text(text)
    with pytest.raises(MapError, match=match):
        load_movingai(tmp_path / "m.map")


points = st.tuples(st.floats(-2, 12, allow_nan=False), st.floats(-2, 12, allow_nan=False))


@settings(max_examples=200, deadline=None)
@given(points, points)
def test_segment_covers_every_cell_it_passes(p: tuple[float, float], q: tuple[float, float]) -> None:
    mask = segment_mask((10, 10), p, q)
    for t in np.linspace(0.0, 1.0, 401):
        x, y = p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])
        cx, cy = int(np.floor(x + 0.5)), int(np.floor(y + 0.5))
        if 0 <= cx < 10 and 0 <= cy < 10:
            assert mask[cy, cx], f"segment {p}-{q} passes cell ({cx},{cy}) but does not block it"


@settings(max_examples=100, deadline=None)
@given(st.floats(-0.4, 0.4), st.floats(-0.4, 0.4), st.floats(-0.4, 0.4), st.floats(-0.4, 0.4))
def test_diagonal_wall_has_no_gap_for_8_connected_routes(a: float, b: float, c: float, d: float) -> None:
    # A wall from the south-west corner region to the north-east corner region separates the map.
    blocked = segment_mask((12, 12), (a, b), (11 + c, 11 + d))
    assert astar(blocked, (11, 0), (0, 11), connectivity=8) is None


def test_shapes_touching_semantics() -> None:
    assert rect_mask((5, 5), (1, 1), (2, 3)).sum() == 6
    assert circle_mask((9, 9), (4, 4), 0.0).sum() == 1
    tri = polygon_mask((8, 8), [(1, 1), (6, 1), (3, 5)])
    assert tri[1, 1] and tri[1, 6] and tri[5, 3] and tri[3, 3] and not tri[6, 3]


def test_inflation_keeps_rover_clear() -> None:
    blocked = np.zeros((9, 9), dtype=bool)
    blocked[4, 4] = True
    out = inflate(blocked, 1.2)
    ys, xs = np.nonzero(~out)
    gaps = np.hypot(np.maximum(np.abs(xs - 4) - 0.5, 0), np.maximum(np.abs(ys - 4) - 0.5, 0))
    assert gaps.min() >= 1.2 and out[4, 6] == (1.5 < 1.2) and out[5, 5]
