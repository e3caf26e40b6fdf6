"""The native ArUco edge refinement (onboard/detect/_native/edges.c) against its numpy reference.

The kernel is part of the build (setup.py, `make test` installs it): when it does not import,
every test here fails and says so; nothing is skipped.
"""

from __future__ import annotations

import importlib
import math

import cv2
import numpy as np
import pytest

from onboard.camera import boson640
from onboard.detect import PadDetector, aruco
from onboard.detect import aruco_search as aruco_search_mod
from onboard.detect.aruco import _refine_corners_by_edges_py, refine_corners_by_edges
from onboard.detect.native import available
from protocol.messages import default_pad_info
from sim.bench.perception import _frames

TOL_PX = 1e-4


@pytest.fixture(scope="module")
def edges():
    try:
        return importlib.import_module("onboard.detect._edges")
    except ImportError as exc:
        pytest.fail(f"the native kernel onboard.detect._edges is not built ({exc}); "
                    f"`.venv/bin/pip install -e . --no-deps` compiles onboard/detect/_native/edges.c")


def both(img, corners, inner_px, outer_px, min_contrast, max_shift_px=1.5):
    py = _refine_corners_by_edges_py(img, corners, inner_px, outer_px, min_contrast, max_shift_px)
    nat = refine_corners_by_edges(img, corners, inner_px, outer_px, min_contrast, max_shift_px, native=True)
    return py, nat


def square_image(side_px: float, angle_rad: float, polarity: int, blur_px: float, noise: float, seed: int,
                 size: tuple[int, int] = (96, 112), centre: tuple[float, float] | None = None):
    """Float32 frame with an anti-aliased, blurred square (hot: +1, cold: -1) and its true corners."""
    h, w = size
    rng = np.random.default_rng(seed)
    cx, cy = centre if centre is not None else (w / 2 + 0.37, h / 2 - 0.21)
    ca, sa = math.cos(angle_rad), math.sin(angle_rad)
    base = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * side_px / 2
    pts = base @ np.array([[ca, sa], [-sa, ca]]) + [cx, cy]
    ss = 8  # supersampling: pixel centre (x, y) covers [x - 0.5, x + 0.5]
    big = np.zeros((h * ss, w * ss), np.uint8)
    poly = np.round(((pts + 0.5) * ss - 0.5) * 16).astype(np.int32)
    cv2.fillPoly(big, [poly], 255, lineType=cv2.LINE_AA, shift=4)
    cover = cv2.resize(big.astype(np.float32) / 255.0, (w, h), interpolation=cv2.INTER_AREA)
    img = 20.0 + polarity * 8.0 * cover
    if blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_px)
    img = img + rng.normal(0.0, noise, img.shape)
    return img.astype(np.float32), pts


def test_native_kernel_is_built_and_reported(edges):
    assert available()["edges"] is True
    assert aruco._edges is edges


# ---- (a) agreement on synthetic squares and on rendered frames ------------------------------------

@pytest.mark.parametrize("polarity", [1, -1], ids=["hot", "cold"])
@pytest.mark.parametrize("side_px,angle_deg,blur_px", [(20.0, 0.0, 0.7), (34.5, 17.0, 1.0), (60.0, -38.0, 1.4),
                                                        (11.0, 44.0, 0.6), (80.0, 5.0, 0.9)])
def test_native_matches_python_on_blurred_squares(edges, polarity, side_px, angle_deg, blur_px):
    rng = np.random.default_rng(int(side_px * 10) + polarity)
    img, truth = square_image(side_px, math.radians(angle_deg), polarity, blur_px, noise=0.05, seed=7)
    coarse = truth + rng.normal(0.0, 0.35, truth.shape)
    cell = side_px / 6.0
    py, nat = both(img, coarse, cell, cell, min_contrast=2.0)
    assert np.max(np.abs(py - nat)) <= TOL_PX
    # the refinement did something, and something right: corners moved towards the truth
    assert not np.array_equal(nat, coarse)
    err_before = np.hypot(*(coarse - truth).T).mean()
    err_after = np.hypot(*(nat - truth).T).mean()
    assert err_after < 0.5 * err_before


def test_native_matches_python_near_the_image_border(edges):
    """Profiles that leave the image read replicated border pixels (cv2.BORDER_REPLICATE)."""
    img, truth = square_image(30.0, math.radians(9.0), 1, 0.8, 0.05, seed=3, size=(40, 44), centre=(18.0, 17.5))
    for shift in ([0.0, 0.0], [-2.5, -1.5], [3.0, 4.0]):
        coarse = truth + np.array(shift)
        py, nat = both(img, coarse, 3.0, 3.0, 1.0, max_shift_px=10.0)
        assert np.max(np.abs(py - nat)) <= TOL_PX


