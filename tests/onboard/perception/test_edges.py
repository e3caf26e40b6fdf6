"""One edge rule in every mode: a component cut by the image border never contributes a point,
and a plate cut by the border is still searched for its marker when the marker lies inside."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from onboard.detect import DetectionMode, DetectorConfig, PadDetector, PointKind
from onboard.estimate.projection import project_pad_points
from sim.render import RenderConfig, ThermalRenderer, VehiclePose

from .conftest import BACKGROUND_C, true_pixels

BORDERS = ("left", "right", "top", "bottom")


def _square_p(m, size_m):
    h = 0.5 * size_m
    return np.array([[m.x_m + a * h, m.y_m + b * h, 0.0] for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])


def _inside_by(camera, p, pts, border):
    """How far (px) the projected points stay inside ``border`` (negative: beyond it)."""
    uv, _ = project_pad_points(camera, pts, p.position_m, p.roll_rad, p.pitch_rad, p.yaw_rad)
    W, H = camera.width_px, camera.height_px
    return {"left": uv[:, 0].min() + 0.5, "right": W - 0.5 - uv[:, 0].max(),
            "top": uv[:, 1].min() + 0.5, "bottom": H - 0.5 - uv[:, 1].max()}[border]


def _pose_cutting(camera, marker, border, h_m, cut_px, keep_px=None, size_m=None):
    """A level pose at ``h_m`` whose frame edge ``border`` cuts ``marker``'s face by 1..cut_px px
    (while, with ``keep_px``, its ArUco quad stays that far inside)."""
    size = size_m or marker.outer_size_m
    for x in np.linspace(-1.5, 1.5, 1201):
        for axis in (0, 1):
            xy = [0.0, 0.0]
            xy[axis] = float(x)
            p = VehiclePose(x_m=xy[0], y_m=xy[1], z_m=-h_m)
            if not -cut_px < _inside_by(camera, p, _square_p(marker, size), border) < -1.0:
                continue
            if keep_px is not None and _inside_by(camera, p, _square_p(marker, marker.size_m), border) < keep_px:
                continue
            return p
    raise AssertionError(f"no pose cuts marker {marker.marker_id} at the {border} border")


@pytest.mark.parametrize("native", [True, False])
@pytest.mark.parametrize("border", BORDERS)
def test_a_plate_cut_by_the_border_is_still_read_in_mixed_mode(camera, pad, temps, border, native):
    plate = pad.aruco_markers()[0]
    h_m = 1.5
    p = _pose_cutting(camera, plate, border, h_m, cut_px=3.0, keep_px=1.5)
    frame = ThermalRenderer(camera, pad, RenderConfig(), seed=11).render(p, temps, BACKGROUND_C)
    det = PadDetector(camera, pad, DetectorConfig(native=native)).detect(frame, h_m, p.roll_rad, p.pitch_rad)
    assert det.mode is DetectionMode.MIXED
    assert det.ok and det.aruco_found, det.reason
    assert PointKind.PLATE_CENTROID not in det.point_kinds
    err = np.hypot(*(true_pixels(camera, det, p) - det.image_points_px).T)
    assert np.all(err < 0.5), err


_POSES: dict = {}


def _pose_cutting_a_blob(camera, pad, border, h_m, plate_inside_px, others_inside=False):
    key = (id(camera), id(pad), border, h_m, plate_inside_px, others_inside)
    if key not in _POSES:
        _POSES[key] = _search_pose_cutting_a_blob(camera, pad, border, h_m, plate_inside_px, others_inside)
    return _POSES[key]


def _search_pose_cutting_a_blob(camera, pad, border, h_m, plate_inside_px, others_inside):
    """A level pose at ``h_m`` where the frame edge ``border`` cuts an outer blob through its
    middle third while the whole plate stays ``plate_inside_px`` inside every border (and, with
    ``others_inside``, the other blobs too)."""
    plate = pad.aruco_markers()[0]
    span_m = 0.8 * h_m
    for yaw_deg, x, y in itertools.product((0.0, 90.0, 180.0, 270.0), np.linspace(-span_m, span_m, 61),
                                           np.linspace(-span_m, span_m, 61)):
        p = VehiclePose(x_m=float(x), y_m=float(y), z_m=-h_m, yaw_rad=math.radians(yaw_deg))
        if min(_inside_by(camera, p, _square_p(plate, plate.outer_size_m), b) for b in BORDERS) < plate_inside_px:
            continue
        for blob in pad.blob_markers():
            edge_px = blob.size_m * camera.focal_px / h_m
            if not -0.7 * edge_px < _inside_by(camera, p, _square_p(blob, blob.size_m), border) < -0.3 * edge_px:
                continue
            if others_inside and any(min(_inside_by(camera, p, _square_p(o, o.size_m), b) for b in BORDERS) < 3.0
                                     for o in pad.blob_markers() if o is not blob):
                continue
            return p, blob
    raise AssertionError(f"no pose cuts a blob at the {border} border with the plate in view")


@pytest.mark.parametrize("native", [True, False])
@pytest.mark.parametrize("border", BORDERS)
def test_a_blob_cut_by_the_border_is_never_a_point_in_aruco_mode(camera, pad, temps, border, native):
    h_m = 0.8
    p, blob = _pose_cutting_a_blob(camera, pad, border, h_m, plate_inside_px=10.0)
    frame = ThermalRenderer(camera, pad, RenderConfig(), seed=12).render(p, temps, BACKGROUND_C)
    det = PadDetector(camera, pad, DetectorConfig(native=native)).detect(frame, h_m, p.roll_rad, p.pitch_rad)
    assert det.mode is DetectionMode.ARUCO
    assert det.ok and det.aruco_found, det.reason
    assert blob.marker_id not in det.marker_ids.tolist()
    err = np.hypot(*(true_pixels(camera, det, p) - det.image_points_px).T)
    assert np.all(err < 0.5), err


@pytest.mark.parametrize("native", [True, False])
def test_a_blob_cut_by_the_border_is_never_a_point_in_blob_mode(camera, pad, temps, native):
    h_m = 6.0
    p, blob = _pose_cutting_a_blob(camera, pad, "left", h_m, plate_inside_px=10.0, others_inside=True)
    frame = ThermalRenderer(camera, pad, RenderConfig(), seed=13).render(p, temps, BACKGROUND_C)
    det = PadDetector(camera, pad, DetectorConfig(native=native)).detect(frame, h_m, p.roll_rad, p.pitch_rad)
    assert det.mode is DetectionMode.BLOBS
    assert det.ok, det.reason
    assert blob.marker_id not in det.marker_ids.tolist()
    err = np.hypot(*(true_pixels(camera, det, p) - det.image_points_px).T)
    assert np.all(err < 0.5), err
