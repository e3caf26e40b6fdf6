"""The onboard perception pipeline: frame -> detection -> pose measurement for the EKF.

    perception = Perception(camera, pad_info, method=EstimateMethod.IMU)
    result = perception.process(frame, t_exposure_s, height_m, roll_rad, pitch_rad)
    result.measurement   # PoseMeasurement (position of the body origin in P, yaw, 4x4 cov) or None
    result.detection     # the Detection (mode, points, reason, stage timings)
    result.reason        # why there is no measurement, or "" when there is one
    result.timings_s     # {"detect": s, "estimate": s, "total": s} + the detector's stages

``height_m`` is the radar altimeter reading: the height of the body origin above the pad plane.
``roll_rad``/``pitch_rad`` come from the autopilot's attitude at the exposure time. Their
constant error (accelerometer offsets, camera mounting, a pad that is not level) is learned from
PnP between 1.2 and 4.5 m and then removed (:class:`AttitudeBiasConfig`, on by default):
``perception.bias_rad`` is the current estimate.

Repeated frames: a thermal camera freezes its output during flat-field correction (FFC, about
0.5 s on a Boson) and a stalled driver may hand out the last frame again. A frame identical to
the previous one gives no measurement (reason "repeated frame ...") and ``repeated=True``, so the
EKF does not count the same exposure twice. (A perfectly noise-free synthetic camera at rest
would also be flagged; a real sensor always has temporal noise.) The comparison uses every 7th
pixel of every 7th row, so it costs far less than a frame copy.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from onboard.camera.model import CameraModel
from onboard.detect.detector import Detection, DetectionMode, DetectorConfig, DetectStatus, PadDetector
from onboard.estimate.covariance import EstimatorNoise
from onboard.estimate.imu_aided import estimate_imu_aided
from onboard.estimate.measurement import EstimateMethod, PoseMeasurement
from onboard.estimate.pnp import estimate_pnp
from protocol.messages import PadInfo


@dataclass(frozen=True, kw_only=True)
class AttitudeBiasConfig:
    """Learning the roll/pitch error of the autopilot's attitude (accelerometer offsets, camera
    mounting, a pad that is not level) from PnP close to the pad, where PnP is accurate.

    Between ``min_height_m`` and ``max_height_m``, when PnP has at least ``min_points`` points, no
    planar ambiguity and a small reprojection error, the difference between PnP's and the
    autopilot's roll/pitch updates a running estimate (gain ``gain``, innovations beyond
    ``gate_rad`` ignored). After ``min_updates`` updates the estimate is subtracted from the
    attitude handed to the detector and the IMU-aided estimator: the error that makes the IMU
    method's position error grow with height (paper section 5.2) is removed on the way up."""

    enabled: bool = True
    min_height_m: float = 1.2
    max_height_m: float = 4.5
    min_points: int = 7
    """The whole default pad: 4 ArUco corners and 3 blobs (with fewer, PnP's tilt is poorly held)."""
    max_reproj_px: float = 0.6
    min_separation_px: float = 0.3
    max_sigma_rad: float = math.radians(1.2)
    """PnP's own roll/pitch sigma (from ``EstimatorNoise.sigma_px`` and geometry) must be below this."""
    """The second planar PnP solution must reproject at least this badly (and 10x the best)."""
    gain: float = 0.05
    gate_rad: float = 0.01
    max_bias_rad: float = 0.035
    min_updates: int = 10
    every_n_frames: int = 5
    """Once the first estimate stands, PnP runs for it on every n-th frame only (it costs ~0.3 ms)."""


@dataclass
class PerceptionResult:
    measurement: PoseMeasurement | None
    detection: Detection
    timings_s: dict[str, float] = field(default_factory=dict)
    reason: str = ""
    repeated: bool = False
    frame_index: int = -1


def frame_signature(frame: np.ndarray) -> np.ndarray:
    """A strided sample of about 1/49 of the pixels (6,700 of a 640 x 512 frame): with temporal
    noise, two exposures never share it."""
    return np.ascontiguousarray(frame[1::7, 1::7])


def frames_identical(a: np.ndarray | None, b: np.ndarray) -> bool:
    """Same signature (see :func:`frame_signature`); ``a`` is a previous signature. Two real
    exposures differ within the first rows, so the whole signature is compared only when those agree."""
    if a is None or not isinstance(b, np.ndarray) or b.ndim != 2 or a.dtype != b.dtype:
        return False
    sb = b[1::7, 1::7]
    if a.shape != sb.shape or not np.array_equal(a[:4], sb[:4]):
        return False
    return bool(np.array_equal(a, sb))


