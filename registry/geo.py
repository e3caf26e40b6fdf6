"""Great-circle distance on a spherical Earth.

    d = 2 R asin( sqrt( sin²(Δφ/2) + cos φ1 cos φ2 sin²(Δλ/2) ) )        (haversine)

with R the IUGG mean Earth radius R1 = 6 371 008.8 m (Moritz, "Geodetic Reference System 1980",
J. Geodesy 74, 2000). Against the WGS84 ellipsoid the sphere errs by at most ~0.5 %, far below
what matters for choosing which pad to divert to.
"""

from __future__ import annotations

import math

EARTH_MEAN_RADIUS_M = 6_371_008.8
HALF_CIRCUMFERENCE_M = math.pi * EARTH_MEAN_RADIUS_M


def great_circle_m(lat1_deg: float, lon1_deg: float, lat2_deg: float, lon2_deg: float) -> float:
    """Distance in metres between two points given in degrees (haversine, clamped for round-off)."""
    phi1, phi2 = math.radians(lat1_deg), math.radians(lat2_deg)
    dphi = phi2 - phi1
    dlam = math.radians(lon2_deg - lon1_deg)
    h = math.sin(dphi / 2.0) ** 2 + math.cos(phi1) * math.cos(phi2) * math.sin(dlam / 2.0) ** 2
    return 2.0 * EARTH_MEAN_RADIUS_M * math.asin(min(1.0, math.sqrt(h)))


def offset_deg(lat_deg: float, lon_deg: float, north_m: float, east_m: float) -> tuple[float, float]:
    """The point ``north_m`` north and ``east_m`` east of (lat, lon): the great-circle destination
    at bearing atan2(east, north) and distance hypot(north, east) on the sphere,

        φ2 = asin( sin φ1 cos δ + cos φ1 sin δ cos θ ),   λ2 = λ1 + atan2( sin θ sin δ cos φ1, cos δ − sin φ1 sin φ2 )

    with δ = d / R, so that :func:`great_circle_m` gives the distance back at any latitude (a flat
    offset of degrees put "5 km east" of latitude 89.99° 1.73 km away). Used to lay out
    simulated pads."""
    d = math.hypot(north_m, east_m)
    if d == 0.0:
        return lat_deg, (lon_deg + 180.0) % 360.0 - 180.0
    theta = math.atan2(east_m, north_m)
    delta = d / EARTH_MEAN_RADIUS_M
    phi1, lam1 = math.radians(lat_deg), math.radians(lon_deg)
    sin_phi2 = math.sin(phi1) * math.cos(delta) + math.cos(phi1) * math.sin(delta) * math.cos(theta)
    phi2 = math.asin(max(-1.0, min(1.0, sin_phi2)))
    lam2 = lam1 + math.atan2(math.sin(theta) * math.sin(delta) * math.cos(phi1),
                             math.cos(delta) - math.sin(phi1) * sin_phi2)
    return math.degrees(phi2), (math.degrees(lam2) + 180.0) % 360.0 - 180.0
