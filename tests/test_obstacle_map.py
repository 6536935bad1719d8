"""Lidar fusion kernels against plain reformulations: brute force over the whole grid, Python sets,
and the geometry of a reading (range and bearing from the rover)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from rover_planner.planning.obstacle_map import UNKNOWN, across_edges, cells_hit, obstacle_points, off_known


def _random_case(seed: int) -> tuple[np.ndarray, float, np.ndarray]:
    rng = np.random.default_rng(seed)
    h, w = (int(v) for v in rng.integers(3, 30, 2))
    blocked = rng.random((h, w)) < rng.random() * 0.5
    res = float(rng.choice([0.1, 0.25, 0.5, 1.0]))
    pts = rng.uniform(-2.0, max(h, w) * res + 2.0, (int(rng.integers(0, 60)), 2))
    if seed % 2:  # next to cell edges, where the tolerance decides
        pts = np.round(pts / res) * res + rng.uniform(-0.06, 0.06, pts.shape)
    return blocked, res, pts


@pytest.mark.parametrize("seed", range(200))
def test_off_known_is_the_distance_to_every_blocked_square(seed: int) -> None:
    blocked, res, pts = _random_case(seed)
    tol = 0.05
    ys, xs = np.nonzero(blocked)
    lo_x, lo_y = xs * res, ys * res  # each blocked cell's square, all of them at once
    ex = np.maximum(np.maximum(lo_x[None, :] - pts[:, :1], pts[:, :1] - (lo_x[None, :] + res)), 0.0)
    ey = np.maximum(np.maximum(lo_y[None, :] - pts[:, 1:], pts[:, 1:] - (lo_y[None, :] + res)), 0.0)
    near = (np.hypot(ex, ey) <= tol).any(axis=1) if len(xs) else np.zeros(len(pts), dtype=bool)
    assert off_known(pts, blocked, res, tol).tolist() == (~near).tolist()


@pytest.mark.parametrize("seed", range(200))
def test_cells_hit_are_the_distinct_cells_in_order(seed: int) -> None:
    blocked, res, pts = _random_case(seed)
    h, w = blocked.shape
    want = sorted({(math.floor(x / res), math.floor(y / res)) for x, y in pts.tolist()}
                  & {(x, y) for x in range(w) for y in range(h)})
    got = cells_hit(pts, res, blocked.shape)
    assert got.dtype == np.int64 and got.shape == (len(want), 2)
    assert [tuple(c) for c in got.tolist()] == want


@pytest.mark.parametrize("body_frame", [True, False])
def test_obstacle_points_lie_at_the_range_and_bearing_read(body_frame: bool) -> None:
    rng = np.random.default_rng(7)
    d = rng.integers(0, 1300, 72)
    d[rng.random(72) < 0.2] = UNKNOWN
    x, y, heading, offset = 12.5, 7.25, 33.0, -2.5
    pts = obstacle_points(x, y, heading, d, 5.0, offset, 20, 1200, body_frame)
    kept = [i for i in range(72) if 20 <= d[i] <= 1200]
    assert pts.shape == (len(kept), 2)
    for (px, py), i in zip(pts.tolist(), kept, strict=True):
        assert math.hypot(px - x, py - y) == pytest.approx(d[i] / 100 + 0.01, abs=1e-9)
        bearing = math.degrees(math.atan2(px - x, py - y))
        want = offset + 5.0 * i + (heading if body_frame else 0.0)
        assert (bearing - want + 180.0) % 360.0 - 180.0 == pytest.approx(0.0, abs=1e-9)


def _first_blocked(blocked: np.ndarray, res: float, x: float, y: float, bearing: float) -> float | None:
    """Distance along a ray (compass `bearing` from (x, y)) to the first blocked cell's face, stepping 0.5 mm."""
    h, w = blocked.shape
    dx, dy = math.sin(math.radians(bearing)), math.cos(math.radians(bearing))
    for i in range(1, int(40 * res / 0.0005)):
        d = i * 0.0005
        cx, cy = math.floor((x + d * dx) / res), math.floor((y + d * dy) / res)
        if not (0 <= cx < w and 0 <= cy < h):
            return None
        if blocked[cy, cx]:
            return d
    return None


@pytest.mark.parametrize("seed", range(40))
def test_a_reading_lands_in_the_blocked_cell_its_ray_met_even_grazing_a_face(seed: int) -> None:
    """A ray to a cell-aligned obstacle, its range in whole cm and the pose 1 cm off: across_edges puts every
    reading it keeps in a blocked cell, and keeps all but those at a corner. (Floored into cells as they
    are, grazing readings land in the free cell before the face: counted, so that this test is seen to have
    something to catch.)"""
    rng = np.random.default_rng(seed)
    res = float(rng.choice([0.25, 0.5, 1.0]))
    blocked = rng.random((12, 12)) < 0.2
    free = np.argwhere(~blocked)
    cy, cx = free[rng.integers(len(free))]
    x, y = (cx + rng.uniform(0.2, 0.8)) * res, (cy + rng.uniform(0.2, 0.8)) * res
    missed_raw = placed = readings = 0
    for bearing in rng.uniform(0.0, 360.0, 30):
        d = _first_blocked(blocked, res, x, y, float(bearing))
        if d is None:
            continue
        reading = np.array([math.floor(d * 100)])  # whole cm
        px, py = x + rng.uniform(-0.01, 0.01), y + rng.uniform(-0.01, 0.01)  # where the planner thinks it is
        pts = obstacle_points(px, py, float(bearing), reading, 5.0, 0.0, 0, 4000, body_frame=True)
        for hx, hy in cells_hit(across_edges(pts, (px, py), res, 0.025), res, blocked.shape).tolist():
            assert blocked[hy, hx], (bearing, d, pts.tolist())
            placed += 1
        (rx, ry), = cells_hit(pts, res, blocked.shape).tolist()
        missed_raw += not blocked[ry, rx]
        readings += 1
    assert placed >= 0.6 * readings  # only readings at a corner are left out
    if seed == 0:
        assert missed_raw > 0
