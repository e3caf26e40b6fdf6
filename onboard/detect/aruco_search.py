"""Stage 5 of the pad detector: OpenCV's ``cv2.aruco.ArucoDetector`` on an 8-bit crop around the
plate candidate (or the lock), restricted to the pad's dictionary and id, inverted markers enabled
for cold polarity; corners re-fitted from the marker's whole outer edges (:mod:`onboard.detect.aruco`).
Whether they are a square of the right size on the pad plane is the association's check
(:mod:`onboard.detect.association`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from onboard.detect.aruco import marker_bits, refine_corners_by_edges
from onboard.detect.blobs import Blob
from onboard.detect.config import DetectorConfig
from onboard.perception_types import DetectionMode
from protocol.messages import Marker, Polarity


EDGE_PAD_PX = 6
"""Replicated pixels added on each side where a crop meets the frame edge, at the resolution the
search runs at (a crop that is decimated by n gets n times as many)."""


def decimation(edge_px: int, max_crop_px: int) -> int:
    """The integer factor a crop of this edge is decimated by before the search (1: none)."""
    return max(2, int(round(edge_px / max_crop_px))) if edge_px > 1.5 * max_crop_px else 1


def side_lengths(pts: np.ndarray) -> np.ndarray:
    """Lengths of the four sides of a (4, 2) quadrilateral."""
    d = pts - pts[[3, 0, 1, 2]]
    return np.sqrt((d * d).sum(axis=1))


class ArucoSearch:
    """The ArUco search for one plate in frames of ``width_px`` x ``height_px``."""

    def __init__(self, plate: Marker, config: DetectorConfig, width_px: int, height_px: int) -> None:
        self.plate = plate
        self.config = config
        self.width_px, self.height_px = width_px, height_px
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, plate.aruco_dictionary))
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = 3
        if config.aruco_edge_refine:
            # the crops are normalised (72..~190 px, the marker a bit over half of it, so 6-20 px
            # cells): one adaptive-threshold scale finds it; OpenCV's default tries 3, 13 and 23 px
            # and costs 2-3x as much. Without the edge refinement OpenCV's corners are the result,
            # and its several scales give better ones.
            params.adaptiveThreshWinSizeMin = config.aruco_threshold_window_px
            params.adaptiveThreshWinSizeMax = config.aruco_threshold_window_px
        params.detectInvertedMarker = plate.polarity is Polarity.COLD
        self._detector = cv2.aruco.ArucoDetector(dictionary, params)
        # the fallback for a plate that should hold a marker the fast search missed: more
        # adaptive-threshold scales on a larger crop (measured: issue 16, `tland bench perception`)
        self._fallback: cv2.aruco.ArucoDetector | None = None
        fw = sorted(set(config.aruco_fallback_window_px))
        if fw:
            fparams = cv2.aruco.DetectorParameters()
            for name in ("cornerRefinementMethod", "cornerRefinementWinSize", "detectInvertedMarker"):
                setattr(fparams, name, getattr(params, name))
            fparams.adaptiveThreshWinSizeMin = fw[0]
            fparams.adaptiveThreshWinSizeMax = fw[-1]
            fparams.adaptiveThreshWinSizeStep = max(1, fw[1] - fw[0]) if len(fw) > 1 else 10
            self._fallback = cv2.aruco.ArucoDetector(dictionary, fparams)
        self.n_fallback = 0
        """How many crops the fallback search was run on, and found the marker in (diagnostics)."""
        self.n_fallback_found = 0

    def find(self, img: np.ndarray, blobs: list[Blob], is_plate: list[bool], mode: DetectionMode,
             plate_edge: float, marker_edge: float = 0.0) -> np.ndarray | None:
        """The marker's corners (frame pixels, OpenCV's order) around the plate candidates (at
        most two, heaviest first; in ArUco mode the largest blob, else the full frame), or None.
        A clipped blob is a candidate only where ``is_plate`` says it can hold the marker."""
        c = self.config
        W, H = self.width_px, self.height_px
        boxes: list[tuple[int, int, int, int]] = []
        plates = [b for b, p in zip(blobs, is_plate) if p]
        if mode is DetectionMode.ARUCO:
            # close up the largest component (a clipped one only when it can hold the marker)
            usable = [b for b, p in zip(blobs, is_plate) if p or not b.clipped]
            plates = sorted(usable, key=lambda b: -b.edge_px)[:1]
        for b in sorted(plates, key=lambda b: -b.mass)[:2]:
            bx0, by0, bx1, by1 = b.box
            cx, cy = 0.5 * (bx0 + bx1), 0.5 * (by0 + by1)
            half = 0.5 * c.aruco_crop_scale * max(bx1 - bx0, by1 - by0, plate_edge) + 4
            boxes.append((max(0, int(cx - half)), max(0, int(cy - half)), min(W, int(cx + half) + 1), min(H, int(cy + half) + 1)))
        n_plates = len(boxes)
        if not boxes and mode is DetectionMode.ARUCO and c.aruco_full_frame_fallback:
            boxes.append((0, 0, W, H))
        crops = []
        for (bx0, by0, bx1, by1) in boxes:
            crop = img[by0:by1, bx0:bx1].astype(np.float32)
            # a crop cut by the frame edge: repeat the edge pixels, so a marker close to the edge
            # keeps OpenCV's distance to the border and its outer edge a bright side to refine on
            # (in the decimated crop too: a plate filling a third of the frame, 15 cm at 0.6 m
            # behind a 32 deg lens, was missed when its margin ended a few pixels from the edge)
            ep = EDGE_PAD_PX * decimation(max(bx1 - bx0, by1 - by0), c.aruco_max_crop_px)
            pl, pt = (ep if bx0 == 0 else 0), (ep if by0 == 0 else 0)
            pr, pb = (ep if bx1 == W else 0), (ep if by1 == H else 0)
            if pl or pt or pr or pb:
                crop = cv2.copyMakeBorder(crop, pt, pb, pl, pr, cv2.BORDER_REPLICATE)
            crops.append((crop, bx0 - pl, by0 - pt))
            corners = self.in_crop(crop, bx0 - pl, by0 - pt)
            if corners is not None:
                return corners
        # nothing on a plate candidate where the marker should be readable: the slower search
        if self._fallback is not None and marker_edge >= c.aruco_fallback_min_marker_px:
            for crop, ox, oy in crops[:n_plates]:
                self.n_fallback += 1
                corners = self.in_crop(crop, ox, oy, fallback=True)
                if corners is not None:
                    self.n_fallback_found += 1
                    return corners
        return None

    def in_crop(self, crop: np.ndarray, ox: int, oy: int, fallback: bool = False) -> np.ndarray | None:
        """ArUco on one float32 crop whose top-left pixel is ``(ox, oy)``: small crops are
        upscaled, large ones downscaled (speed), and the corners are then refined on the
        full-resolution crop. ``fallback``: the slower search (more threshold scales, larger crop)."""
        c = self.config
        max_crop = c.aruco_fallback_max_crop_px if fallback else c.aruco_max_crop_px
        detector = self._fallback if fallback and self._fallback is not None else self._detector
        if crop.size == 0:
            return None
        lo, hi = float(crop.min()), float(crop.max())
        if hi - lo <= 0:
            return None
        u8 = cv2.convertScaleAbs(crop, alpha=255.0 / (hi - lo), beta=-lo * 255.0 / (hi - lo))
        edge = max(crop.shape)
        scale = 1.0
        if edge < c.aruco_min_crop_px:
            scale = float(math.ceil(c.aruco_min_crop_px / edge))
            img = cv2.resize(u8, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
        elif edge > 1.5 * max_crop:
            # an integer decimation: OpenCV's area resize has a fast path for it (about 30x faster)
            n = decimation(edge, max_crop)
            hh, ww = (crop.shape[0] // n) * n, (crop.shape[1] // n) * n
            scale = 1.0 / n
            img = cv2.resize(u8[:hh, :ww], (ww // n, hh // n), interpolation=cv2.INTER_AREA)
        else:
            img = u8
        corners, ids, _ = detector.detectMarkers(img)
        if ids is None:
            return None
        for cs, i in zip(corners, ids.ravel()):
            if int(i) != self.plate.aruco_id:
                continue
            pts = cs.reshape(4, 2).astype(np.float64)
            pts = (pts + 0.5) / scale - 0.5  # back to crop pixel centres
            sides = side_lengths(pts)
            if scale < 1.0:
                win = int(max(2, min(8, float(sides.min()) / 12)))
                p32 = pts.astype(np.float32).reshape(-1, 1, 2)
                cv2.cornerSubPix(u8, p32, (win, win), (-1, -1),
                                 (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
                refined = p32.reshape(4, 2).astype(np.float64)
                # a refinement that wandered off (to an inner cell's corner) keeps the coarse corner
                moved = np.hypot(*(refined - pts).T)
                pts = np.where((moved < 1.0 / scale)[:, None], refined, pts)
                sides = side_lengths(pts)
            if c.aruco_edge_refine:
                n_cells = marker_bits(self.plate).shape[0]
                cell_px = float(sides.mean()) / n_cells
                margin_px = cell_px * n_cells * self.plate.margin_m / self.plate.size_m
                contrast = 0.2 * (hi - lo)
                pts = refine_corners_by_edges(crop, pts, cell_px, margin_px if margin_px > 0 else cell_px, contrast,
                                              max_shift_px=max(1.5, 1.5 / scale), native=None if c.native else False)
            return pts + np.array([ox, oy])
        return None
