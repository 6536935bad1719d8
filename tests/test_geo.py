"""Lat/lon conversion against GeographicLib's geodesics (an independent WGS84 reference), and the
scalar frame against pymap3d, whose formulas it repeats."""

from __future__ import annotations

import math

import numpy as np
import pymap3d
from geographiclib.geodesic import Geodesic
from hypothesis import given, settings
from hypothesis import strategies as st

from rover_planner.mission.geo import GeoPoint, LocalFrame, cells_to_geo, enu_to_geo, geo_to_enu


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


@settings(max_examples=500, deadline=None)
@given(st.floats(-89.9, 89.9), st.floats(-180, 180), st.floats(-100, 4000), st.floats(-3000, 3000),
       st.floats(-3000, 3000), st.floats(-50, 50))
def test_local_frame_agrees_with_pymap3d(lat: float, lon: float, alt: float, east: float, north: float,
                                         up: float) -> None:
    # The same formulas in scalar arithmetic: nanometres apart over a few km, so that the 1e-7 degree
    # integers a vehicle reports come out the same (a drive is compared frame for frame).
    origin = GeoPoint(lat, lon, alt)
    frame = LocalFrame(origin)
    p = frame.to_geo(east, north, up)
    ref = pymap3d.enu2geodetic(east, north, up, lat, lon, alt)
    ground_m = Geodesic.WGS84.Inverse(p.lat, p.lon, float(ref[0]), float(ref[1]))["s12"]
    assert ground_m < 1e-6 and abs(p.alt - float(ref[2])) < 1e-6
    back = frame.to_enu(p)
    ref_back = pymap3d.geodetic2enu(p.lat, p.lon, p.alt, lat, lon, alt)
    assert all(abs(a - float(b)) < 1e-6 for a, b in zip(back, ref_back, strict=True))


def test_local_frame_on_the_axis_and_at_the_pole() -> None:
    # pymap3d's special cases: on the polar axis the latitude is +-90 degrees, at the centre 0.
    for lat, up in ((90.0, 0.0), (-90.0, 0.0), (90.0, -6356752.31424518)):
        p = LocalFrame(GeoPoint(lat, 0.0, 0.0)).to_geo(0.0, 0.0, up)
        ref = pymap3d.enu2geodetic(0.0, 0.0, up, lat, 0.0, 0.0)
        assert abs(p.lat - float(ref[0])) < 1e-9 and abs(p.alt - float(ref[2])) < 1e-6