def _detector_refine_calls(height_m: float, n: int, seed: int, monkeypatch) -> tuple[list[tuple], list]:
    """The arguments PadDetector's ArUco stage really passes to the refinement on rendered frames
    (recorded by a pass-through spy), and the detections."""
    calls: list[tuple] = []
    real = aruco_search_mod.refine_corners_by_edges

    def spy(*args, **kwargs):
        calls.append(tuple(a.copy() if isinstance(a, np.ndarray) else a for a in args))
        return real(*args, **kwargs)

    monkeypatch.setattr(aruco_search_mod, "refine_corners_by_edges", spy)
    det = PadDetector(boson640(), default_pad_info())
    detections = [det.detect(img, h, roll, pitch, 0.1 * k) for k, (img, h, roll, pitch) in enumerate(_frames(height_m, n, seed))]
    monkeypatch.setattr(aruco_search_mod, "refine_corners_by_edges", real)
    return calls, detections


@pytest.mark.parametrize("height_m", [0.6, 2.5])
def test_native_matches_python_on_rendered_frames(edges, height_m, monkeypatch):
    calls, detections = _detector_refine_calls(height_m, n=6, seed=11, monkeypatch=monkeypatch)
    assert all(d.ok for d in detections), [d.reason for d in detections]
    assert len(calls) == len(detections), "the detector refines the ArUco corners once per frame"
    moved = 0
    for crop, pts, inner, outer, contrast, *rest in calls:
        assert crop.dtype == np.float32 and crop.ndim == 2   # the native path is the one the detector takes
        py, nat = both(crop, pts, inner, outer, contrast, *rest)
        assert np.max(np.abs(py - nat)) <= TOL_PX
        moved += not np.array_equal(nat, pts)
    assert moved >= len(calls) - 1, "the refinement should move the rendered corners"


@pytest.mark.parametrize("height_m", [0.6, 2.5])
def test_detector_gives_the_same_points_with_either_path(edges, height_m, monkeypatch):
    frames = _frames(height_m, 4, 5)

    def run():
        det = PadDetector(boson640(), default_pad_info())
        return [det.detect(img, h, roll, pitch, 0.1 * k) for k, (img, h, roll, pitch) in enumerate(frames)]

    native = run()
    monkeypatch.setattr(aruco, "_edges", None)
    python = run()
    for a, b in zip(native, python):
        assert a.ok and b.ok and a.aruco_found and b.aruco_found
        assert np.max(np.abs(a.image_points_px - b.image_points_px)) <= TOL_PX


def test_native_matches_python_on_random_inputs(edges):
    """Seeded fuzz: noisy, clipped, NaN-spotted images, corners anywhere (also off the image),
    any widths and thresholds. Both paths agree, including on which corners they keep."""
    rng = np.random.default_rng(2024)
    kept = refined = 0
    for trial in range(300):
        side = rng.uniform(2.0, 50.0)
        h, w = (int(v) for v in rng.integers(8, 90, 2))
        img, truth = square_image(side, rng.uniform(-math.pi, math.pi), int(rng.choice([-1, 1])),
                                  rng.uniform(0.0, 1.5), rng.uniform(0.0, 1.5), seed=trial, size=(h, w),
                                  centre=(rng.uniform(-5, w + 5), rng.uniform(-5, h + 5)))
        if trial % 7 == 0:
            img[rng.integers(0, h), rng.integers(0, w)] = np.nan
        if trial % 11 == 0:
            img = np.clip(img, 20.5, 25.0)
        coarse = truth + rng.normal(0.0, rng.uniform(0.0, 2.0), truth.shape)
        py, nat = both(img, coarse, rng.uniform(-1.0, 6.0), rng.uniform(0.0, 6.0), rng.uniform(0.0, 6.0),
                       rng.uniform(0.2, 3.0))
        assert np.array_equal(np.isnan(py), np.isnan(nat))
        assert np.nanmax(np.abs(py - nat)) <= TOL_PX, f"trial {trial}"
        kept += np.array_equal(nat, coarse)
        refined += not np.array_equal(nat, coarse)
    assert kept > 20 and refined > 20  # both outcomes were exercised


# ---- (b) every early "keep the input" case ---------------------------------------------------------

def test_a_side_shorter_than_4_px_keeps_the_input(edges):
    img, _ = square_image(30.0, 0.0, 1, 0.8, 0.0, seed=1)
    thin = np.array([[40.0, 30.0], [70.0, 30.0], [70.0, 33.9], [40.0, 33.9]])  # 3.9 px high
    assert edges.refine(img, thin, 2.0, 2.0, 1.0, 1.5) is None
    py, nat = both(img, thin, 2.0, 2.0, 1.0)
    assert np.array_equal(py, thin) and np.array_equal(nat, thin)


