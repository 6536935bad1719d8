"""Geo-referencing: map metres (east, north) <-> WGS84 latitude/longitude.

A mission's `origin` is the geodetic position of the south-west corner of cell
(0, 0). Points are converted through a local East-North-Up tangent plane at
that origin (pymap3d, exact ellipsoidal ENU via ECEF), which is accurate to
well under a centimetre over the few kilometres a rover site spans.

Example:
    >>> o = GeoPoint(lat=52.0, lon=4.0, alt=0.0)
    >>> p = enu_to_geo(o, 100.0, 0.0)
    >>> round(p.lon, 6), round(p.lat, 6)
    (4.001456, 52.0)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d


@dataclass(frozen=True)
class GeoPoint:
    """A WGS84 position: degrees, and altitude in metres (relative to home for missions)."""

    lat: float
    lon: float
    alt: float = 0.0


def enu_to_geo(origin: GeoPoint, east_m: float, north_m: float, up_m: float = 0.0) -> GeoPoint:
    """Geodetic position of a point given in metres east/north/up of `origin`."""
    lat, lon, alt = pymap3d.enu2geodetic(east_m, north_m, up_m, origin.lat, origin.lon, origin.alt)
    return GeoPoint(float(lat), float(lon), float(alt))


def geo_to_enu(origin: GeoPoint, point: GeoPoint) -> tuple[float, float, float]:
    """Metres east, north, up of `point` relative to `origin`."""
    e, n, u = pymap3d.geodetic2enu(point.lat, point.lon, point.alt, origin.lat, origin.lon, origin.alt)
    return float(e), float(n), float(u)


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
