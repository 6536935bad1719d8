"""The ground truth the simulated rover lives in: collisions and lidar ranges.

The world is the mission's `world` grid (`blocked[y, x]`, row 0 south) in metres:
cell (x, y) covers [x, x+1) * resolution east and [y, y+1) * resolution north.
The rover cannot leave the map (a collision, as at a fence), but the lidar sees
nothing there: the map's edge is not an obstacle to discover.

Example:
    >>> import numpy as np
    >>> w = World(np.zeros((10, 10), dtype=bool), 1.0)
    >>> w.blocked[:, 7] = True                     # a wall at x = 7 m
    >>> w.collides(6.8, 5.0, 0.3), w.collides(5.0, 5.0, 0.3)
    (True, False)
    >>> d = w.scan(5.0, 5.0, 90.0, 8.0, np.array([0.0, 180.0]))
    >>> [round(float(v), 1) for v in d]           # ahead (east) the wall 2 m off; behind, nothing
    [2.0, inf]
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit


@dataclass(frozen=True)
class World:
    """True obstacles on a grid of `resolution` metres per cell."""

    blocked: np.ndarray
    resolution: float

    def collides(self, x: float, y: float, radius: float) -> bool:
        """Whether a disc of `radius` metres at (x, y) overlaps a blocked cell or leaves the map."""
        return bool(_collides(self.blocked, self.resolution, x, y, radius))

    def scan(self, x: float, y: float, heading: float, range_m: float, angles: np.ndarray) -> np.ndarray:
        """Distance (m) to the first obstacle along each ray at `angles` (degrees clockwise
        from `heading`); inf where nothing lies within `range_m`."""
        return _scan(self.blocked, self.resolution, x, y, heading, range_m, np.asarray(angles, dtype=np.float64))


def discs_in_view(x: float, y: float, heading: float, range_m: float, angles: np.ndarray,
                  discs: np.ndarray) -> np.ndarray:
    """Distance (m) along each ray at `angles` (degrees clockwise from `heading`) from (x, y) to the first of
    `discs` (rows east, north, radius: the other rovers of a fleet) it meets; inf where none lies within
    `range_m`.

    >>> d = discs_in_view(0.0, 0.0, 0.0, 8.0, np.array([0.0, 90.0]), np.array([[0.0, 3.0, 0.5]]))
    >>> [round(float(v), 2) for v in d]           # ahead (north) a rover 3 m off, 0.5 m wide: its edge at 2.5
    [2.5, inf]
    """
    rad = np.radians(heading + np.asarray(angles, dtype=np.float64))
    ux, uy = np.sin(rad), np.cos(rad)
    out = np.full(len(rad), np.inf)
    for ox, oy, r in discs:
        dx, dy = ox - x, oy - y
        along = dx * ux + dy * uy
        off2 = dx * dx + dy * dy - along * along  # squared distance of the disc's centre from each ray
        t = np.maximum(along - np.sqrt(np.maximum(r * r - off2, 0.0)), 0.0)
        out = np.where((off2 <= r * r) & (along > 0) & (t <= range_m), np.minimum(out, t), out)
    return out


def warm_up() -> None:
    """Load the compiled kernels (from numba's cache, or compile them): a simulator forked after this starts
    without that cost."""
    w = World(np.zeros((2, 2), dtype=bool), 1.0)
    w.collides(1.0, 1.0, 0.3)
    w.scan(1.0, 1.0, 0.0, 1.0, np.zeros(1))


# Compiled: the simulator checks the footprint every quarter cell of every step and casts 72 rays
# ten times a second, which in numpy took a third of its step time.
@njit(cache=True)
def _collides(blocked: np.ndarray, r: float, x: float, y: float, radius: float) -> bool:
    h, w = blocked.shape
    if x - radius < 0 or y - radius < 0 or x + radius > w * r or y + radius > h * r:
        return True
    reach = max(radius, 1e-9)  # a zero radius is a point: it collides inside a blocked cell
    for cy in range(int((y - radius) // r), int((y + radius) // r) + 1):
        for cx in range(int((x - radius) // r), int((x + radius) // r) + 1):
            if blocked[cy, cx]:
                # Nearest point of the blocked cell's square to the disc centre.
                nx = min(max(x, cx * r), (cx + 1) * r)
                ny = min(max(y, cy * r), (cy + 1) * r)
                if math.hypot(nx - x, ny - y) < reach:
                    return True
    return False


@njit(cache=True)
def _slab_entry(origin: float, direction: float, lo: float, hi: float) -> float:
    """Ray parameter where the ray enters the slab [lo, hi] (-inf when parallel to it)."""
    if direction == 0.0:
        return -math.inf
    return min((lo - origin) / direction, (hi - origin) / direction)


@njit(cache=True)
def _scan(blocked: np.ndarray, r: float, x: float, y: float, heading: float, range_m: float,
          angles: np.ndarray) -> np.ndarray:
    h, w = blocked.shape
    step = r / 4.0
    n = math.ceil((range_m - step / 2) / step)  # samples at step, 2 step, .. below range + step / 2
    out = np.full(len(angles), np.inf)
    for i in range(len(angles)):
        rad = math.radians(heading + angles[i])
        dx, dy = math.sin(rad), math.cos(rad)
        for j in range(n):
            t = step * (j + 1)
            hx, hy = x + dx * t, y + dy * t
            cx, cy = math.floor(hx / r), math.floor(hy / r)
            if 0 <= cx < w and 0 <= cy < h and blocked[cy, cx]:
                # Sampling finds the first blocked cell; the slab method gives the exact distance into it.
                entry = max(_slab_entry(x, dx, cx * r, cx * r + r), _slab_entry(y, dy, cy * r, cy * r + r))
                out[i] = min(max(entry, 0.0), t)
                break
    return out