class Perception:
    """Detector + estimator with frozen-frame detection; one instance per camera stream."""

    def __init__(self, camera: CameraModel, pad_info: PadInfo, method: EstimateMethod = EstimateMethod.IMU, *,
                 detector_config: DetectorConfig | None = None, noise: EstimatorNoise | None = None,
                 attitude_bias: AttitudeBiasConfig | None = None) -> None:
        self.camera = camera
        self.pad_info = pad_info
        self.method = method
        self.noise = noise or EstimatorNoise()
        self.detector = PadDetector(camera, pad_info, detector_config)
        self._last: np.ndarray | None = None
        self._frames = 0
        self.repeated_count = 0
        self.bias_config = attitude_bias or AttitudeBiasConfig()
        self.bias_rad = np.zeros(2)
        """Learned (roll, pitch) error of the attitude input, subtracted once ``bias_updates`` is enough."""
        self.bias_updates = 0
        self._bias_samples: list[np.ndarray] = []

    def set_active_markers(self, marker_ids: set[int] | None) -> None:
        """Tell the detector which markers the pad drives now (PadStatus: enabled and at contrast)."""
        self.detector.set_active_markers(marker_ids)

    def reset(self) -> None:
        """Forget the lock and the last frame (the learned attitude bias is kept)."""
        self.detector.reset()
        self._last = None

    def process(self, frame: np.ndarray, t_exposure_s: float, height_m: float, roll_rad: float, pitch_rad: float,
                frame_index: int = -1) -> PerceptionResult:
        t0 = time.perf_counter()
        idx = self._frames if frame_index < 0 else frame_index
        self._frames += 1
        if isinstance(frame, np.ndarray) and frames_identical(self._last, frame):
            self.repeated_count += 1
            det = Detection(t_s=t_exposure_s, mode=self.detector.mode, status=DetectStatus.BAD_INPUT,
                            reason="repeated frame (camera frozen, e.g. flat-field correction)",
                            height_m=float(height_m) if _isnum(height_m) else float("nan"),
                            roll_rad=float(roll_rad) if _isnum(roll_rad) else float("nan"),
                            pitch_rad=float(pitch_rad) if _isnum(pitch_rad) else float("nan"))
            return PerceptionResult(None, det, {"total": time.perf_counter() - t0}, det.reason, True, idx)
        self._last = frame_signature(frame) if isinstance(frame, np.ndarray) and frame.ndim == 2 else None
        bc = self.bias_config
        use_bias = bc.enabled and self.bias_updates >= bc.min_updates and _isnum(roll_rad) and _isnum(pitch_rad)
        roll_c = float(roll_rad) - self.bias_rad[0] if use_bias else roll_rad
        pitch_c = float(pitch_rad) - self.bias_rad[1] if use_bias else pitch_rad
        det = self.detector.detect(frame, height_m, roll_c, pitch_c, t_exposure_s)
        t1 = time.perf_counter()
        meas: PoseMeasurement | None = None
        pnp: PoseMeasurement | None = None
        reason = ""
        if det.ok:
            learn = (bc.enabled and bc.min_height_m <= det.height_m <= bc.max_height_m and det.n_points >= bc.min_points
                     and (self.bias_updates < bc.min_updates or idx % bc.every_n_frames == 0))
            if self.method is EstimateMethod.PNP or learn:
                pnp = estimate_pnp(det, self.camera, self.noise, idx, t_exposure_s)
            if self.method is EstimateMethod.PNP:
                meas = pnp
            else:
                meas = estimate_imu_aided(det, self.camera, self.noise, idx, t_exposure_s)
            if meas is None:
                reason = f"{self.method.value} estimator: no solution from {det.n_points} point(s)"
            if learn and pnp is not None:
                self._learn_bias(pnp, float(roll_rad), float(pitch_rad))
        else:
            reason = det.reason
        t2 = time.perf_counter()
        timings = {f"detect.{k}": v for k, v in det.timings_s.items()}
        timings.update({"detect": t1 - t0, "estimate": t2 - t1, "total": t2 - t0})
        return PerceptionResult(meas, det, timings, reason, False, idx)

    def _learn_bias(self, pnp: PoseMeasurement, roll_rad: float, pitch_rad: float) -> None:
        bc = self.bias_config
        if pnp.roll_rad is None or pnp.pitch_rad is None:
            return
        rms = pnp.extra.get("reproj_px", 1e9)
        if rms > bc.max_reproj_px or pnp.extra.get("second_reproj_px", 0.0) < max(10.0 * rms, bc.min_separation_px):
            return  # the other planar solution is not clearly worse: PnP's attitude is not trustworthy
        if max(pnp.extra.get("sigma_roll_rad", 1.0), pnp.extra.get("sigma_pitch_rad", 1.0)) > bc.max_sigma_rad:
            return  # too few or too close points: PnP's tilt is not known well enough
        d = np.array([roll_rad - pnp.roll_rad, pitch_rad - pnp.pitch_rad])  # error of the autopilot's attitude
        if np.any(np.abs(d) > bc.max_bias_rad):
            return
        if self.bias_updates < bc.min_updates:
            # start from the median of the first samples (one bad PnP must not set the bias)
            self._bias_samples.append(d)
            self.bias_updates += 1
            self.bias_rad = np.median(np.array(self._bias_samples), axis=0)
            return
        if np.any(np.abs(d - self.bias_rad) > bc.gate_rad):
            return
        self.bias_rad = self.bias_rad + bc.gain * (d - self.bias_rad)
        self.bias_updates += 1


def _isnum(v: object) -> bool:
    try:
        float(v)  # type: ignore[arg-type]
        return True
    except (TypeError, ValueError):
        return False


__all__ = ["AttitudeBiasConfig", "DetectionMode", "EstimateMethod", "Perception", "PerceptionResult", "frames_identical"]
