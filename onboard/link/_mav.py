"""pymavlink, always MAVLink 2 with the common dialect (LANDING_TARGET's x/y/z/q/position_valid
and DISTANCE_SENSOR's quaternion are MAVLink 2 extensions, dropped in MAVLink 1 frames)."""

from __future__ import annotations

import os

os.environ["MAVLINK20"] = "1"

from pymavlink import mavutil  # noqa: E402
from pymavlink.dialects.v20 import common as mavlink  # noqa: E402

mavutil.set_dialect("common")

__all__ = ["mavlink", "mavutil"]
