"""Great-circle distance and the small-offset helper."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from registry.geo import EARTH_MEAN_RADIUS_M, great_circle_m, offset_deg

LAT = st.floats(min_value=-89.0, max_value=89.0)
LON = st.floats(min_value=-180.0, max_value=180.0)


def test_one_degree_of_latitude_is_r_times_pi_over_180():
    assert great_circle_m(10.0, 20.0, 11.0, 20.0) == pytest_approx(EARTH_MEAN_RADIUS_M * math.pi / 180.0)


def test_quarter_of_the_equator_and_antipodes():
    assert great_circle_m(0.0, 0.0, 0.0, 90.0) == pytest_approx(EARTH_MEAN_RADIUS_M * math.pi / 2.0)
    assert great_circle_m(0.0, 0.0, 0.0, 180.0) == pytest_approx(EARTH_MEAN_RADIUS_M * math.pi)
    assert great_circle_m(90.0, 0.0, -90.0, 0.0) == pytest_approx(EARTH_MEAN_RADIUS_M * math.pi)


def test_across_the_antimeridian_is_short():
    assert great_circle_m(0.0, 179.9, 0.0, -179.9) == pytest_approx(EARTH_MEAN_RADIUS_M * math.radians(0.2))


def test_munich_to_berlin_matches_the_published_distance():
    # Marienplatz to Brandenburger Tor: about 504 km great-circle distance.
    d = great_circle_m(48.1374, 11.5755, 52.5163, 13.3777)
    assert 500_000 < d < 508_000


@given(LAT, LON, LAT, LON)
def test_symmetric_and_bounded(lat1, lon1, lat2, lon2):
    d = great_circle_m(lat1, lon1, lat2, lon2)
    assert d == pytest_approx(great_circle_m(lat2, lon2, lat1, lon1), abs=1e-6)
    assert 0.0 <= d <= math.pi * EARTH_MEAN_RADIUS_M + 1e-6


@given(LAT, LON, st.floats(min_value=-5000, max_value=5000), st.floats(min_value=-5000, max_value=5000))
def test_offset_lands_at_the_requested_distance(lat, lon, north_m, east_m):
    lat2, lon2 = offset_deg(lat, lon, north_m, east_m)
    want = math.hypot(north_m, east_m)
    # the great-circle destination: the distance comes back to round-off, at any latitude
    assert abs(great_circle_m(lat, lon, lat2, lon2) - want) <= 1e-6 * want + 1e-3
    assert -90.0 <= lat2 <= 90.0 and -180.0 <= lon2 < 180.0


def test_offset_near_the_pole_is_the_distance_asked_for():
    # the flat offset of degrees this replaced put "5 km east of 89.99 N" 1.73 km away
    lat2, lon2 = offset_deg(89.99, 10.0, 0.0, 5000.0)
    assert great_circle_m(89.99, 10.0, lat2, lon2) == pytest_approx(5000.0, abs=1e-3)
    # and north is north: along the meridian, by d / R
    lat3, lon3 = offset_deg(48.0, 11.0, 1000.0, 0.0)
    assert lon3 == pytest_approx(11.0) and lat3 == pytest_approx(48.0 + math.degrees(1000.0 / EARTH_MEAN_RADIUS_M))


def pytest_approx(v, **kw):
    import pytest

    return pytest.approx(v, rel=1e-9, **kw)
