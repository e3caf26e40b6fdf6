"""The landing-pad detector (paper section 4.3), made robust.

Stages (numbered in the code, each timed into ``Detection.timings_s``):

1. input checks: frame shape/dtype/NaN/flat/saturated, height and attitude; a bad input gives
   ``ok=False`` with a reason (never an exception);
2. mode from the radar height with hysteresis (:class:`DetectionMode`): below
   ``aruco_only_below_m`` (1 m) ArUco only, up to ``blobs_only_above_m`` (4 m) ArUco and blobs,
   above blobs only;
3. signal image in the search windows: after a lock with every marker seen, a small window around
   each marker; else the ROI around the last lock; else (and as the fallback) the full frame.
   ``s = +-(frame - local background)`` (sign from the pad's polarity); the local background is a
   tile mean filtered by a 5 x 5 tile median, with tiles about twice the plate's expected size
   (8-32 px), so the plate does not lift its own background close up and ground texture is
   followed far away; the noise sigma is a MAD estimate;
4. blobs: ``s > threshold_sigma * sigma``, outer contours, a size gate from the height prior
   (marker size x focal length / height), and an intensity-weighted sub-pixel centroid over each
   component's box; one rule in every mode: a component cut by the window edge never contributes
   a point (it is only a place to look for the marker, stage 5);
5. ArUco: OpenCV's ``cv2.aruco.ArucoDetector`` on an 8-bit crop around the plate candidate (or the
   lock; a candidate cut by the image edge too, when its visible part can hold the marker), restricted to the pad's dictionary and id, inverted markers enabled for cold polarity;
   corners re-fitted from the marker's whole outer edges (onboard.detect.aruco) and checked to be
   a square of the right size on the pad plane;
6. projection of all candidates to the stabilized frame (eq. 1-4, each ray cut with the pad plane);
7. association (paper Fig. 6) as a rigid 2-D fit without mirror or scale: a centre candidate and
   one outer candidate at the right distance fix a yaw hypothesis; the other outer markers are
   predicted and gated; a hypothesis that leaves out a marker it places well inside the image
   needs all outer markers; most inliers then smallest residual wins; a different assignment as
   good as the best is reported as ambiguous; with an ArUco fix the blobs are predicted from it.

Here: stages 1, 2 and 6, the search windows and the lock, and the order of the stages; the
stages themselves are :mod:`onboard.detect.blobs` (3, 4), :mod:`onboard.detect.aruco_search` (5)
and :mod:`onboard.detect.association` (7); the tunables :mod:`onboard.detect.config`.

The ``Detection`` (:mod:`onboard.perception_types`) carries, for each accepted point, the pixel, the marker id, the world point in
P (ArUco corners, the plate's hot-area centroid, blob centres) and its projection ``p_s`` into
the stabilized frame, which is what the estimators use.
"""

from __future__ import annotations

import math
import time

import cv2
import numpy as np

from onboard.camera.model import CameraModel
from onboard.detect.aruco_search import ArucoSearch
from onboard.detect.association import PatternMatcher
from onboard.detect.blobs import Blob, components, noise_sigma, signal_image
from onboard.detect.config import DetectorConfig
from onboard.estimate.projection import project_to_plane
from onboard.perception_types import Detection, DetectionMode, DetectStatus, PointKind
from protocol.messages import PadInfo, Polarity

__all__ = ["Detection", "DetectionMode", "DetectorConfig", "DetectStatus", "PadDetector", "PointKind"]


def _num(v: object) -> float:
    """float(v), or NaN for anything that is not a number (bad inputs are reported, not raised)."""
    try:
        return float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan


class PadDetector:
    """Finds the pad in thermal frames; stateful (mode hysteresis, lock/ROI). Never raises on bad input."""

    def __init__(self, camera: CameraModel, pad_info: PadInfo, config: DetectorConfig | None = None) -> None:
        self.camera = camera
        self.pad_info = pad_info
        self.config = config or DetectorConfig()
        self._matcher = PatternMatcher(camera, pad_info, self.config)
        self._plate = self._matcher.plate
        self._blobs = self._matcher.outer
        pol = [m.polarity for m in self._blobs] or [m.polarity for m in pad_info.markers]
        self.polarity = Polarity.COLD if pol.count(Polarity.COLD) > len(pol) / 2 else Polarity.HOT
        self._sign = 1.0 if self.polarity is Polarity.HOT else -1.0
        self._aruco = (ArucoSearch(self._plate, self.config, camera.width_px, camera.height_px)
                       if self._plate is not None else None)
        self._mode = DetectionMode.NONE
        self._lock_box: tuple[int, int, int, int] | None = None
        self._lock_marker_boxes: list[tuple[int, int, int, int]] | None = None
        self._lock_mode = DetectionMode.NONE

    # ---- state ----------------------------------------------------------------------------
    def set_active_markers(self, marker_ids: set[int] | None) -> None:
        """Markers the pad currently drives (from its status); None = all. A marker known to be
        off is not expected in view, so a pattern without it is not refused for missing it."""
        self._matcher.active = None if marker_ids is None else set(marker_ids)

    @property
    def mode(self) -> DetectionMode:
        return self._mode

    def reset(self) -> None:
        self._mode = DetectionMode.NONE
        self._lock_box = None
        self._lock_marker_boxes = None
        self._lock_mode = DetectionMode.NONE

    def _select_mode(self, h: float) -> DetectionMode:
        c = self.config
        lo, hi, hy = c.aruco_only_below_m, c.blobs_only_above_m, c.mode_hysteresis_m
        m = self._mode
        if m is DetectionMode.ARUCO and h < lo + hy:
            return m
        if m is DetectionMode.BLOBS and h >= hi - hy:
            return m
        if m is DetectionMode.MIXED and lo - hy <= h < hi + hy:
            return m
        if h < lo:
            return DetectionMode.ARUCO
        if h < hi:
            return DetectionMode.MIXED
        return DetectionMode.BLOBS

    # ---- entry point ---------------------------------------------------------------------
    def detect(self, frame: np.ndarray, height_m: float, roll_rad: float, pitch_rad: float, t_s: float = 0.0) -> Detection:
        t0 = time.perf_counter()
        timings: dict[str, float] = {}

        def fail(status: DetectStatus, reason: str, mode: DetectionMode, **kw: object) -> Detection:
            timings["total"] = time.perf_counter() - t0
            return Detection(t_s=_num(t_s), mode=mode, status=status, reason=reason, height_m=_num(height_m),
                             roll_rad=_num(roll_rad), pitch_rad=_num(pitch_rad), timings_s=timings, **kw)  # type: ignore[arg-type]

        # 1. input checks
        try:
            problem = self._check_inputs(frame, height_m, roll_rad, pitch_rad)
        except Exception as exc:  # the detector never raises on bad input
            problem = f"unusable input: {type(exc).__name__}: {exc}"
        if problem is None:
            img = np.asarray(frame)  # converted to float32 per search window, not here
            sat_level = 255.0 if frame.dtype == np.uint8 else (65535.0 if frame.dtype == np.uint16 else math.inf)
            flat, sat_frac = self._flatness(img, sat_level)
            if flat:
                problem = "flat frame (black, frozen level or lens cap): no contrast at all"
            elif sat_frac > self.config.max_saturated_fraction:
                problem = f"saturated frame ({100 * sat_frac:.0f} % of pixels at full scale)"
        timings["check"] = time.perf_counter() - t0
        if problem is not None:
            self._lock_box = None
            return fail(DetectStatus.BAD_INPUT, problem, DetectionMode.NONE)
        h = float(height_m)
        # 2. mode
        mode = self._select_mode(h)
        self._mode = mode
        try:
            return self._detect(img, h, float(roll_rad), float(pitch_rad), t_s, mode, timings, t0)
        except (cv2.error, ValueError, FloatingPointError, IndexError) as exc:  # defensive: report, do not raise
            self._lock_box = None
            return fail(DetectStatus.NOT_FOUND, f"internal detector error: {type(exc).__name__}: {exc}", mode)

    def _check_inputs(self, frame: object, height_m: float, roll_rad: float, pitch_rad: float) -> str | None:
        c = self.config
        if not isinstance(frame, np.ndarray):
            return f"frame is not an image array (got {type(frame).__name__})"
        if frame.ndim != 2:
            return f"frame must be single-channel 2-D, got shape {frame.shape}"
        if frame.shape != (self.camera.height_px, self.camera.width_px):
            return f"frame is {frame.shape[1]}x{frame.shape[0]}, camera is {self.camera.width_px}x{self.camera.height_px}"
        if frame.dtype.kind not in "uif":
            return f"frame dtype {frame.dtype} is not numeric"
        if frame.dtype.kind == "f" and not bool(np.isfinite(frame).all()):
            return "frame contains NaN or infinite pixels"
        for name, v in (("height_m", height_m), ("roll_rad", roll_rad), ("pitch_rad", pitch_rad)):
            try:
                fv = float(v)
            except (TypeError, ValueError):
                return f"{name} is not a number ({v!r})"
            if not math.isfinite(fv):
                return f"{name} is not finite ({v!r})"
        height_m, roll_rad, pitch_rad = float(height_m), float(roll_rad), float(pitch_rad)
        if height_m < c.min_height_m:
            return f"height {height_m:.3f} m below {c.min_height_m} m (negative or no radar reading)"
        if height_m > c.max_height_m:
            return f"height {height_m:.1f} m above {c.max_height_m} m"
        if abs(roll_rad) > c.max_tilt_rad or abs(pitch_rad) > c.max_tilt_rad:
            return (f"attitude beyond limits (roll {math.degrees(roll_rad):.1f} deg, pitch {math.degrees(pitch_rad):.1f} deg, "
                    f"limit {math.degrees(c.max_tilt_rad):.0f} deg)")
        return None

    @staticmethod
    def _flatness(img: np.ndarray, sat_level: float) -> tuple[bool, float]:
        sub = img[::8, ::8].astype(np.float32)
        lo, hi = float(sub.min()), float(sub.max())
        if hi - lo <= 0.0:
            mn, mx = float(np.min(img)), float(np.max(img))
            if mx - mn <= 0.0:
                return True, 1.0 if mx >= sat_level else 0.0
        sat = float(np.count_nonzero(sub >= sat_level)) / sub.size if math.isfinite(sat_level) else 0.0
        return False, sat

    # ---- the detector proper ------------------------------------------------------------
    def _detect(self, img: np.ndarray, h: float, roll: float, pitch: float, t_s: float, mode: DetectionMode,
                timings: dict[str, float], t0: float) -> Detection:
        W, H = self.camera.width_px, self.camera.height_px
        windows: list[list[tuple[int, int, int, int]]] = []
        if self._lock_mode is not mode:
            self._lock_box = None  # a lock from another mode looked for other markers
            self._lock_marker_boxes = None
        if self._lock_marker_boxes is not None and mode is not DetectionMode.ARUCO:
            windows.append(self._lock_marker_boxes)   # every marker was seen: a small window around each
        if self._lock_box is not None:
            windows.append([self._lock_box])
        windows.append([(0, 0, W, H)])
        last: Detection | None = None
        if mode is DetectionMode.ARUCO and self._lock_box is not None and self._aruco is not None:
            # locked in ArUco mode: the marker is where it was, go straight to ArUco on that crop
            ts = time.perf_counter()
            bx0, by0, bx1, by1 = self._lock_box
            corners = self._aruco.in_crop(img[by0:by1, bx0:bx1].astype(np.float32), bx0, by0)
            timings["aruco"] = time.perf_counter() - ts
            if corners is not None:
                base = dict(t_s=t_s, mode=mode, height_m=h, roll_rad=roll, pitch_rad=pitch, timings_s=timings,
                            used_roi=True, n_candidates=0)
                det = self._matcher.with_aruco(corners, [], [], np.zeros((0, 3)), np.zeros(0, bool), h, base)
                if det.ok:
                    self._update_lock(det)
                    det.timings_s["total"] = time.perf_counter() - t0
                    return det
        for wi, win in enumerate(windows):
            det = self._detect_in(img, h, roll, pitch, t_s, mode, timings, win, used_roi=wi < len(windows) - 1)
            if det.ok:
                self._update_lock(det)
                det.timings_s["total"] = time.perf_counter() - t0
                return det
            last = det
        self._lock_box = None
        self._lock_marker_boxes = None
        assert last is not None
        last.timings_s["total"] = time.perf_counter() - t0
        return last

    def _update_lock(self, det: Detection) -> None:
        pts = det.image_points_px
        W, H = self.camera.width_px, self.camera.height_px
        lo, hi = pts.min(axis=0), pts.max(axis=0)
        span = float((hi - lo).max())
        # room for motion between frames, and, when markers are missing, for the rest of the pad
        pad_px = max(self.pad_info.size_x_m, self.pad_info.size_y_m) * self.camera.focal_px / max(det.height_m, 0.1)
        missing = len(set(det.marker_ids.tolist())) < len(self.pad_info.markers)
        m = int(self.config.roi_margin_px + 0.1 * span + (0.5 * pad_px if missing and det.mode is not DetectionMode.ARUCO else 0))
        x0 = max(0, int(lo[0]) - m)
        y0 = max(0, int(lo[1]) - m)
        x1 = min(W, int(hi[0]) + m + 1)
        y1 = min(H, int(hi[1]) + m + 1)
        if (x1 - x0) * (y1 - y0) > 0.6 * W * H:
            self._lock_box = None  # no gain from a window that big
        else:
            self._lock_box = (x0, y0, x1, y1)
        self._lock_mode = det.mode
        self._lock_marker_boxes = None
        if not missing and det.mode is not DetectionMode.ARUCO:
            f = self.camera.focal_px / max(det.height_m, 0.1)
            extent: dict[int, list[float]] = {}   # marker id -> [u_min, v_min, u_max, v_max]
            for mid, (u, v) in zip(det.marker_ids.tolist(), pts.tolist()):
                e = extent.setdefault(mid, [u, v, u, v])
                e[0], e[1], e[2], e[3] = min(e[0], u), min(e[1], v), max(e[2], u), max(e[3], v)
            boxes = []
            for mid in sorted(extent):
                u0, v0, u1, v1 = extent[mid]
                half = 0.5 * self.pad_info.marker(mid).outer_size_m * f * self.config.size_tolerance
                mm = int(self.config.roi_margin_px * 0.6 + half) + 3
                boxes.append((max(0, int(u0) - mm), max(0, int(v0) - mm), min(W, int(u1) + mm + 1), min(H, int(v1) + mm + 1)))
            if sum((b[2] - b[0]) * (b[3] - b[1]) for b in boxes) < 0.5 * (x1 - x0) * (y1 - y0):
                self._lock_marker_boxes = boxes

    @staticmethod
    def _can_hold_marker(b: Blob, marker_edge_px: float, max_edge_px: float) -> bool:
        """A clipped plate candidate is searched when its visible part can hold the marker's whole
        quad (the heated margin may be cut, the marker's black border not) and it is not larger
        than a plate."""
        bx0, by0, bx1, by1 = b.box
        return min(bx1 - bx0, by1 - by0) >= 0.9 * marker_edge_px and b.edge_px <= max_edge_px

    def _detect_in(self, img: np.ndarray, h: float, roll: float, pitch: float, t_s: float, mode: DetectionMode,
                   timings: dict[str, float], wins: list[tuple[int, int, int, int]], used_roi: bool) -> Detection:
        c = self.config
        base = dict(t_s=t_s, mode=mode, height_m=h, roll_rad=roll, pitch_rad=pitch, timings_s=timings, used_roi=used_roi)
        f = self.camera.focal_px
        tol_size = c.size_tolerance
        blob_edge = (self._blobs[0].outer_size_m if self._blobs else 0.04) * f / h
        plate_edge = (self._plate.outer_size_m if self._plate is not None else 0.12) * f / h
        max_edge = max(blob_edge, plate_edge) * tol_size + 3
        blobs: list[Blob] = []
        clipped: list[Blob] = []
        sigma_frame = noise_sigma(img) if len(wins) > 1 else None
        # background tiles about twice the plate: small enough to follow ground texture far away,
        # big enough that the plate does not lift its own background close up
        tile = int(np.clip(2.0 * plate_edge, c.bg_tile_min_px, c.bg_tile_px))
        for (x0, y0, x1, y1) in wins:
            # 3. signal image in the window (small per-marker windows: the window's median is the background)
            ts = time.perf_counter()
            sub = img[y0:y1, x0:x1].astype(np.float32)
            sig, sigma = signal_image(sub, sign=self._sign, local=mode is not DetectionMode.ARUCO and len(wins) == 1,
                                      tile_px=tile, sigma=sigma_frame)
            thr = max(c.threshold_sigma * sigma, c.min_threshold)
            timings["background"] = timings.get("background", 0.0) + time.perf_counter() - ts
            # 4. blobs (size gate from the height prior before any per-component work)
            ts = time.perf_counter()
            found = components(sig, thr, max(c.weight_sigma * sigma, 0.5 * c.min_threshold), x0, y0,
                               max_edge_px=None if mode is DetectionMode.ARUCO else max_edge,
                               max_components=c.max_components, native=c.native)
            for b in found:  # windows may overlap: keep one copy of each blob
                if not any(abs(b.u - o.u) < 1.0 and abs(b.v - o.v) < 1.0 for o in blobs + clipped):
                    (clipped if b.clipped else blobs).append(b)
            timings["blobs"] = timings.get("blobs", 0.0) + time.perf_counter() - ts
        # one edge rule for every mode: a component cut by the window edge is never a point
        # (its centre would be biased); it is only a place to look for the marker
        is_plate = [plate_edge / tol_size - 2 <= b.edge_px <= plate_edge * tol_size + 3 for b in blobs]
        is_blob = [b.edge_px <= blob_edge * tol_size + 3 for b in blobs]
        cand_px = np.array([[b.u, b.v] for b in blobs]).reshape(-1, 2)
        base["n_candidates"] = len(blobs)
        base["candidates_px"] = cand_px

        # 5. ArUco (on plate candidates; a clipped one whose visible part can hold the marker too)
        aruco_corners: np.ndarray | None = None
        if mode in (DetectionMode.ARUCO, DetectionMode.MIXED) and self._aruco is not None:
            ts = time.perf_counter()
            marker_edge = self._plate.size_m * f / h if self._plate is not None else 0.0
            holds = [self._can_hold_marker(b, marker_edge, plate_edge * tol_size + 3) for b in clipped]
            aruco_corners = self._aruco.find(img, blobs + clipped, is_plate + holds, mode, plate_edge, marker_edge)
            timings["aruco"] = timings.get("aruco", 0.0) + time.perf_counter() - ts

        # 6. projection to S
        ts = time.perf_counter()
        p_s, valid = project_to_plane(self.camera, cand_px, h, roll, pitch) if len(cand_px) else (np.zeros((0, 3)), np.zeros(0, bool))
        timings["project"] = timings.get("project", 0.0) + time.perf_counter() - ts

        # 7. association
        ts = time.perf_counter()
        try:
            if aruco_corners is not None:
                det = self._matcher.with_aruco(aruco_corners, blobs, is_blob, p_s, valid, h, base)
                if det.ok or mode is DetectionMode.ARUCO:
                    return det
            if mode is DetectionMode.ARUCO:
                return Detection(status=DetectStatus.NOT_FOUND, reason="ArUco mode: marker not found", **base)  # type: ignore[arg-type]
            return self._matcher.associate(blobs, is_plate, is_blob, cand_px, p_s, valid, h, base)
        finally:
            timings["associate"] = timings.get("associate", 0.0) + time.perf_counter() - ts
