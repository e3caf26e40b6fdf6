"""The native stage 4 (onboard/detect/_native/blobs.c) against the Python path, and its contract."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from onboard.detect.blobs import components, components_py, signal_image
from onboard.detect.detector import DetectorConfig, PadDetector
from sim.render import RenderConfig, ThermalRenderer

from .conftest import BACKGROUND_C, pose

try:
    from onboard.detect import _blobs
except ImportError as exc:  # the build is part of make test: a missing kernel is a failure, not a skip
    _blobs = None
    _IMPORT_ERROR = exc


@pytest.fixture(scope="module")
def native():
    assert _blobs is not None, f"onboard.detect._blobs is not built ({_IMPORT_ERROR}); run make test / pip install -e ."
    return _blobs


def _key(blobs):
    return sorted((round(b.u, 3), round(b.v, 3), b.box, b.edge_px) for b in blobs)


@pytest.mark.parametrize("h_m", [0.6, 1.5, 2.5, 3.5, 6.0, 12.0, 20.0])
@pytest.mark.parametrize("centroids", [True, False])
def test_native_and_python_find_the_same_blobs_on_rendered_frames(native, camera, pad, temps, h_m, centroids):
    r = ThermalRenderer(camera, pad, RenderConfig(), seed=7)
    for k in range(3):
        frame = r.render(pose(h_m, yaw_deg=30.0 * k), temps, BACKGROUND_C)
        sig, sigma = signal_image(frame.astype(np.float32), sign=1.0, local=h_m >= 1.0, tile_px=16)
        thr, wthr = max(7.0 * sigma, 2.0), max(2.0 * sigma, 1.0)
        max_edge = None if h_m < 1.0 else 400.0 / h_m
        a = components(sig, thr, wthr, 11, 5, max_edge, centroids)
        b = components_py(sig, thr, wthr, 11, 5, max_edge, centroids)
        assert len(a) >= 1
        ka, kb = _key(a), _key(b)
        assert [x[2:] for x in ka] == [x[2:] for x in kb]
        assert [q.clipped for q in sorted(a, key=lambda q: q.box)] == [q.clipped for q in sorted(b, key=lambda q: q.box)]
        for p, q in zip(ka, kb):
            assert abs(p[0] - q[0]) < 2e-3 and abs(p[1] - q[1]) < 2e-3


def _square(img, x, y, edge, value):
    img[y:y + edge, x:x + edge] = value


def test_cells_inside_a_ring_are_not_candidates(native):
    sig = np.zeros((80, 80), np.float32)
    _square(sig, 20, 20, 30, 10.0)
    sig[24:46, 24:46] = 0.0            # the ring's hole
    _square(sig, 30, 30, 6, 10.0)      # an open cell inside it
    _square(sig, 60, 60, 5, 10.0)      # a separate blob
    out = native.components(sig, 5.0, 1.0, 0.0, True, 64)
    boxes = sorted(t[2:6] for t in out)
    assert boxes == [(20, 20, 50, 50), (60, 60, 65, 65)]


def test_the_size_gate_and_the_window_edge(native):
    sig = np.zeros((60, 60), np.float32)
    _square(sig, 0, 10, 6, 9.0)        # cut by the left edge
    _square(sig, 20, 20, 12, 9.0)      # too big for max_edge 10
    _square(sig, 40, 40, 4, 9.0)
    for centroids in (True, False):
        out = native.components(sig, 5.0, 1.0, 10.0, centroids, 64)
        assert sorted((t[2:6], t[8]) for t in out) == [((0, 10, 6, 16), True), ((40, 40, 44, 44), False)]
        u, v, *_, edge, mass, _clipped = [t for t in out if t[2] == 0][0]
        assert (u, v, edge, mass) == (2.5, 12.5, 6, 36.0)  # clipped: box centre and area, never a centroid
    u, v, *_, edge, mass, _clipped = [t for t in native.components(sig, 5.0, 1.0, 10.0, False, 64) if t[2] == 40][0]
    assert (u, v, edge, mass) == (41.5, 41.5, 4, 16.0)  # box centre in pixel-centre coordinates


# a 5 px blob cut by each border, a 9 px one cut by a corner, and one whole blob
CLIPPED_AT = {"left": (0, 20), "top": (20, 0), "right": (57, 30), "bottom": (30, 57)}


@pytest.mark.parametrize("border", sorted(CLIPPED_AT))
@pytest.mark.parametrize("path", ["native", "python"])
def test_a_blob_clipped_by_any_border_is_flagged_and_has_no_centroid(native, border, path):
    sig = np.zeros((60, 60), np.float32)
    x, y = CLIPPED_AT[border]
    _square(sig, x, y, 5, 9.0)
    sig[y + 1, min(x + 3, 59)] = 30.0     # would pull a centroid off the box centre
    _square(sig, 40, 10, 4, 9.0)
    find = components if path == "native" else components_py
    out = find(sig, 5.0, 1.0, 100, 200, 20.0, True)
    cut = [b for b in out if b.clipped]
    whole = [b for b in out if not b.clipped]
    assert len(cut) == 1 and len(whole) == 1
    bx0, by0, bx1, by1 = cut[0].box
    assert (cut[0].u, cut[0].v) == (0.5 * (bx0 + bx1) - 0.5, 0.5 * (by0 + by1) - 0.5)
    assert whole[0].box == (140, 210, 144, 214)


def test_native_and_python_agree_on_clipped_blobs(native):
    rng = np.random.default_rng(5)
    n_clipped = 0
    for _ in range(20):
        sig = rng.normal(0.0, 1.0, (70, 90)).astype(np.float32)
        for _k in range(8):
            x, y, e = int(rng.integers(-4, 88)), int(rng.integers(-4, 68)), int(rng.integers(2, 9))
            sig[max(0, y):y + e, max(0, x):x + e] += 12.0
        a = components(sig, 5.0, 2.0, 3, 4, 30.0, True)
        b = components_py(sig, 5.0, 2.0, 3, 4, 30.0, True)
        ka = sorted((round(q.u, 3), round(q.v, 3), q.box, q.edge_px, q.clipped) for q in a)
        kb = sorted((round(q.u, 3), round(q.v, 3), q.box, q.edge_px, q.clipped) for q in b)
        assert ka == kb
        n_clipped += sum(q.clipped for q in a)
    assert n_clipped >= 10


def test_centroid_is_intensity_weighted_and_sub_pixel(native):
    sig = np.zeros((40, 40), np.float32)
    sig[10:13, 10:13] = 10.0
    sig[11, 13] = 40.0                  # a bright pixel pulls the centroid right
    (u, v, *_rest), = native.components(sig, 5.0, 1.0, 0.0, True, 64)
    w = np.where(sig > 1.0, sig, 0.0)
    assert abs(u - float((w.sum(0) * np.arange(40)).sum() / w.sum())) < 1e-9
    assert abs(v - 11.0) < 1e-9 and u > 11.5


def test_largest_first_and_the_component_cap(native):
    sig = np.zeros((100, 100), np.float32)
    for i, e in enumerate([3, 7, 5, 9]):
        _square(sig, 5 + 22 * i, 40, e, 8.0)
    out = native.components(sig, 4.0, 1.0, 0.0, True, 2)
    assert [t[6] for t in out] == [9, 7]


def test_eight_connected_like_find_contours(native):
    sig = np.zeros((20, 20), np.float32)
    sig[5, 5] = sig[6, 6] = sig[7, 7] = 9.0  # a diagonal line is one component
    out = native.components(sig, 4.0, 1.0, 0.0, True, 64)
    assert len(out) == 1 and out[0][2:6] == (5, 5, 8, 8)
    contours, _ = cv2.findContours((sig > 4).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
    assert len(contours) == 1


@pytest.mark.parametrize("bad, what", [
    (np.zeros((10, 10), np.float64), "float32"),
    (np.zeros((2, 10, 10), np.float32), "2-D"),
    (np.zeros((10, 20), np.float32)[:, ::2], "C-contiguous"),
    ([[1.0, 2.0]], "C-contiguous"),
])
def test_bad_input_raises_a_clear_error(native, bad, what):
    with pytest.raises(TypeError, match=what):
        native.components(bad, 1.0, 0.5, 0.0, True, 64)
    with pytest.raises(ValueError, match="max_components"):
        native.components(np.zeros((4, 4), np.float32), 1.0, 0.5, 0.0, True, -1)


def test_detector_results_do_not_depend_on_the_path(camera, pad, temps, native):
    """Whole detections, native kernels on and off, over a short descent."""
    r = ThermalRenderer(camera, pad, RenderConfig(), seed=3)
    dn, dp = PadDetector(camera, pad), PadDetector(camera, pad, DetectorConfig(native=False))
    for h_m in (8.0, 5.0, 3.0, 1.5, 0.7):
        p = pose(h_m)
        frame = r.render(p, temps, BACKGROUND_C)
        a = dn.detect(frame, h_m, p.roll_rad, p.pitch_rad)
        b = dp.detect(frame, h_m, p.roll_rad, p.pitch_rad)
        assert a.ok and b.ok, (h_m, a.reason, b.reason)
        assert a.marker_ids.tolist() == b.marker_ids.tolist()
        assert np.max(np.abs(a.image_points_px - b.image_points_px)) < 1e-3
