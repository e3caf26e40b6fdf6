"""The detector on rendered frames: each mode boundary, polarity, lock, bad input."""

import math

import numpy as np
import pytest

from onboard.detect import DetectionMode, DetectorConfig, DetectStatus, PadDetector, PointKind
from protocol.messages import Marker, Polarity
from sim.render import RenderConfig, ThermalRenderer, VehiclePose

from .conftest import BACKGROUND_C, CONTRAST_K, pose, true_pixels


@pytest.mark.parametrize("h_m, mode", [(0.6, DetectionMode.ARUCO), (0.95, DetectionMode.ARUCO),
                                        (1.05, DetectionMode.MIXED), (2.0, DetectionMode.MIXED),
                                        (3.9, DetectionMode.MIXED), (4.1, DetectionMode.BLOBS),
                                        (15.0, DetectionMode.BLOBS)])
def test_detects_the_pad_on_both_sides_of_each_mode_boundary(camera, pad, renderer, temps, h_m, mode):
    p = pose(h_m, x_m=0.0, y_m=0.0) if h_m < 1.0 else pose(h_m)
    frame = renderer.render(p, temps, BACKGROUND_C)
    det = PadDetector(camera, pad).detect(frame, h_m, p.roll_rad, p.pitch_rad, t_s=0.0)
    assert det.mode is mode
    assert det.ok, det.reason
    err = np.hypot(*(true_pixels(camera, det, p) - det.image_points_px).T)
    corner = np.array([k is PointKind.ARUCO_CORNER for k in det.point_kinds])
    assert np.all(err[corner] < 0.4) and np.all(err[~corner] < 0.3), err
    if mode is DetectionMode.ARUCO:
        assert det.point_kinds == [PointKind.ARUCO_CORNER] * 4
    if mode is DetectionMode.BLOBS:
        assert PointKind.PLATE_CENTROID in det.point_kinds and det.point_kinds.count(PointKind.BLOB) == 3
        assert sorted(det.marker_ids.tolist()) == [0, 1, 2, 3]


def test_mode_switches_with_hysteresis(camera, pad):
    det = PadDetector(camera, pad, DetectorConfig(mode_hysteresis_m=0.2))
    assert det._select_mode(0.9) is DetectionMode.ARUCO
    det._mode = DetectionMode.ARUCO
    assert det._select_mode(1.1) is DetectionMode.ARUCO      # within the band: stay
    assert det._select_mode(1.25) is DetectionMode.MIXED
    det._mode = DetectionMode.MIXED
    assert det._select_mode(0.85) is DetectionMode.MIXED
    assert det._select_mode(4.1) is DetectionMode.MIXED
    assert det._select_mode(4.3) is DetectionMode.BLOBS
    det._mode = DetectionMode.BLOBS
    assert det._select_mode(3.85) is DetectionMode.BLOBS
    assert det._select_mode(3.7) is DetectionMode.MIXED


def test_blob_mode_does_not_depend_on_aruco_where_it_cannot_be_read(camera, pad, renderer, temps):
    # at 3.9 m a 10 cm marker is ~19 px: mixed mode still works from the blobs if ArUco fails
    p = pose(3.9)
    frame = renderer.render(p, temps, BACKGROUND_C)
    cfg = DetectorConfig(aruco_min_crop_px=8)  # no upscaling: ArUco gets harder, the blobs carry it
    det = PadDetector(camera, pad, cfg).detect(frame, 3.9, p.roll_rad, p.pitch_rad)
    assert det.ok and det.mode is DetectionMode.MIXED
    assert det.point_kinds.count(PointKind.BLOB) == 3


