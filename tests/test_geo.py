"""Lat/lon conversion against GeographicLib's geodesics (an independent WGS84 reference)."""

from __future__ import annotations

import math

import numpy as np
from geographiclib.geodesic import Geodesic
from hypothesis import given, settings
from hypothesis import strategies as st

from rover_planner.mission.geo import GeoPoint, cells_to_geo, enu_to_geo, geo_to_enu


@settings(max_examples=300, deadline=None)
@given(st.floats(-80, 80), st.floats(-180, 180), st.floats(-2000, 2000), st.floats(-2000, 2000))
def test_enu_to_geo_within_1cm_of_geodesic_reference(lat: float, lon: float, east: float, north: float) -> None:
    # On the ellipsoid (alt 0) the geodesic is exact; over 2 km the tangent plane departs
    # from it by far less than a centimetre horizontally.
    origin = GeoPoint(lat, lon, 0.0)
    p = enu_to_geo(origin, east, north)
    ref = Geodesic.WGS84.Direct(lat, lon, math.degrees(math.atan2(east, north)), math.hypot(east, north))
    miss = Geodesic.WGS84.Inverse(p.lat, p.lon, ref["lat2"], ref["lon2"])["s12"]
    assert miss < 0.01, f"{miss * 100:.2f} cm off"


@settings(max_examples=200, deadline=None)
@given(st.floats(-80, 80), st.floats(-180, 180), st.floats(-2000, 2000), st.floats(-2000, 2000),
       st.floats(-100, 4000))
def test_geo_round_trip_at_altitude(lat: float, lon: float, east: float, north: float, alt: float) -> None:
    # Map metres are ground metres at the site's altitude, so the round trip must be exact there.
    origin = GeoPoint(lat, lon, alt)
    back = geo_to_enu(origin, enu_to_geo(origin, east, north))
    assert abs(back[0] - east) < 1e-6 and abs(back[1] - north) < 1e-6


def test_cells_to_geo_uses_cell_centres() -> None:
    origin = GeoPoint(-35.363262, 149.165237, 584.0)
    (p,) = cells_to_geo(origin, np.array([[3, 1]]), 0.5)
    e, n, _ = geo_to_enu(origin, GeoPoint(p.lat, p.lon, origin.alt))  # waypoint alts are relative
    assert abs(e - 1.75) < 1e-6 and abs(n - 0.75) < 1e-6
