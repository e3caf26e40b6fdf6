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
   (marker size x focal length / height), components cut by the window edge dropped, and an
   intensity-weighted sub-pixel centroid over each component's box;
5. ArUco: OpenCV's ``cv2.aruco.ArucoDetector`` on an 8-bit crop around the plate candidate (or the
   lock), restricted to the pad's dictionary and id, inverted markers enabled for cold polarity;
   corners re-fitted from the marker's whole outer edges (onboard.detect.aruco) and checked to be
   a square of the right size on the pad plane;
6. projection of all candidates to the stabilized frame (eq. 1-4, each ray cut with the pad plane);
7. association (paper Fig. 6) as a rigid 2-D fit without mirror or scale: a centre candidate and
   one outer candidate at the right distance fix a yaw hypothesis; the other outer markers are
   predicted and gated; a hypothesis that leaves out a marker it places well inside the image
   needs all outer markers; most inliers then smallest residual wins; a different assignment as
   good as the best is reported as ambiguous; with an ArUco fix the blobs are predicted from it.

The ``Detection`` carries, for each accepted point, the pixel, the marker id, the world point in
P (ArUco corners, the plate's hot-area centroid, blob centres) and its projection ``p_s`` into
the stabilized frame, which is what the estimators use.
"""

from __future__ import annotations

import enum
import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from onboard.camera.model import CameraModel
from onboard.detect.aruco import corners_p, hot_centroid_m, marker_bits, refine_corners_by_edges
from onboard.estimate.imu_aided import yaw_from_points
from onboard.estimate.projection import C_s_b, project_to_plane
from protocol.messages import MarkerKind, PadInfo, Polarity

try:  # the native stage 4 (onboard/detect/_native/blobs.c); the Python path below gives the same blobs
    from onboard.detect import _blobs as _native_blobs
except ImportError:  # pragma: no cover - a machine without a C compiler at install time
    _native_blobs = None


class DetectionMode(enum.Enum):
    NONE = "none"      # no valid height: nothing was tried
    ARUCO = "aruco"    # h < 1 m
    MIXED = "mixed"    # 1 m <= h < 4 m
    BLOBS = "blobs"    # h >= 4 m


class DetectStatus(enum.Enum):
    OK = "ok"
    BAD_INPUT = "bad_input"
    NOT_FOUND = "not_found"
    AMBIGUOUS = "ambiguous"


class PointKind(enum.Enum):
    ARUCO_CORNER = "aruco_corner"
    PLATE_CENTROID = "plate_centroid"
    BLOB = "blob"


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
        if self.min_outer_blobs < 1:
            problems.append("min_outer_blobs must be >= 1")
        if problems:
            raise ValueError("DetectorConfig: " + "; ".join(problems))


@dataclass(kw_only=True)
class Detection:
    """What the detector found in one frame (empty arrays when nothing)."""

    t_s: float
    mode: DetectionMode
    status: DetectStatus
    reason: str
    height_m: float
    roll_rad: float
    pitch_rad: float
    image_points_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    marker_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    point_kinds: list[PointKind] = field(default_factory=list)
    world_points_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    points_s_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    aruco_found: bool = False
    n_candidates: int = 0
    used_roi: bool = False
    yaw_hint_rad: float | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
    candidates_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def ok(self) -> bool:
        return self.status is DetectStatus.OK

    @property
    def n_points(self) -> int:
        return int(len(self.image_points_px))


@dataclass
class _Blob:
    u: float
    v: float
    box: tuple[int, int, int, int]  # x0, y0, x1, y1 (exclusive)
    edge_px: int
    mass: float


def _median(a: np.ndarray) -> float:
    """Median of a 1-D array (the upper one of the two middle values for an even count): a
    partial sort, far cheaper than np.median on the few hundred pixels the detector samples."""
    k = len(a) // 2
    return float(np.partition(a, k)[k])


def _num(v: object) -> float:
    """float(v), or NaN for anything that is not a number (bad inputs are reported, not raised)."""
    try:
        return float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return math.nan


# corner index pairs of the four sides and the two diagonals of a quadrilateral, and the factors
# that make them all equal for a square
_SQUARE_PAIRS = np.array([[0, 3], [1, 0], [2, 1], [3, 2], [0, 2], [1, 3]])
_SQUARE_SCALE = np.array([1.0, 1.0, 1.0, 1.0, 1.0 / math.sqrt(2.0), 1.0 / math.sqrt(2.0)])


def _side_lengths(pts: np.ndarray) -> np.ndarray:
    """Lengths of the four sides of a (4, 2) quadrilateral."""
    d = pts - pts[[3, 0, 1, 2]]
    return np.sqrt((d * d).sum(axis=1))


def _R2(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s], [s, c]])


class PadDetector:
    """Finds the pad in thermal frames; stateful (mode hysteresis, lock/ROI). Never raises on bad input."""

    def __init__(self, camera: CameraModel, pad_info: PadInfo, config: DetectorConfig | None = None) -> None:
        self.camera = camera
        self.pad_info = pad_info
        self.config = config or DetectorConfig()
        arucos = pad_info.aruco_markers()
        self._plate = arucos[0] if arucos else None
        self._blobs = pad_info.blob_markers()
        pol = [m.polarity for m in self._blobs] or [m.polarity for m in pad_info.markers]
        self.polarity = Polarity.COLD if pol.count(Polarity.COLD) > len(pol) / 2 else Polarity.HOT
        self._sign = 1.0 if self.polarity is Polarity.HOT else -1.0
        self._aruco = None
        if self._plate is not None:
            dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self._plate.aruco_dictionary))
            params = cv2.aruco.DetectorParameters()
            params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
            params.cornerRefinementWinSize = 3
            if self.config.aruco_edge_refine:
                # the crops are normalised (72..~190 px, the marker a bit over half of it, so 6-20 px
                # cells): one adaptive-threshold scale finds it; OpenCV's default tries 3, 13 and 23 px
                # and costs 2-3x as much. Without the edge refinement OpenCV's corners are the result,
                # and its several scales give better ones.
                params.adaptiveThreshWinSizeMin = self.config.aruco_threshold_window_px
                params.adaptiveThreshWinSizeMax = self.config.aruco_threshold_window_px
            params.detectInvertedMarker = self._plate.polarity is Polarity.COLD
            self._aruco = cv2.aruco.ArucoDetector(dictionary, params)
            self._plate_world = hot_centroid_m(self._plate, self.config.mask_fraction)
            self._plate_corners = corners_p(self._plate)
        self._outer_xy = np.array([[m.x_m, m.y_m] for m in self._blobs]).reshape(-1, 2)
        self._mode = DetectionMode.NONE
        self._active: set[int] | None = None
        self._lock_box: tuple[int, int, int, int] | None = None
        self._lock_marker_boxes: list[tuple[int, int, int, int]] | None = None
        self._lock_mode = DetectionMode.NONE

    # ---- state ----------------------------------------------------------------------------
    def set_active_markers(self, marker_ids: set[int] | None) -> None:
        """Markers the pad currently drives (from its status); None = all. A marker known to be
        off is not expected in view, so a pattern without it is not refused for missing it."""
        self._active = None if marker_ids is None else set(marker_ids)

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
        c = self.config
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
            corners = self._aruco_in(img[by0:by1, bx0:bx1].astype(np.float32), bx0, by0)
            timings["aruco"] = time.perf_counter() - ts
            if corners is not None:
                base = dict(t_s=t_s, mode=mode, height_m=h, roll_rad=roll, pitch_rad=pitch, timings_s=timings,
                            used_roi=True, n_candidates=0)
                det = self._assemble_with_aruco(corners, [], [], np.zeros((0, 3)), np.zeros(0, bool), h, base)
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

    def _detect_in(self, img: np.ndarray, h: float, roll: float, pitch: float, t_s: float, mode: DetectionMode,
                   timings: dict[str, float], wins: list[tuple[int, int, int, int]], used_roi: bool) -> Detection:
        c = self.config
        base = dict(t_s=t_s, mode=mode, height_m=h, roll_rad=roll, pitch_rad=pitch, timings_s=timings, used_roi=used_roi)
        f = self.camera.focal_px
        tol_size = c.size_tolerance
        blob_edge = (self._blobs[0].outer_size_m if self._blobs else 0.04) * f / h
        plate_edge = (self._plate.outer_size_m if self._plate is not None else 0.12) * f / h
        max_edge = max(blob_edge, plate_edge) * tol_size + 3
        blobs: list[_Blob] = []
        sigma_frame = self._noise_sigma(img) if len(wins) > 1 else None
        # background tiles about twice the plate: small enough to follow ground texture far away,
        # big enough that the plate does not lift its own background close up
        tile = int(np.clip(2.0 * plate_edge, c.bg_tile_min_px, c.bg_tile_px))
        for (x0, y0, x1, y1) in wins:
            # 3. signal image in the window (small per-marker windows: the window's median is the background)
            ts = time.perf_counter()
            sub = img[y0:y1, x0:x1].astype(np.float32)
            sig, sigma = self._signal(sub, local=mode is not DetectionMode.ARUCO and len(wins) == 1, sigma=sigma_frame,
                                      tile_px=tile)
            thr = max(c.threshold_sigma * sigma, c.min_threshold)
            timings["background"] = timings.get("background", 0.0) + time.perf_counter() - ts
            # 4. blobs (size gate from the height prior before any per-component work)
            ts = time.perf_counter()
            found = self._components(sig, thr, max(c.weight_sigma * sigma, 0.5 * c.min_threshold), x0, y0,
                                     max_edge_px=None if mode is DetectionMode.ARUCO else max_edge,
                                     centroids=mode is not DetectionMode.ARUCO)
            for b in found:  # windows may overlap: keep one copy of each blob
                if not any(abs(b.u - o.u) < 1.0 and abs(b.v - o.v) < 1.0 for o in blobs):
                    blobs.append(b)
            timings["blobs"] = timings.get("blobs", 0.0) + time.perf_counter() - ts
        is_plate = [plate_edge / tol_size - 2 <= b.edge_px <= plate_edge * tol_size + 3 for b in blobs]
        is_blob = [b.edge_px <= blob_edge * tol_size + 3 for b in blobs]
        cand_px = np.array([[b.u, b.v] for b in blobs]).reshape(-1, 2)
        base["n_candidates"] = len(blobs)
        base["candidates_px"] = cand_px

        # 5. ArUco
        aruco_corners: np.ndarray | None = None
        if mode in (DetectionMode.ARUCO, DetectionMode.MIXED) and self._aruco is not None:
            ts = time.perf_counter()
            aruco_corners = self._find_aruco(img, blobs, is_plate, mode, plate_edge)
            timings["aruco"] = timings.get("aruco", 0.0) + time.perf_counter() - ts

        # 6. projection to S
        ts = time.perf_counter()
        p_s, valid = project_to_plane(self.camera, cand_px, h, roll, pitch) if len(cand_px) else (np.zeros((0, 3)), np.zeros(0, bool))
        timings["project"] = timings.get("project", 0.0) + time.perf_counter() - ts

        # 7. association
        ts = time.perf_counter()
        try:
            if aruco_corners is not None:
                det = self._assemble_with_aruco(aruco_corners, blobs, is_blob, p_s, valid, h, base)
                if det.ok or mode is DetectionMode.ARUCO:
                    return det
            if mode is DetectionMode.ARUCO:
                return Detection(status=DetectStatus.NOT_FOUND, reason="ArUco mode: marker not found", **base)  # type: ignore[arg-type]
            return self._associate(blobs, is_plate, is_blob, cand_px, p_s, valid, h, base)
        finally:
            timings["associate"] = timings.get("associate", 0.0) + time.perf_counter() - ts

    # ---- 3. background and noise ---------------------------------------------------------
    def _noise_sigma(self, img: np.ndarray) -> float:
        """Temporal + fixed-pattern noise sigma of the frame from a sparse grid (MAD of neighbour differences)."""
        g = img[3::12, 5::12].astype(np.float32)
        d = (g[:, 1:] - g[:, :-1]).ravel()
        mad = _median(np.abs(d - _median(d)))
        return max(1.4826 * mad / math.sqrt(2.0), 0.3)

    def _signal(self, sub: np.ndarray, local: bool, sigma: float | None = None,
                tile_px: int | None = None) -> tuple[np.ndarray, float]:
        hh, ww = sub.shape
        t = tile_px or self.config.bg_tile_px
        if local and hh >= 2 * t and ww >= 2 * t:
            small = cv2.resize(sub, (max(1, ww // t), max(1, hh // t)), interpolation=cv2.INTER_AREA)
            if min(small.shape) >= 3:
                small = cv2.medianBlur(small, 5 if min(small.shape) >= 5 else 3)
            bg = cv2.resize(small, (ww, hh), interpolation=cv2.INTER_LINEAR)
            diff = cv2.subtract(sub, bg) if self._sign > 0 else cv2.subtract(bg, sub)
        else:
            step = max(1, int(math.sqrt(hh * ww / 1000)))
            med = _median(sub[::step, ::step].ravel())
            diff = cv2.subtract(sub, (med, 0.0, 0.0, 0.0)) if self._sign > 0 else cv2.subtract((med, 0.0, 0.0, 0.0), sub)
        if sigma is not None:
            return diff, sigma
        # noise: MAD of about 1500 pixels (hot markers are a small share of them)
        step = max(1, int(math.sqrt(hh * ww / 1500)))
        s = diff[1::step, 1::step].ravel()
        med = _median(s)
        sigma = 1.4826 * _median(np.abs(s - med))
        return diff, max(sigma, 0.3)

    # ---- 4. components ---------------------------------------------------------------------
    def _components(self, sig: np.ndarray, thr: float, wthr: float, x0: int, y0: int, max_edge_px: float | None,
                    centroids: bool = True) -> list[_Blob]:
        if self.config.native and _native_blobs is not None:
            found = _native_blobs.components(sig, float(thr), float(wthr), float(max_edge_px or 0.0), centroids,
                                             self.config.max_components)
            return [_Blob(u + x0, v + y0, (bx0 + x0, by0 + y0, bx1 + x0, by1 + y0), e, m)
                    for u, v, bx0, by0, bx1, by1, e, m in found]
        return self._components_py(sig, thr, wthr, x0, y0, max_edge_px, centroids)

    def _components_py(self, sig: np.ndarray, thr: float, wthr: float, x0: int, y0: int, max_edge_px: float | None,
                       centroids: bool = True) -> list[_Blob]:
        binary = cv2.compare(sig, (float(thr), 0.0, 0.0, 0.0), cv2.CMP_GT)
        # outer contours only: a connected blob's box, and the plate's inner cells (inside its heated
        # margin ring) are not separate candidates; much cheaper than a full labelling
        contours, _ = cv2.findContours(binary, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)
        if not contours:
            return []
        st = np.array([cv2.boundingRect(cn) for cn in contours], dtype=np.int64).reshape(-1, 4)
        hh, ww = sig.shape
        bx, by, bw, bh = st[:, 0], st[:, 1], st[:, 2], st[:, 3]
        edge = np.maximum(bw, bh)
        # cut by the frame or window edge: the centroid would be biased
        keep = (bx > 0) & (by > 0) & (bx + bw < ww) & (by + bh < hh) if centroids else np.ones(len(st), bool)
        if max_edge_px is not None:
            keep &= edge <= max_edge_px
        idx = np.flatnonzero(keep)
        if len(idx) == 0:
            return []
        idx = idx[np.argsort(-edge[idx], kind="stable")][: self.config.max_components]
        out: list[_Blob] = []
        boxes: list[tuple[int, int, int, int, int]] = []
        for k in idx:
            x, y, w, h = int(bx[k]), int(by[k]), int(bw[k]), int(bh[k])
            e = max(w, h)
            cx, cy = x + 0.5 * w, y + 0.5 * h
            # components inside a larger one's box, or small ones with their centre in a much larger
            # one's box, are the plate's inner cells
            if any((be > e and bx0 <= x and x + w <= bx1 and by0 <= y and y + h <= by1)
                   or (be > 2 * e and bx0 <= cx <= bx1 and by0 <= cy <= by1) for bx0, by0, bx1, by1, be in boxes):
                continue
            boxes.append((x, y, x + w, y + h, e))
            if not centroids:
                out.append(_Blob(cx + x0 - 0.5, cy + y0 - 0.5, (x + x0, y + y0, x + w + x0, y + h + y0), e, float(w * h)))
                continue
            ex0, ey0 = max(0, x - 2), max(0, y - 2)
            ex1, ey1 = min(ww, x + w + 2), min(hh, y + h + 2)
            patch = sig[ey0:ey1, ex0:ex1]
            wgt = np.where(patch > wthr, patch, np.float32(0.0))
            sx = wgt.sum(axis=0)
            m = float(sx.sum())
            if m <= 0:
                continue
            u = float(sx @ np.arange(ex0, ex1, dtype=np.float32)) / m
            v = float(wgt.sum(axis=1) @ np.arange(ey0, ey1, dtype=np.float32)) / m
            out.append(_Blob(u + x0, v + y0, (x + x0, y + y0, x + w + x0, y + h + y0), e, m))
        return out

    # ---- 5. ArUco --------------------------------------------------------------------------
    def _find_aruco(self, img: np.ndarray, blobs: list[_Blob], is_plate: list[bool], mode: DetectionMode,
                    plate_edge: float) -> np.ndarray | None:
        c = self.config
        W, H = self.camera.width_px, self.camera.height_px
        boxes: list[tuple[int, int, int, int]] = []
        plates = [b for b, p in zip(blobs, is_plate) if p]
        if mode is DetectionMode.ARUCO:
            plates = sorted(blobs, key=lambda b: -b.edge_px)[:1] if blobs else []
        for b in sorted(plates, key=lambda b: -b.mass)[:2]:
            bx0, by0, bx1, by1 = b.box
            cx, cy = 0.5 * (bx0 + bx1), 0.5 * (by0 + by1)
            half = 0.5 * c.aruco_crop_scale * max(bx1 - bx0, by1 - by0, plate_edge) + 4
            boxes.append((max(0, int(cx - half)), max(0, int(cy - half)), min(W, int(cx + half) + 1), min(H, int(cy + half) + 1)))
        if not boxes and mode is DetectionMode.ARUCO and c.aruco_full_frame_fallback:
            boxes.append((0, 0, W, H))
        for (bx0, by0, bx1, by1) in boxes:
            crop = img[by0:by1, bx0:bx1].astype(np.float32)
            corners = self._aruco_in(crop, bx0, by0)
            if corners is not None:
                return corners
        return None

    def _aruco_in(self, crop: np.ndarray, ox: int, oy: int) -> np.ndarray | None:
        """ArUco on one crop: small crops are upscaled, large ones downscaled (speed), and the
        corners are then refined on the full-resolution crop."""
        assert self._aruco is not None and self._plate is not None
        c = self.config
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
        elif edge > 1.5 * c.aruco_max_crop_px:
            # an integer decimation: OpenCV's area resize has a fast path for it (about 30x faster)
            n = max(2, int(round(edge / c.aruco_max_crop_px)))
            hh, ww = (crop.shape[0] // n) * n, (crop.shape[1] // n) * n
            scale = 1.0 / n
            img = cv2.resize(u8[:hh, :ww], (ww // n, hh // n), interpolation=cv2.INTER_AREA)
        else:
            img = u8
        corners, ids, _ = self._aruco.detectMarkers(img)
        if ids is None:
            return None
        for cs, i in zip(corners, ids.ravel()):
            if int(i) != self._plate.aruco_id:
                continue
            pts = cs.reshape(4, 2).astype(np.float64)
            pts = (pts + 0.5) / scale - 0.5  # back to crop pixel centres
            sides = _side_lengths(pts)
            if scale < 1.0:
                win = int(max(2, min(8, float(sides.min()) / 12)))
                p32 = pts.astype(np.float32).reshape(-1, 1, 2)
                cv2.cornerSubPix(u8, p32, (win, win), (-1, -1),
                                 (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01))
                refined = p32.reshape(4, 2).astype(np.float64)
                # a refinement that wandered off (to an inner cell's corner) keeps the coarse corner
                moved = np.hypot(*(refined - pts).T)
                pts = np.where((moved < 1.0 / scale)[:, None], refined, pts)
                sides = _side_lengths(pts)
            if c.aruco_edge_refine:
                n_cells = marker_bits(self._plate).shape[0]
                cell_px = float(sides.mean()) / n_cells
                margin_px = cell_px * n_cells * self._plate.margin_m / self._plate.size_m
                contrast = 0.2 * (hi - lo)
                pts = refine_corners_by_edges(crop, pts, cell_px, margin_px if margin_px > 0 else cell_px, contrast,
                                              max_shift_px=max(1.5, 1.5 / scale), native=None if c.native else False)
            return pts + np.array([ox, oy])
        return None

    # ---- 7. association --------------------------------------------------------------------
    def _tol(self, h: float, dist_m: float) -> float:
        c = self.config
        return max(c.match_tol_min_m, c.match_tol_px * h / self.camera.focal_px, c.match_tol_rel * dist_m)

    def _assemble_with_aruco(self, corners_px: np.ndarray, blobs: list[_Blob], is_blob: list[bool], p_s: np.ndarray,
                             valid: np.ndarray, h: float, base: dict) -> Detection:
        assert self._plate is not None
        pc, ok = project_to_plane(self.camera, corners_px, h, base["roll_rad"], base["pitch_rad"])
        if not ok.all():
            return Detection(status=DetectStatus.NOT_FOUND, reason="ArUco corners do not meet the pad plane", **base)
        # the four corners must form a square on the plane (one corner refined onto an inner cell,
        # or a false marker, does not)
        # four sides and the two diagonals / sqrt(2): all equal on a square
        d = pc[_SQUARE_PAIRS[:, 0], :2] - pc[_SQUARE_PAIRS[:, 1], :2]
        both = np.sqrt((d * d).sum(axis=1)) * _SQUARE_SCALE
        mean = float(both.mean())
        if float(np.abs(both / mean - 1.0).max()) > self.config.aruco_square_tolerance:
            return Detection(status=DetectStatus.NOT_FOUND, reason="ArUco corners are not a square on the pad plane", **base)
        if abs(mean / self._plate.size_m - 1.0) > 0.3:
            return Detection(status=DetectStatus.NOT_FOUND,
                             reason=f"ArUco marker is {mean * 100:.1f} cm, not {self._plate.size_m * 100:.0f} cm", **base)
        world_c = self._plate_corners
        psi = yaw_from_points(pc[:, :2], world_c[:, :2])
        R_inv = _R2(-psi)
        centre_s = pc[:, :2].mean(axis=0)
        centre_w = world_c[:, :2].mean(axis=0)
        img_pts = [corners_px]
        ids = [np.full(4, self._plate.marker_id)]
        kinds = [PointKind.ARUCO_CORNER] * 4
        world = [world_c]
        ps = [pc]
        used: set[int] = set()
        cands = [(j, float(p_s[j, 0]), float(p_s[j, 1])) for j in range(len(blobs)) if is_blob[j] and valid[j]]
        for m in self._blobs:
            pred = centre_s + R_inv @ (np.array([m.x_m, m.y_m]) - centre_w)
            px, py = float(pred[0]), float(pred[1])
            tol = self._tol(h, math.hypot(m.x_m - centre_w[0], m.y_m - centre_w[1]))
            best, best_d = -1, tol
            for j, x, y in cands:
                if j in used:
                    continue
                d = math.hypot(x - px, y - py)
                if d < best_d:
                    best, best_d = j, d
            if best >= 0:
                used.add(best)
                img_pts.append(np.array([[blobs[best].u, blobs[best].v]]))
                ids.append(np.array([m.marker_id]))
                kinds.append(PointKind.BLOB)
                world.append(np.array([[m.x_m, m.y_m, 0.0]]))
                ps.append(p_s[best:best + 1])
        return Detection(status=DetectStatus.OK, reason=f"ArUco + {len(used)} blob(s)", aruco_found=True,
                         image_points_px=np.vstack(img_pts), marker_ids=np.concatenate(ids), point_kinds=kinds,
                         world_points_m=np.vstack(world), points_s_m=np.vstack(ps), yaw_hint_rad=psi, **base)

    def _missing_in_view(self, centre_s: np.ndarray, R_inv: np.ndarray, V: np.ndarray, assign: list[int], h: float,
                         base: dict) -> int:
        """How many unassigned outer markers this hypothesis puts well inside the image."""
        miss = [m for m in range(len(V)) if assign[m] < 0
                and (self._active is None or self._blobs[m].marker_id in self._active)]
        if not miss:
            return 0
        pred = np.array([centre_s + R_inv @ V[m] for m in miss])
        C_sc = C_s_b(base["roll_rad"], base["pitch_rad"]) @ self.camera.C_b_c
        r_s = C_s_b(base["roll_rad"], base["pitch_rad"]) @ self.camera.r_b_c_m
        p_s = np.column_stack([pred, np.full(len(pred), h)])
        p_c = (p_s - r_s) @ C_sc  # C_c_s (p - r)
        if np.any(p_c[:, 2] <= 0):
            return 0
        uv = self.camera.project_c(p_c)
        return int(np.count_nonzero(self.camera.in_image(uv, margin_px=self.config.roi_margin_px / 2)))

    def _associate(self, blobs: list[_Blob], is_plate: list[bool], is_blob: list[bool], cand_px: np.ndarray,
                   p_s: np.ndarray, valid: np.ndarray, h: float, base: dict) -> Detection:
        c = self.config
        if self._plate is None or len(self._blobs) == 0:
            return Detection(status=DetectStatus.NOT_FOUND, reason="pad has no plate + blob pattern to associate", **base)
        if len(blobs) < 1 + c.min_outer_blobs:
            return Detection(status=DetectStatus.NOT_FOUND, reason=f"{len(blobs)} candidate(s): too few for the pattern", **base)
        cw = self._plate_world[:2]
        V = self._outer_xy - cw            # pad-frame vectors centre -> outer blob
        D = np.hypot(V[:, 0], V[:, 1])
        ang_v = np.arctan2(V[:, 1], V[:, 0])
        K = len(V)
        xy = p_s[:, :2]
        centres = [i for i in range(len(blobs)) if is_plate[i] and valid[i]]
        outers = [j for j in range(len(blobs)) if is_blob[j] and valid[j]]
        hyps: dict[tuple, tuple[int, float, float, int, tuple[int, ...]]] = {}
        for i in centres:
            for j in outers:
                if j == i:
                    continue
                dv = xy[j] - xy[i]
                r = float(np.hypot(*dv))
                for k in range(K):
                    if abs(r - D[k]) > self._tol(h, D[k]):
                        continue
                    psi = float(ang_v[k] - math.atan2(dv[1], dv[0]))
                    R_inv = _R2(-psi)
                    assign = [-1] * K
                    assign[k] = j
                    sq = (r - D[k]) ** 2
                    for m in range(K):
                        if m == k:
                            continue
                        pred = xy[i] + R_inv @ V[m]
                        tol = self._tol(h, D[m])
                        best, best_d = -1, tol
                        for q in outers:
                            if q == i or q in assign:
                                continue
                            d = float(np.hypot(*(xy[q] - pred)))
                            if d < best_d:
                                best, best_d = q, d
                        if best >= 0:
                            assign[m] = best
                            sq += best_d ** 2
                    n_in = sum(1 for a in assign if a >= 0)
                    if n_in < K and self._missing_in_view(xy[i], R_inv, V, assign, h, base) > 0 and n_in < c.min_outer_if_visible:
                        continue  # a marker that must be in view is not there: not the pad
                    key = (i, tuple(assign))
                    if n_in >= c.min_outer_blobs and key not in hyps:
                        # refine the residual with a proper 2-D fit over all inliers
                        idx = [i] + [a for a in assign if a >= 0]
                        wpts = np.vstack([cw] + [self._outer_xy[m] for m in range(K) if assign[m] >= 0])
                        spts = xy[idx]
                        psi_f = yaw_from_points(spts, wpts)
                        Rf = _R2(psi_f)
                        pred_w = (spts - spts.mean(0)) @ Rf.T + wpts.mean(0)
                        rms = float(np.sqrt(np.mean(np.sum((pred_w - wpts) ** 2, axis=1))))
                        hyps[key] = (n_in, rms, psi_f, i, tuple(assign))
        if not hyps:
            return Detection(status=DetectStatus.NOT_FOUND,
                             reason=f"no pad geometry among {len(blobs)} candidate(s) ({len(centres)} plate-sized)", **base)
        ranked = sorted(hyps.values(), key=lambda t: (-t[0], t[1]))
        best = ranked[0]
        tol_ref = self._tol(h, float(D.mean()))
        for other in ranked[1:]:
            if other[0] < best[0]:
                break
            same_points = other[3] == best[3] and set(other[4]) == set(best[4])
            if not same_points and other[1] - best[1] < c.ambiguity_margin * tol_ref:
                return Detection(status=DetectStatus.AMBIGUOUS,
                                 reason=f"ambiguous: two assignments fit with {best[0]} outer blobs "
                                        f"(rms {best[1] * 100:.1f} vs {other[1] * 100:.1f} cm)", **base)
        n_in, rms, psi, i, assign = best
        order = [i] + [a for a in assign if a >= 0]
        ids = [self._plate.marker_id] + [self._blobs[m].marker_id for m in range(K) if assign[m] >= 0]
        kinds = [PointKind.PLATE_CENTROID] + [PointKind.BLOB] * n_in
        world = np.vstack([self._plate_world] + [np.array([self._blobs[m].x_m, self._blobs[m].y_m, 0.0])
                                                  for m in range(K) if assign[m] >= 0])
        return Detection(status=DetectStatus.OK, reason=f"plate + {n_in} blob(s), rms {rms * 100:.1f} cm",
                         image_points_px=cand_px[order], marker_ids=np.array(ids), point_kinds=kinds,
                         world_points_m=world, points_s_m=p_s[order], yaw_hint_rad=psi, **base)
