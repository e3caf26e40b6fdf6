"""Fixtures of the perception tests: the default camera and pad, a seeded renderer, helpers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.camera import boson640
from onboard.estimate.projection import project_pad_points
from protocol.messages import default_pad_info
from sim.render import RenderConfig, ThermalRenderer, VehiclePose

BACKGROUND_C = 15.0
CONTRAST_K = 8.0
SEED = 1234


@pytest.fixture(scope="session")
def camera():
    return boson640()


@pytest.fixture(scope="session")
def pad():
    return default_pad_info()


@pytest.fixture(scope="session")
def temps(pad):
    return {m.marker_id: BACKGROUND_C + CONTRAST_K for m in pad.markers}


@pytest.fixture
def renderer(camera, pad):
    return ThermalRenderer(camera, pad, RenderConfig(), seed=SEED)


def pose(h_m: float, x_m: float = 0.02, y_m: float = -0.03, yaw_deg: float = 20.0, roll_deg: float = 1.5,
         pitch_deg: float = -1.0) -> VehiclePose:
    return VehiclePose(x_m=x_m, y_m=y_m, z_m=-h_m, roll_rad=math.radians(roll_deg), pitch_rad=math.radians(pitch_deg),
                       yaw_rad=math.radians(yaw_deg))


def true_pixels(camera, det, p: VehiclePose) -> np.ndarray:
    uv, front = project_pad_points(camera, det.world_points_m, p.position_m, p.roll_rad, p.pitch_rad, p.yaw_rad)
    assert front.all()
    return uv