def test_a_flat_image_has_no_crossings_and_keeps_the_input(edges):
    img = np.full((64, 64), 20.0, np.float32)
    c = np.array([[20.0, 20.0], [44.0, 20.0], [44.0, 44.0], [20.0, 44.0]])
    assert edges.refine(img, c, 3.0, 3.0, 0.0, 1.5) is None
    py, nat = both(img, c, 3.0, 3.0, 0.0)
    assert np.array_equal(py, c) and np.array_equal(nat, c)


def test_min_contrast_above_the_edge_step_keeps_the_input(edges):
    img, truth = square_image(40.0, math.radians(12.0), -1, 0.9, 0.02, seed=5)
    coarse = truth + 0.3
    assert edges.refine(img, coarse, 3.0, 3.0, 9.0, 1.5) is None          # the step is 8
    assert edges.refine(img, coarse, 3.0, 3.0, 7.0, 1.5) is not None
    for mc in (7.0, 9.0):
        py, nat = both(img, coarse, 3.0, 3.0, mc)
        assert np.max(np.abs(py - nat)) <= TOL_PX


def test_one_side_without_clean_crossings_keeps_all_corners(edges):
    img, truth = square_image(40.0, 0.0, 1, 0.8, 0.0, seed=2)
    y_bottom = int(round(truth[2, 1]))
    erased = img.copy()
    erased[y_bottom - 4:y_bottom + 5, :] = 20.0   # the bottom edge is gone
    assert edges.refine(img, truth, 3.0, 3.0, 2.0, 1.5) is not None
    assert edges.refine(erased, truth, 3.0, 3.0, 2.0, 1.5) is None
    py, nat = both(erased, truth, 3.0, 3.0, 2.0)
    assert np.array_equal(py, truth) and np.array_equal(nat, truth)


def test_parallel_adjacent_sides_keep_the_input(edges):
    """Corners 0-1-2 on one straight edge (a triangle): sides 0 and 1 fit the same line and
    cannot be intersected."""
    yy, xx = np.mgrid[0:64, 0:64]
    img = np.where((yy >= 20) & (yy - 20 <= np.minimum(xx - 10, 50 - xx)), 28.0, 20.0).astype(np.float32)
    c = np.array([[10.0, 19.5], [30.0, 19.5], [50.0, 19.5], [30.0, 39.5]])
    assert edges.refine(img, c, 1.0, 1.0, 2.0, 1.5) is None
    py, nat = both(img, c, 1.0, 1.0, 2.0)
    assert np.array_equal(py, c) and np.array_equal(nat, c)


def test_a_corner_that_would_move_too_far_keeps_its_place(edges):
    img, truth = square_image(48.0, math.radians(-7.0), 1, 0.9, 0.02, seed=9)
    coarse = truth + np.array([[0.3, -0.2], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])
    coarse[2] += [1.6, 1.2]          # 2 px off
    py, nat = both(img, coarse, 4.0, 4.0, 2.0, max_shift_px=1.0)
    assert np.max(np.abs(py - nat)) <= TOL_PX
    assert np.array_equal(nat[2], coarse[2])
    assert not np.array_equal(nat[0], coarse[0])
    assert np.hypot(*(nat[0] - truth[0])) < 0.2
    # with a larger allowance the far corner is refined too, most of the way to the truth
    py, nat = both(img, coarse, 4.0, 4.0, 2.0, max_shift_px=3.0)
    assert np.max(np.abs(py - nat)) <= TOL_PX
    assert np.hypot(*(nat[2] - truth[2])) < 0.25 * np.hypot(*(coarse[2] - truth[2]))


# ---- (c) bad inputs raise, naming the argument -----------------------------------------------------

GOOD_IMG = np.zeros((32, 32), np.float32)
GOOD_C = np.array([[4.0, 4.0], [20.0, 4.0], [20.0, 20.0], [4.0, 20.0]])


@pytest.mark.parametrize("img,exc,words", [
    (np.zeros((32, 32), np.float64), TypeError, ["img", "float32"]),
    (np.zeros((32, 32), np.uint16), TypeError, ["img", "float32"]),
    (np.zeros((4, 32, 32), np.float32), ValueError, ["img", "2-D"]),
    (np.zeros(32, np.float32), ValueError, ["img", "2-D"]),
    (np.zeros((32, 64), np.float32)[:, ::2], ValueError, ["img", "C-contiguous"]),
    (np.zeros((0, 32), np.float32), ValueError, ["img", "empty"]),
    ([[0.0] * 32] * 32, TypeError, ["img", "list"]),
    (None, TypeError, ["img"]),
    (b"\0" * 4096, TypeError, ["img", "float32"]),
], ids=["float64", "uint16", "3d", "1d", "strided", "empty", "list", "none", "bytes"])
def test_bad_images_raise_naming_img(edges, img, exc, words):
    with pytest.raises(exc) as e:
        edges.refine(img, GOOD_C, 2.0, 2.0, 1.0, 1.5)
    assert all(w in str(e.value) for w in words), str(e.value)