def test_cold_polarity_pad_is_detected_with_inverted_aruco(camera, pad):
    cold = pad.model_copy(update={"markers": [Marker(**{**m.model_dump(), "polarity": Polarity.COLD}) for m in pad.markers]})
    r = ThermalRenderer(camera, cold, RenderConfig(), seed=5)
    temps = {m.marker_id: BACKGROUND_C - CONTRAST_K for m in cold.markers}
    for h_m, kinds in ((0.7, {PointKind.ARUCO_CORNER}), (2.5, {PointKind.ARUCO_CORNER, PointKind.BLOB}),
                       (8.0, {PointKind.PLATE_CENTROID, PointKind.BLOB})):
        p = pose(h_m, x_m=0.0, y_m=0.0) if h_m < 1 else pose(h_m)
        frame = r.render(p, temps, BACKGROUND_C)
        det = PadDetector(camera, cold).detect(frame, h_m, p.roll_rad, p.pitch_rad)
        assert det.ok, (h_m, det.reason)
        assert set(det.point_kinds) == kinds
        err = np.hypot(*(true_pixels(camera, det, p) - det.image_points_px).T)
        corner = np.array([k is PointKind.ARUCO_CORNER for k in det.point_kinds])
        assert np.all(err[corner] < 0.4) and np.all(err[~corner] < 0.3), err


def test_after_a_lock_the_next_frame_is_searched_in_a_roi_first(camera, pad, renderer, temps):
    d = PadDetector(camera, pad)
    p = pose(8.0)
    first = d.detect(renderer.render(p, temps, BACKGROUND_C), 8.0, p.roll_rad, p.pitch_rad)
    second = d.detect(renderer.render(pose(8.0, x_m=0.05), temps, BACKGROUND_C), 8.0, p.roll_rad, p.pitch_rad)
    assert first.ok and not first.used_roi
    assert second.ok and second.used_roi


def test_lock_falls_back_to_the_full_frame_when_the_pad_jumps(camera, pad, renderer, temps):
    d = PadDetector(camera, pad)
    a = pose(8.0, x_m=-1.5, y_m=-1.5)
    b = pose(8.0, x_m=1.5, y_m=1.5)
    assert d.detect(renderer.render(a, temps, BACKGROUND_C), 8.0, a.roll_rad, a.pitch_rad).ok
    det = d.detect(renderer.render(b, temps, BACKGROUND_C), 8.0, b.roll_rad, b.pitch_rad)
    assert det.ok and not det.used_roi
    assert np.hypot(*(true_pixels(camera, det, b) - det.image_points_px).T).max() < 0.5


def _bad_inputs(camera):
    W, H = camera.width_px, camera.height_px
    good = np.full((H, W), 28000, np.uint16)
    good[100:110, 100:110] = 29000
    nan = good.astype(np.float32)
    nan[5, 7] = np.nan
    return [
        ("black", np.zeros((H, W), np.uint16), 5.0, 0.0, 0.0, "flat"),
        ("saturated", np.full((H, W), 65535, np.uint16), 5.0, 0.0, 0.0, "flat"),
        ("mostly saturated", np.where(np.arange(W) < 0.8 * W, 65535, 28000).astype(np.uint16)[None, :].repeat(H, 0), 5.0, 0.0, 0.0, "saturated"),
        ("nan pixels", nan, 5.0, 0.0, 0.0, "NaN"),
        ("nan height", good, float("nan"), 0.0, 0.0, "height_m"),
        ("negative height", good, -1.0, 0.0, 0.0, "height"),
        ("huge height", good, 1e6, 0.0, 0.0, "height"),
        ("tilted", good, 5.0, math.radians(60), 0.0, "attitude"),
        ("inf pitch", good, 5.0, 0.0, float("inf"), "pitch_rad"),
        ("wrong size", np.zeros((10, 10), np.uint16), 5.0, 0.0, 0.0, "camera is"),
        ("colour", np.zeros((H, W, 3), np.uint8), 5.0, 0.0, 0.0, "single-channel"),
        ("not an array", None, 5.0, 0.0, 0.0, "not an image"),
        ("strings", np.full((H, W), "a"), 5.0, 0.0, 0.0, "not numeric"),
        ("height not a number", good, "high", 0.0, 0.0, "height_m"),
    ]


def test_every_bad_input_gives_no_detection_with_a_reason_and_never_raises(camera, pad):
    d = PadDetector(camera, pad)
    for name, frame, h, roll, pitch, words in _bad_inputs(camera):
        det = d.detect(frame, h, roll, pitch, t_s=1.0)
        assert det.status is DetectStatus.BAD_INPUT, name
        assert not det.ok and det.n_points == 0
        assert words.lower() in det.reason.lower(), (name, det.reason)


