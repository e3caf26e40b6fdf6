"""Numbers in the HTTP API at the resolution they are measured with, not at float noise.

The service computes in floats (``27.99 + 0.0`` can become ``27.990000000000002``); what leaves
the pad over HTTP and the live WebSocket is rounded here, once, by the unit suffix of each field
name (DESIGN.md: every physical name carries its unit):

    suffix            resolution       why
    _c, _k            0.01 K           the firmware's temperature registers (0.01 degC)
    _w                0.001 W          the firmware's power registers (mW)
    _m                0.001 m          positions and sizes: 1 mm
    _s                0.001 s          stamps and durations: 1 ms
    _rad              0.0001 rad       0.006 degrees
    lat_deg, lon_deg  1e-7 degrees     about 1 cm on the ground
    _deg              0.01 degrees
    _hz               0.01 Hz

A number under a key without one of these suffixes (a count, an id, a permille) is left as it
is, and so are booleans. Lists take the rule of the key they are under.
"""

from __future__ import annotations

import math
from typing import Any

DECIMALS_BY_SUFFIX: tuple[tuple[str, int], ...] = (
    ("lat_deg", 7), ("lon_deg", 7), ("_deg", 2),
    ("_rad", 4), ("_hz", 2),
    ("_c", 2), ("_k", 2), ("_w", 3), ("_m", 3), ("_s", 3),
)
"""First match wins (the specific ``lat_deg`` before the general ``_deg``)."""


def decimals_for(key: str) -> int | None:
    """How many decimals a number under ``key`` keeps; None: not a physical quantity, untouched."""
    for suffix, decimals in DECIMALS_BY_SUFFIX:
        if key.endswith(suffix):
            return decimals
    return None


def _round(value: Any, decimals: int | None) -> Any:
    if isinstance(value, dict):
        return {k: _round(v, decimals_for(k) if isinstance(k, str) else None) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_round(v, decimals) for v in value]
    if decimals is not None and isinstance(value, float) and math.isfinite(value):
        r = round(value, decimals)
        return 0.0 if r == 0 else r  # no "-0.0" on the page
    return value


def rounded(payload: Any) -> Any:
    """``payload`` (JSON-ready dicts, lists, scalars) with every physical number at its resolution."""
    return _round(payload, None)
