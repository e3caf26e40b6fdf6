"""Association (paper Fig. 6) among clutter and decoys, on rendered frames at 8 m."""

import math

import numpy as np
import pytest

from onboard.detect import DetectStatus, PadDetector
from onboard.detect.aruco import hot_centroid_m
from sim.render import ClutterShape, ClutterSpot, RenderConfig, ThermalRenderer

from .conftest import BACKGROUND_C, CONTRAST_K, SEED, pose, true_pixels

H_M = 8.0


def decoy(pad, transform, offset_xy, temp_c=BACKGROUND_C + CONTRAST_K):
    """The pad's pattern as clutter (plate-sized square + three blob-sized squares), transformed."""
    plate = pad.aruco_markers()[0]
    c = hot_centroid_m(plate)[:2]
    spots = [ClutterSpot(x_m=offset_xy[0] + c[0], y_m=offset_xy[1] + c[1], size_m=plate.outer_size_m * 0.9,
                         temp_c=temp_c, shape=ClutterShape.SQUARE)]
    for m in pad.blob_markers():
        v = transform(np.array([m.x_m, m.y_m]) - c)
        spots.append(ClutterSpot(x_m=offset_xy[0] + c[0] + v[0], y_m=offset_xy[1] + c[1] + v[1], size_m=m.size_m,
                                 temp_c=temp_c, shape=ClutterShape.SQUARE))
    return tuple(spots)


def mirror(v):
    return np.array([v[0], -v[1]])


def scale(v):
    return 1.3 * v


def identity(v):
    return v


def render(camera, pad, clutter, markers_on=True, p=None):
    r = ThermalRenderer(camera, pad, RenderConfig(clutter=clutter), seed=SEED)
    temps = {m.marker_id: BACKGROUND_C + CONTRAST_K for m in pad.markers} if markers_on else {}
    p = p or pose(H_M, x_m=0.6, y_m=0.4, yaw_deg=-140.0)
    return r.render(p, temps, BACKGROUND_C), p


@pytest.mark.parametrize("transform", [mirror, scale], ids=["mirrored", "scaled"])
def test_a_mirrored_or_scaled_decoy_alone_is_not_taken_for_the_pad(camera, pad, transform):
    frame, p = render(camera, pad, decoy(pad, transform, (0.0, 0.0)), markers_on=False)
    det = PadDetector(camera, pad).detect(frame, H_M, p.roll_rad, p.pitch_rad)
    assert det.n_candidates >= 4  # the decoy is seen...
    assert not det.ok              # ...and rejected
    assert det.status is DetectStatus.NOT_FOUND


@pytest.mark.parametrize("transform", [mirror, scale], ids=["mirrored", "scaled"])
def test_the_real_pad_wins_over_a_decoy_next_to_it(camera, pad, transform):
    frame, p = render(camera, pad, decoy(pad, transform, (-1.6, 1.4)))
    det = PadDetector(camera, pad).detect(frame, H_M, p.roll_rad, p.pitch_rad)
    assert det.ok, det.reason
    assert np.hypot(*(true_pixels(camera, det, p) - det.image_points_px).T).max() < 0.6


def test_two_identical_patterns_are_reported_as_ambiguous(camera, pad):
    frame, p = render(camera, pad, decoy(pad, identity, (-1.7, 1.3)))
    det = PadDetector(camera, pad).detect(frame, H_M, p.roll_rad, p.pitch_rad)
    assert det.status is DetectStatus.AMBIGUOUS
    assert "ambiguous" in det.reason


def test_clutter_hot_spots_around_the_pad_are_rejected(camera, pad):
    rng = np.random.default_rng(SEED)
    spots = []
    for k in range(15):
        ang, rad = rng.uniform(0, 2 * math.pi), rng.uniform(0.9, 3.0)
        size = [0.04, 0.05, 0.12, 0.5][k % 4]
        spots.append(ClutterSpot(x_m=rad * math.cos(ang), y_m=rad * math.sin(ang), size_m=size,
                                 temp_c=BACKGROUND_C + rng.uniform(4, 30),
                                 shape=ClutterShape.SQUARE if k % 2 else ClutterShape.DISC))
    ok = 0
    for yaw in range(-180, 180, 30):
        frame, p = render(camera, pad, tuple(spots), p=pose(H_M, x_m=0.3, y_m=-0.2, yaw_deg=yaw))
        det = PadDetector(camera, pad).detect(frame, H_M, p.roll_rad, p.pitch_rad)  # full frame, no lock
        assert det.n_candidates > 4
        if det.ok:
            ok += 1
            assert np.hypot(*(true_pixels(camera, det, p) - det.image_points_px).T).max() < 0.6
    assert ok == 12


def test_a_marker_that_should_be_in_view_but_is_missing_refuses_the_pattern_unless_known_off(camera, pad):
    r = ThermalRenderer(camera, pad, RenderConfig(), seed=SEED)
    temps = {m.marker_id: BACKGROUND_C + CONTRAST_K for m in pad.markers if m.marker_id != 3}  # blob 3 is off
    p = pose(H_M, x_m=0.2, y_m=0.1, yaw_deg=60.0)
    frame = r.render(p, temps, BACKGROUND_C)
    d = PadDetector(camera, pad)
    assert not d.detect(frame, H_M, p.roll_rad, p.pitch_rad).ok
    d.set_active_markers({0, 1, 2})
    det = d.detect(frame, H_M, p.roll_rad, p.pitch_rad)
    assert det.ok and sorted(det.marker_ids.tolist()) == [0, 1, 2]
    assert np.hypot(*(true_pixels(camera, det, p) - det.image_points_px).T).max() < 0.6
