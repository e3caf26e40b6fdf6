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
    assert marker.aruco_dictionary is not None and marker.aruco_id is not None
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