def test_empty_frame_of_pure_noise_finds_nothing(camera, pad):
    rng = np.random.default_rng(0)
    frame = (28815 + 5 * rng.standard_normal((camera.height_px, camera.width_px))).astype(np.uint16)
    det = PadDetector(camera, pad).detect(frame, 10.0, 0.0, 0.0)
    assert det.status is DetectStatus.NOT_FOUND and det.reason


def test_eight_bit_agc_frames_are_detected_too(camera, pad, renderer, temps):
    p = pose(6.0)
    frame = renderer.to_8bit(renderer.render(p, temps, BACKGROUND_C))
    det = PadDetector(camera, pad).detect(frame, 6.0, p.roll_rad, p.pitch_rad)
    assert det.ok, det.reason
    assert np.hypot(*(true_pixels(camera, det, p) - det.image_points_px).T).max() < 1.0


def test_stage_timings_are_reported(camera, pad, renderer, temps):
    p = pose(2.5)
    det = PadDetector(camera, pad).detect(renderer.render(p, temps, BACKGROUND_C), 2.5, p.roll_rad, p.pitch_rad)
    for stage in ("check", "background", "blobs", "aruco", "project", "associate", "total"):
        assert det.timings_s[stage] >= 0.0
    assert det.timings_s["total"] >= det.timings_s["blobs"]


def test_edge_refinement_beats_opencv_corner_refinement(camera, pad, renderer, temps):
    errs = {}
    for refine in (False, True):
        e = []
        for k, h in enumerate((0.6, 1.5, 2.5, 3.5)):
            p = pose(h, x_m=0.0, y_m=0.0, yaw_deg=25.0 + 40 * k) if h < 1 else pose(h, yaw_deg=25.0 + 40 * k)
            frame = renderer.render(p, temps, BACKGROUND_C)
            det = PadDetector(camera, pad, DetectorConfig(aruco_edge_refine=refine)).detect(frame, h, p.roll_rad, p.pitch_rad)
            assert det.aruco_found, (h, det.reason)
            corner = np.array([k is PointKind.ARUCO_CORNER for k in det.point_kinds])
            e.append(np.hypot(*(true_pixels(camera, det, p)[corner] - det.image_points_px[corner]).T).mean())
        errs[refine] = float(np.mean(e))
    assert errs[True] < 0.5 * errs[False], errs


def test_a_sharp_plate_near_the_frame_edge_is_read_by_the_fast_search(camera, pad, temps):
    """Issue 16: a fully visible, sharp plate at 0.84 m close to the bottom edge, once missed by
    the single-scale search on the decimated crop: the crop's replicated edge was 6 px before the
    decimation, too little after it; it is now 6 px at the search's resolution."""
    h_m = 0.84
    p = VehiclePose(x_m=-0.072, y_m=-0.019, z_m=-h_m, yaw_rad=3.1066860685499065)
    frame = ThermalRenderer(camera, pad, RenderConfig(psf_sigma_px=0.3), seed=5).render(p, temps, BACKGROUND_C)
    det = PadDetector(camera, pad, DetectorConfig(aruco_fallback_window_px=()))
    out = det.detect(frame, h_m, 0.0, 0.0)
    assert out.ok and out.aruco_found, out.reason
    err = np.hypot(*(true_pixels(camera, out, p) - out.image_points_px).T)
    assert np.all(err < 0.4), err


def test_the_fallback_reads_a_plate_the_fast_search_misses(camera, pad, renderer, temps):
    """When the fast search finds nothing on a plate that should hold a readable marker, the
    fallback (more scales, a larger crop) runs on it (here the fast search is made to miss)."""
    h_m = 0.84
    p = pose(h_m, x_m=0.0, y_m=0.0, roll_deg=0.0, pitch_deg=0.0)
    frame = renderer.render(p, temps, BACKGROUND_C)
    det = PadDetector(camera, pad)

    class Blind:
        def detectMarkers(self, img):  # noqa: N802 - OpenCV's name
            return (), None, ()

    det._aruco._detector = Blind()
    out = det.detect(frame, h_m, 0.0, 0.0)
    assert out.ok and out.aruco_found, out.reason
    assert det._aruco.n_fallback == 1 and det._aruco.n_fallback_found == 1
    err = np.hypot(*(true_pixels(camera, out, p) - out.image_points_px).T)
    assert np.all(err < 0.4), err
