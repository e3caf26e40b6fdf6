"""The pad's ArUco plate: its bit pattern, corner order and hot-area centroid.

Orientation on the pad: the marker image's top edge faces pad +x ("north"), its right edge pad
+y, so a nadir camera at yaw 0 (image top = forward = pad north) reads it upright. OpenCV's corner
order (top-left, top-right, bottom-right, bottom-left) is then, relative to the marker centre in
P with half size a: (+a, -a), (+a, +a), (-a, +a), (-a, -a).

Thermal plate (paper section 4.1): a heated plate behind a mask. Open cells (white bits) and the
heated margin around the marker are at plate temperature, mask cells (black bits and the black
border) near ambient. Seen from far away the plate is one blob whose intensity centroid is the
centroid of its open area, which is not the marker centre: :func:`hot_centroid_m` gives it, so
that the blob-mode centre point has an exact world position.
"""

from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from protocol.messages import Marker

try:  # the optional C kernel (setup.py builds it); the numpy code is the reference and fallback
    from onboard.detect import _edges
except ImportError:
    _edges = None

ARUCO_BORDER_BITS = 1


@lru_cache(maxsize=64)
def _bits(dictionary: str, aruco_id: int) -> np.ndarray:
    d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
    n = int(d.markerSize) + 2 * ARUCO_BORDER_BITS
    img = cv2.aruco.generateImageMarker(d, aruco_id, n, borderBits=ARUCO_BORDER_BITS)
    bits = img > 127
    bits.setflags(write=False)
    return bits


def marker_bits(marker: Marker) -> np.ndarray:
    """(n, n) bool, True = white (open) cell, row 0 at pad +x, column 0 at pad -y; border included."""
    if marker.aruco_dictionary is None or marker.aruco_id is None:
        raise ValueError(f"marker {marker.marker_id} is not an ArUco marker")
    return _bits(marker.aruco_dictionary, marker.aruco_id)


def corner_offsets_m(size_m: float) -> np.ndarray:
    """(4, 2) pad-frame (x, y) of the OpenCV corners relative to the marker centre."""
    a = size_m / 2.0
    return np.array([[a, -a], [a, a], [-a, a], [-a, -a]])


def corners_p(marker: Marker) -> np.ndarray:
    """(4, 3) pad-frame corners of an ArUco marker in OpenCV order."""
    xy = corner_offsets_m(marker.size_m) + np.array([marker.x_m, marker.y_m])
    return np.column_stack([xy, np.zeros(4)])


def hot_centroid_m(marker: Marker, mask_fraction: float = 0.0) -> np.ndarray:
    """Pad-frame (x, y, 0) centroid of the plate's heat excess (open cells + margin).

    ``mask_fraction`` is how much of the plate's excess the mask cells still show (0 = ambient).
    """
    if marker.aruco_dictionary is None:
        return np.array([marker.x_m, marker.y_m, 0.0])
    bits = marker_bits(marker)
    n = bits.shape[0]
    cell = marker.size_m / n
    rows, cols = np.mgrid[0:n, 0:n]
    cx = marker.size_m / 2.0 - (rows + 0.5) * cell     # +x at row 0
    cy = -marker.size_m / 2.0 + (cols + 0.5) * cell    # +y to the right
    w = np.where(bits, 1.0, mask_fraction) * cell * cell
    # margin ring: symmetric about the centre, so it adds area at the centre
    outer = marker.outer_size_m
    ring_area = outer * outer - marker.size_m * marker.size_m
    total = w.sum() + ring_area
    x = (np.sum(w * cx)) / total
    y = (np.sum(w * cy)) / total
    return np.array([marker.x_m + x, marker.y_m + y, 0.0])


def refine_corners_by_edges(img: np.ndarray, corners: np.ndarray, inner_px: float, outer_px: float,
                            min_contrast: float, max_shift_px: float = 1.5, *,
                            native: bool | None = None) -> np.ndarray:
    """Corners (4, 2) re-estimated from the marker's four outer edges.

    The method is :func:`_refine_corners_by_edges_py`'s (the reference). ``native``: None runs the
    C kernel ``onboard.detect._edges`` when it is built and ``img`` is a 2-D float32 array (the
    same corners to ~1e-13 px, 10-20x faster per call), else the numpy code; True insists on the kernel
    (RuntimeError when it is not built; the kernel raises TypeError/ValueError for arguments it
    does not take); False always runs the numpy code.
    """
    if native is None:
        native = _edges is not None and isinstance(img, np.ndarray) and img.dtype == np.float32 and img.ndim == 2
    if not native:
        return _refine_corners_by_edges_py(img, corners, inner_px, outer_px, min_contrast, max_shift_px)
    if _edges is None:
        raise RuntimeError("the native kernel onboard.detect._edges is not built "
                           "(pip install -e . compiles it; python -m onboard.detect.native reports it)")
    c = np.asarray(corners, dtype=np.float64).reshape(4, 2)
    res = _edges.refine(np.ascontiguousarray(img), np.ascontiguousarray(c), float(inner_px), float(outer_px),
                        float(min_contrast), float(max_shift_px))
    return c if res is None else np.array(res).reshape(4, 2)


