"""Geo-referencing: map metres (east, north) <-> WGS84 latitude/longitude.

A mission's `origin` is the geodetic position of the south-west corner of cell
(0, 0). Points are converted through a local East-North-Up tangent plane at
that origin (exact ellipsoidal ENU via ECEF), which is accurate to well under a
centimetre over the few kilometres a rover site spans. Arrays go through pymap3d;
single points through `LocalFrame`, the same formulas (pymap3d's, You 2000 for
ECEF to geodetic) in scalar float arithmetic with the origin's ECEF position and
sines kept: the simulator converts its position every telemetry period and the
planner every report, and pymap3d's numpy path costs ~0.3 ms a call on scalars.

Example:
    >>> o = GeoPoint(lat=52.0, lon=4.0, alt=0.0)
    >>> p = enu_to_geo(o, 100.0, 0.0)
    >>> round(p.lon, 6), round(p.lat, 6)
    (4.001456, 52.0)
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import pymap3d

# WGS84, as pymap3d's Ellipsoid.from_name("wgs84") gives them
_A = 6378137.0
_B = 6356752.31424518
_E2 = _A**2 - _B**2  # squared linear eccentricity
_NEAR_ZERO = 1e-8  # numpy.isclose(v, 0), as pymap3d tests it


@dataclass(frozen=True)
class GeoPoint:
    """A WGS84 position: degrees, and altitude in metres (relative to home for missions)."""

    lat: float
    lon: float
    alt: float = 0.0


def _ecef(lat: float, lon: float, alt: float) -> tuple[float, float, float]:
    """pymap3d.geodetic2ecef (degrees), operation for operation."""
    lat, lon = math.radians(lat), math.radians(lon)
    n = _A**2 / math.hypot(_A * math.cos(lat), _B * math.sin(lat))  # prime vertical radius of curvature
    return ((n + alt) * math.cos(lat) * math.cos(lon), (n + alt) * math.cos(lat) * math.sin(lon),
            (n * (_B / _A) ** 2 + alt) * math.sin(lat))


class LocalFrame:
    """The East-North-Up frame at `origin`: exact conversions of single points both ways.

    >>> f = LocalFrame(GeoPoint(52.0, 4.0, 0.0))
    >>> p = f.to_geo(100.0, 0.0)
    >>> round(p.lon, 6), round(p.lat, 6)
    (4.001456, 52.0)
    >>> east, north, up = f.to_enu(p)
    >>> abs(east - 100.0) < 1e-9 and abs(north) < 1e-9 and abs(up) < 1e-9
    True
    """

    def __init__(self, origin: GeoPoint) -> None:
        self.origin = origin
        self.x0, self.y0, self.z0 = _ecef(origin.lat, origin.lon, origin.alt)
        lat0, lon0 = math.radians(origin.lat), math.radians(origin.lon)
        self.sin_lat, self.cos_lat = math.sin(lat0), math.cos(lat0)
        self.sin_lon, self.cos_lon = math.sin(lon0), math.cos(lon0)

    def to_geo(self, east_m: float, north_m: float, up_m: float = 0.0) -> GeoPoint:
        """Geodetic position of a point given in metres east/north/up of the origin (pymap3d.enu2geodetic)."""
        t = self.cos_lat * up_m - self.sin_lat * north_m
        w = self.sin_lat * up_m + self.cos_lat * north_m
        x = self.x0 + (self.cos_lon * t - self.sin_lon * east_m)
        y = self.y0 + (self.sin_lon * t + self.cos_lon * east_m)
        z = self.z0 + w
        # You (2000), "Transformation of Cartesian to Geodetic Coordinates without Iterations", eqn. 4 and 13
        r = math.sqrt(x**2 + y**2 + z**2)
        e = math.sqrt(_E2)
        u = math.sqrt(0.5 * (r**2 - e**2) + 0.5 * math.hypot(r**2 - e**2, 2 * e * z))
        hxy = math.hypot(x, y)
        hue = math.hypot(u, e)
        if abs(u) <= _NEAR_ZERO or abs(hxy) <= _NEAR_ZERO:  # at the centre or on the polar axis
            beta = 0.0 if abs(z) <= _NEAR_ZERO else math.copysign(math.pi / 2, z)
        else:
            beta = math.atan(hue / u * z / hxy)
            beta += ((_B * u - _A * hue + e**2) * math.sin(beta)) / (_A * hue * 1 / math.cos(beta)
                                                                       - e**2 * math.cos(beta))
        lim = math.pi / 2 - sys.float_info.epsilon
        lat = math.pi / 2 if beta >= lim else -math.pi / 2 if beta <= -lim else math.atan(_A / _B * math.tan(beta))
        cos_beta = 0.0 if abs(beta) >= lim else math.cos(beta)
        alt = math.hypot(z - _B * math.sin(beta), hxy - _A * cos_beta)
        if x**2 / _A**2 + y**2 / _A**2 + z**2 / _B**2 < 1:  # inside the ellipsoid
            alt = -alt
        return GeoPoint(math.degrees(lat), math.degrees(math.atan2(y, x)), alt)

    def to_enu(self, point: GeoPoint) -> tuple[float, float, float]:
        """Metres east, north, up of `point` relative to the origin (pymap3d.geodetic2enu)."""
        x, y, z = _ecef(point.lat, point.lon, point.alt)
        u, v, w = x - self.x0, y - self.y0, z - self.z0
        t = self.cos_lon * u + self.sin_lon * v
        east = -self.sin_lon * u + self.cos_lon * v
        up = self.cos_lat * t + self.sin_lat * w
        north = -self.sin_lat * t + self.cos_lat * w
        return east, north, up


@lru_cache(maxsize=64)
def local_frame(origin: GeoPoint) -> LocalFrame:
    """The frame at `origin`, made once: a program converts around one or a few origins."""
    return LocalFrame(origin)


def enu_to_geo(origin: GeoPoint, east_m: float, north_m: float, up_m: float = 0.0) -> GeoPoint:
    """Geodetic position of a point given in metres east/north/up of `origin`."""
    return local_frame(origin).to_geo(east_m, north_m, up_m)


def geo_to_enu(origin: GeoPoint, point: GeoPoint) -> tuple[float, float, float]:
    """Metres east, north, up of `point` relative to `origin`."""
    return local_frame(origin).to_enu(point)


def geo_to_enu_arrays(origin: GeoPoint, lat: np.ndarray, lon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Metres east and north of `origin` for arrays of latitudes and longitudes (at the origin's altitude)."""
    lat = np.asarray(lat, dtype=float)
    e, n, _ = pymap3d.geodetic2enu(lat, np.asarray(lon, dtype=float), np.full_like(lat, origin.alt),
                                   origin.lat, origin.lon, origin.alt)
    return np.asarray(e, dtype=float), np.asarray(n, dtype=float)


def cell_centre_m(x: float, y: float, resolution: float) -> tuple[float, float]:
    """Metres east/north of the map's south-west corner to the centre of cell (x, y)."""
    return (x + 0.5) * resolution, (y + 0.5) * resolution


def cells_to_geo(origin: GeoPoint, cells: np.ndarray, resolution: float) -> list[GeoPoint]:
    """Geodetic positions of the centres of `cells` (an (N, 2) array of x, y)."""
    cells = np.asarray(cells, dtype=float).reshape(-1, 2)
    east = (cells[:, 0] + 0.5) * resolution
    north = (cells[:, 1] + 0.5) * resolution
    lat, lon, _ = pymap3d.enu2geodetic(east, north, np.zeros_like(east), origin.lat, origin.lon, origin.alt)
    return [GeoPoint(float(a), float(b), 0.0) for a, b in zip(np.atleast_1d(lat), np.atleast_1d(lon), strict=True)]
