"""Tunables of the pad detector (:class:`~onboard.detect.detector.PadDetector`), one frozen
dataclass with unit and default per field; invalid combinations are refused at construction."""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, kw_only=True)
class DetectorConfig:
    """Tunables of :class:`PadDetector`, with units and defaults."""

    aruco_only_below_m: float = 1.0
    blobs_only_above_m: float = 4.0
    mode_hysteresis_m: float = 0.15
    """A mode is left only this far beyond its boundary."""
    min_height_m: float = 0.05
    max_height_m: float = 80.0
    max_tilt_rad: float = math.radians(35.0)
    bg_tile_px: int = 32
    """Largest background tile (the tile is about twice the plate's expected size, within limits)."""
    bg_tile_min_px: int = 8
    threshold_sigma: float = 7.0
    min_threshold: float = 2.0
    """Floor of the threshold in frame counts (8-bit AGC frames have a quantised noise floor)."""
    weight_sigma: float = 2.0
    """Pixels above this many sigmas weigh in the sub-pixel centroid."""
    max_components: int = 64
    size_tolerance: float = 2.0
    """Accepted component box edge: expected / tol - 2 px .. expected * tol + 3 px."""
    match_tol_px: float = 2.5
    match_tol_min_m: float = 0.03
    match_tol_rel: float = 0.03
    """Association gate in S: max(min, px * h / f, rel * distance)."""
    min_outer_blobs: int = 2
    min_outer_if_visible: int = 3
    """A hypothesis with fewer outer blobs is refused when the missing one should be well inside the image."""
    ambiguity_margin: float = 0.25
    """A second assignment within this fraction of the gate of the best rms is ambiguous."""
    roi_margin_px: int = 40
    aruco_crop_scale: float = 1.8
    aruco_min_crop_px: int = 72
    """Small crops are upscaled to at least this edge before ArUco runs on them."""
    aruco_max_crop_px: int = 128
    """Large crops (a plate close to the camera) are decimated by an integer factor (at least 2) to
    about this edge for the ArUco search."""
    aruco_threshold_window_px: int = 7
    """The one adaptive-threshold window of the ArUco search on the normalised crop (odd, >= 3;
    with ``aruco_edge_refine`` only, else OpenCV's default scales)."""
    aruco_fallback_window_px: tuple[int, ...] = (7,)
    """Adaptive-threshold windows of the fallback search: when the fast search finds nothing on a
    plate candidate that should hold a readable marker, it is searched again with these scales on
    a crop decimated to at most ``aruco_fallback_max_crop_px`` (empty: no fallback). Measured on
    952 rendered frames with the whole plate in view, 0.4-2.2 m (issue 16): 10 misses without the
    fallback, 1 with the larger crop alone, 3-4 with (7, 13) or (5, 9): the larger crop is the remedy,
    more scales are not."""
    aruco_fallback_max_crop_px: int = 192
    aruco_fallback_min_marker_px: float = 30.0
    """The fallback runs only where the marker is expected at least this big (5 px cells for 4x4):
    a smaller one is legitimately unreadable often, and the blobs carry the fix there."""
    aruco_full_frame_fallback: bool = True
    aruco_edge_refine: bool = True
    """Re-fit the corners from the marker's whole outer edges (see onboard.detect.aruco)."""
    aruco_square_tolerance: float = 0.04
    """Sides and diagonals of the ArUco corners on the plane may differ by this fraction."""
    native: bool = True
    """Use the native kernels (onboard/detect/_native) when they are built; False = the Python path."""
    max_saturated_fraction: float = 0.5
    mask_fraction: float = 0.1
    """Share of the plate excess that its mask cells show (for the plate's hot centroid)."""

    def __post_init__(self) -> None:
        problems = []
        if not 0 < self.aruco_only_below_m < self.blobs_only_above_m:
            problems.append("need 0 < aruco_only_below_m < blobs_only_above_m")
        if not 0 <= self.mode_hysteresis_m < self.aruco_only_below_m:
            problems.append("mode_hysteresis_m must be in [0, aruco_only_below_m)")
        if self.bg_tile_px < 4:
            problems.append("bg_tile_px must be >= 4")
        if self.threshold_sigma <= 0 or self.weight_sigma <= 0:
            problems.append("threshold_sigma and weight_sigma must be > 0")
        if self.size_tolerance < 1.0:
            problems.append("size_tolerance must be >= 1")
        if self.aruco_threshold_window_px < 3 or self.aruco_threshold_window_px % 2 == 0:
            problems.append("aruco_threshold_window_px must be odd and >= 3")
        if any(w < 3 or w % 2 == 0 for w in self.aruco_fallback_window_px):
            problems.append("aruco_fallback_window_px must be odd and >= 3")
        if self.aruco_fallback_max_crop_px < 16:
            problems.append("aruco_fallback_max_crop_px must be >= 16")
        if self.min_outer_blobs < 1:
            problems.append("min_outer_blobs must be >= 1")
        if problems:
            raise ValueError("DetectorConfig: " + "; ".join(problems))