def _refine_corners_by_edges_py(img: np.ndarray, corners: np.ndarray, inner_px: float, outer_px: float,
                                min_contrast: float, max_shift_px: float = 1.5) -> np.ndarray:
    """Corners (4, 2) re-estimated from the marker's four outer edges (numpy; the reference).

    OpenCV's corner refinement looks at a small window around each corner, where blur pulls an
    L-shaped corner inwards by a few tenths of a pixel. Here each side is sampled along its whole
    length: across the edge, between the black border (``inner_px`` wide) and the heated margin
    (``outer_px``), the 50 % crossing of the intensity profile is an unbiased edge point for a
    symmetric PSF; a line is fitted through them and adjacent lines are intersected. Works for
    either polarity. A corner that would move more than ``max_shift_px`` keeps its old place.
    """
    c = np.asarray(corners, dtype=np.float64).reshape(4, 2)
    centre = c.mean(axis=0)
    r = float(np.clip(0.8 * min(inner_px, outer_px), 0.8, 3.0))
    offs = np.arange(-r, r + 1e-9, 0.25)
    a, b = c, np.roll(c, -1, axis=0)                 # side i runs from corner i to corner i+1
    d = b - a
    length = np.hypot(d[:, 0], d[:, 1])
    if np.any(length < 4.0):
        return c
    d = d / length[:, None]
    n = np.column_stack([-d[:, 1], d[:, 0]])
    flip = np.sum(n * (0.5 * (a + b) - centre), axis=1) < 0
    n[flip] *= -1.0                                  # outwards
    m = int(np.clip(length.min() / 2.0, 4, 32))
    ts = np.linspace(0.15, 0.85, m)
    pts = a[:, None, :] + ts[None, :, None] * (b - a)[:, None, :]            # (4, m, 2)
    samp = pts[:, :, None, :] + offs[None, None, :, None] * n[:, None, None, :]  # (4, m, k, 2)
    k = len(offs)
    prof = cv2.remap(img, samp[..., 0].reshape(4 * m, k).astype(np.float32),
                     samp[..., 1].reshape(4 * m, k).astype(np.float32), cv2.INTER_LINEAR,
                     borderMode=cv2.BORDER_REPLICATE).astype(np.float64).reshape(4, m, k)
    inner = prof[..., :2].mean(axis=-1)
    outer = prof[..., -2:].mean(axis=-1)
    contrast = outer - inner
    sgn = (prof - 0.5 * (inner + outer)[..., None]) * np.sign(contrast)[..., None]
    cross = (sgn[..., :-1] < 0) & (sgn[..., 1:] >= 0)
    ok = (np.abs(contrast) > min_contrast) & (cross.sum(axis=-1) == 1)   # one clean crossing per profile
    if np.any(ok.sum(axis=1) < 3):
        return c
    j = np.argmax(cross, axis=-1)
    s0 = np.take_along_axis(sgn, j[..., None], axis=-1)[..., 0]
    s1 = np.take_along_axis(sgn, (j + 1)[..., None], axis=-1)[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        off = offs[j] + s0 / (s0 - s1) * (offs[1] - offs[0])
    e = pts + np.where(ok, off, 0.0)[..., None] * n[:, None, :]            # edge points (4, m, 2)
    w = ok.astype(np.float64)
    cnt = w.sum(axis=1)
    mean = (e * w[..., None]).sum(axis=1) / cnt[:, None]
    dev = (e - mean[:, None, :]) * w[..., None]
    cov = np.einsum("smi,smj->sij", dev, e - mean[:, None, :]) / cnt[:, None, None]
    _, vecs = np.linalg.eigh(cov)
    dirs = vecs[:, :, 1]                                                   # principal direction per side
    # corner i is where side i-1 meets side i
    p1, d1 = np.roll(mean, 1, axis=0), np.roll(dirs, 1, axis=0)
    p2, d2 = mean, dirs
    det = d1[:, 0] * (-d2[:, 1]) - (-d2[:, 0]) * d1[:, 1]
    if np.any(np.abs(det) < 1e-6):
        return c
    rhs = p2 - p1
    t1 = (rhs[:, 0] * (-d2[:, 1]) - (-d2[:, 0]) * rhs[:, 1]) / det
    q = p1 + t1[:, None] * d1
    moved = np.hypot(*(q - c).T)
    return np.where((moved <= max_shift_px)[:, None], q, c)
