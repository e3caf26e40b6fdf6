"""The yaw to land with: the one that puts the thermal camera above the ArUco plate.

The plate sits a little off the pad's centre so that the camera, itself off the body origin,
looks down on it when the vehicle stands on the centre (paper section 4.2). That holds for one
yaw only: turned by 180 deg the camera is twice the offset away from the plate, and below about
0.6 m the plate leaves the 50 deg image before touchdown (seen in the landing Monte Carlo). So
the landing yaw is the one that turns the camera's horizontal lever arm (body x, y) onto the
plate's offset from the landing point (pad x, y):

    yaw = atan2(plate_y, plate_x) - atan2(r_y, r_x)

With either offset under 1 cm any yaw sees the plate, and None keeps the yaw the landing began
with. Lens distortion and tilt are ignored: they move the plate by a few pixels, not out of view.
"""

from __future__ import annotations

import math

from onboard.camera.model import CameraModel
from onboard.estimate.ekf_math import wrap_pi
from protocol.messages import PadInfo

MIN_OFFSET_M = 0.01


def camera_over_plate_yaw_rad(pad_info: PadInfo, camera: CameraModel) -> float | None:
    """Landing yaw (rad, relative to the pad's x axis) with the camera above the plate, or None."""
    plates = pad_info.aruco_markers()
    if not plates:
        return None
    px, py = plates[0].x_m, plates[0].y_m
    rx, ry = float(camera.r_b_c_m[0]), float(camera.r_b_c_m[1])
    if math.hypot(px, py) < MIN_OFFSET_M or math.hypot(rx, ry) < MIN_OFFSET_M:
        return None
    return float(wrap_pi(math.atan2(py, px) - math.atan2(ry, rx)))