@pytest.mark.parametrize("corners,exc,words", [
    (GOOD_C.astype(np.float32), TypeError, ["corners", "float64"]),
    (GOOD_C[:3], ValueError, ["corners", "(4, 2)"]),
    (np.zeros((4, 3)), ValueError, ["corners", "(4, 2)"]),
    (np.zeros((2, 4)), ValueError, ["corners", "(4, 2)"]),
    (np.zeros(6), ValueError, ["corners", "6 values"]),
    (np.zeros((4, 4, 2))[:, 0, :], ValueError, ["corners", "C-contiguous"]),
    (np.where(np.eye(4, 2) > 0, np.nan, GOOD_C), ValueError, ["corners", "finite"]),
    (np.where(np.eye(4, 2) > 0, np.inf, GOOD_C), ValueError, ["corners", "finite"]),
    ([1.0] * 8, TypeError, ["corners", "list"]),
], ids=["float32", "three", "4x3", "2x4", "six", "strided", "nan", "inf", "list"])
def test_bad_corners_raise_naming_corners(edges, corners, exc, words):
    with pytest.raises(exc) as e:
        edges.refine(GOOD_IMG, corners, 2.0, 2.0, 1.0, 1.5)
    assert all(w in str(e.value) for w in words), str(e.value)


@pytest.mark.parametrize("pos,name,value,exc", [
    (2, "inner_px", "3", TypeError), (3, "outer_px", None, TypeError), (4, "min_contrast", object(), TypeError),
    (5, "max_shift_px", [1.5], TypeError), (2, "inner_px", math.nan, ValueError), (3, "outer_px", math.inf, ValueError),
])
def test_bad_numbers_raise_naming_the_argument(edges, pos, name, value, exc):
    args = [GOOD_IMG, GOOD_C, 2.0, 2.0, 1.0, 1.5]
    args[pos] = value
    with pytest.raises(exc, match=name):
        edges.refine(*args)


def test_wrong_argument_count_raises(edges):
    with pytest.raises(TypeError, match="6 positional arguments"):
        edges.refine(GOOD_IMG, GOOD_C, 2.0)


def test_numbers_of_other_types_are_accepted(edges):
    img, truth = square_image(30.0, 0.2, 1, 0.8, 0.0, seed=4)
    a = edges.refine(img, truth.reshape(8), np.float32(3.0), 3, np.float64(2.0), 1.5)
    b = edges.refine(img, truth, 3.0, 3.0, 2.0, 1.5)
    assert a is not None and a == b


def test_wrapper_native_true_requires_the_kernel(edges, monkeypatch):
    img, truth = square_image(30.0, 0.2, 1, 0.8, 0.0, seed=4)
    with pytest.raises(TypeError, match="img"):
        refine_corners_by_edges(img.astype(np.uint16), truth, 3.0, 3.0, 2.0, native=True)
    # a non-float32 image on the default path takes the numpy code (cv2.remap reads any depth)
    u16 = np.round(img * 100).astype(np.uint16)
    assert np.array_equal(refine_corners_by_edges(u16, truth, 3.0, 3.0, 200.0),
                          _refine_corners_by_edges_py(u16, truth, 3.0, 3.0, 200.0))
    monkeypatch.setattr(aruco, "_edges", None)
    with pytest.raises(RuntimeError, match="not built"):
        refine_corners_by_edges(img, truth, 3.0, 3.0, 2.0, native=True)
    assert np.array_equal(refine_corners_by_edges(img, truth, 3.0, 3.0, 2.0),
                          _refine_corners_by_edges_py(img, truth, 3.0, 3.0, 2.0))


@pytest.mark.parametrize("scale", [1e6, 1e30, 1e300])
def test_corners_far_off_the_image_and_odd_pixels_never_crash(edges, scale):
    img = np.array([[0.0, np.inf], [-np.inf, np.nan]], np.float32)
    c = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]]) * scale
    for im in (img, np.ones((1, 1), np.float32), np.ones((1, 300), np.float32)):
        out = edges.refine(im, c, 2.0, 2.0, 0.0, 1.5)
        assert out is None or (isinstance(out, tuple) and len(out) == 8)
    # a tall, one-pixel-wide image reads its single column everywhere: no edges, no crossings
    assert edges.refine(np.arange(64, dtype=np.float32).reshape(64, 1), np.array([[0.0, 10.0], [0.0, 30.0],
                        [-20.0, 30.0], [-20.0, 10.0]]), 2.0, 2.0, 0.5, 1.5) is None
