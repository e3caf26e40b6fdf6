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
    """The point ``north_m`` / ``east_m`` away from (lat, lon) on the sphere (small offsets;
    used to lay out simulated pads)."""
    dlat = math.degrees(north_m / EARTH_MEAN_RADIUS_M)
    dlon = math.degrees(east_m / (EARTH_MEAN_RADIUS_M * max(1e-12, math.cos(math.radians(lat_deg)))))
    lat = max(-90.0, min(90.0, lat_deg + dlat))
    lon = (lon_deg + dlon + 180.0) % 360.0 - 180.0
    return lat, lon
