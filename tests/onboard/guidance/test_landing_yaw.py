"""The landing yaw that keeps the ArUco plate in the camera's view down to touchdown."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from onboard.camera import boson640
from onboard.estimate.projection import project_pad_points
from onboard.guidance import camera_over_plate_yaw_rad
from onboard.mission import Mission, OnboardConfig
from protocol.messages import Marker, default_pad_info


def _pad_with_plate_at(x_m: float, y_m: float):
    pad = default_pad_info()
    markers = [Marker(**{**m.model_dump(), "x_m": x_m, "y_m": y_m}) if m.aruco_id is not None else m for m in pad.markers]
    return pad.model_copy(update={"markers": markers})


def test_the_default_pad_and_camera_land_facing_pad_north():
    # plate 8 cm towards pad +x, camera 8 cm forward of the body origin: yaw 0 puts one above the other
    assert camera_over_plate_yaw_rad(default_pad_info(), boson640()) == pytest.approx(0.0)


@pytest.mark.parametrize("plate_xy, lever_xy", [((0.0, 0.1), (0.08, 0.0)), ((-0.1, 0.0), (0.08, 0.0)),
                                                ((0.08, 0.0), (0.0, -0.05)), ((0.05, -0.05), (-0.03, 0.04))])
def test_the_yaw_turns_the_lever_arm_onto_the_plate(plate_xy, lever_xy):
    pad = _pad_with_plate_at(*plate_xy)
    cam = dataclasses.replace(boson640(), r_b_c_m=np.array([lever_xy[0], lever_xy[1], 0.0]))
    yaw = camera_over_plate_yaw_rad(pad, cam)
    c, s = math.cos(yaw), math.sin(yaw)
    cam_p = np.array([c * lever_xy[0] - s * lever_xy[1], s * lever_xy[0] + c * lever_xy[1]])  # camera in P
    direction = np.asarray(plate_xy) / np.hypot(*plate_xy)
    assert cam_p @ direction == pytest.approx(np.hypot(*cam_p))  # camera on the ray from the centre to the plate


def test_no_offset_means_any_yaw():
    assert camera_over_plate_yaw_rad(_pad_with_plate_at(0.0, 0.0), boson640()) is None
    cam = dataclasses.replace(boson640(), r_b_c_m=np.zeros(3))
    assert camera_over_plate_yaw_rad(default_pad_info(), cam) is None


def test_at_that_yaw_the_plate_stays_in_view_lower_than_at_the_opposite_one():
    pad, cam = default_pad_info(), boson640()
    plate = pad.aruco_markers()[0]
    half = plate.outer_size_m / 2
    corners = np.array([[plate.x_m + dx, plate.y_m + dy, 0.0] for dx in (-half, half) for dy in (-half, half)])

    def lowest_in_view(yaw: float) -> float:
        for h in np.arange(1.5, 0.15, -0.01):
            uv, front = project_pad_points(cam, corners, np.array([0.0, 0.0, -h]), 0.0, 0.0, yaw)
            if not (front.all() and cam.in_image(uv, margin_px=3).all()):
                return h + 0.01
        return 0.15

    best = camera_over_plate_yaw_rad(pad, cam)
    assert lowest_in_view(best) < 0.3 < lowest_in_view(best + math.pi) - 0.2


def test_onboard_config_takes_auto_keep_or_degrees():
    pad, cam = default_pad_info(), boson640()
    assert OnboardConfig(mission=Mission.NONE).landing_yaw_pad_rad(pad, cam) == camera_over_plate_yaw_rad(pad, cam)
    assert OnboardConfig(mission=Mission.NONE, landing_yaw="keep").landing_yaw_pad_rad(pad, cam) is None
    assert OnboardConfig(mission=Mission.NONE, landing_yaw="90").landing_yaw_pad_rad(pad, cam) == pytest.approx(math.pi / 2)
    with pytest.raises(ValueError, match="landing_yaw"):
        OnboardConfig(mission=Mission.NONE, landing_yaw="north")
