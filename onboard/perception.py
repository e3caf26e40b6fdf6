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
every unambiguous PnP fix below 15 m (not one height band) and removed from the attitude handed
to the detector and the estimators (:mod:`onboard.estimate.attitude_bias`, on by default):
``perception.bias_rad`` is the applied estimate, ``perception.bias_sigma_rad`` its standard
error, ``perception.attitude_bias.report()`` both in degrees. It is kept across
:meth:`Perception.reset`, so for the whole flight.

Repeated frames: a thermal camera freezes its output during flat-field correction (FFC, about
0.5 s on a Boson) and a stalled driver may hand out the last frame again. A frame identical to
the previous one gives no measurement (reason "repeated frame ...") and ``repeated=True``, so the
EKF does not count the same exposure twice. (A perfectly noise-free synthetic camera at rest
would also be flagged; a real sensor always has temporal noise.) The comparison uses every 7th
pixel of every 7th row, so it costs far less than a frame copy.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from onboard.camera.model import CameraModel
from onboard.detect.detector import Detection, DetectionMode, DetectorConfig, DetectStatus, PadDetector
from onboard.estimate.attitude_bias import AttitudeBiasConfig, AttitudeBiasLearner
from onboard.estimate.covariance import EstimatorNoise
from onboard.estimate.imu_aided import estimate_imu_aided
from onboard.estimate.measurement import EstimateMethod, PoseMeasurement
from onboard.estimate.pnp import estimate_pnp
from protocol.messages import PadInfo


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
        self.attitude_bias = AttitudeBiasLearner(self.bias_config)

    @property
    def bias_rad(self) -> np.ndarray:
        """Learned (roll, pitch) error of the attitude input, subtracted from it (zero until known)."""
        return self.attitude_bias.bias_rad

    @property
    def bias_sigma_rad(self) -> np.ndarray:
        return self.attitude_bias.sigma_rad

    @property
    def bias_updates(self) -> int:
        """PnP fixes that went into the attitude-bias estimate."""
        return self.attitude_bias.samples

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
        bias = self.attitude_bias
        use_bias = self.bias_config.enabled and _isnum(roll_rad) and _isnum(pitch_rad)
        roll_c = float(roll_rad) - bias.bias_rad[0] if use_bias else roll_rad
        pitch_c = float(pitch_rad) - bias.bias_rad[1] if use_bias else pitch_rad
        det = self.detector.detect(frame, height_m, roll_c, pitch_c, t_exposure_s)
        t1 = time.perf_counter()
        meas: PoseMeasurement | None = None
        pnp: PoseMeasurement | None = None
        reason = ""
        if det.ok:
            learn = use_bias and bias.wants(det.height_m, det.n_points, idx)
            if self.method is EstimateMethod.PNP or learn:
                pnp = estimate_pnp(det, self.camera, self.noise, idx, t_exposure_s)
            if self.method is EstimateMethod.PNP:
                meas = pnp
            else:
                meas = estimate_imu_aided(det, self.camera, self.noise, idx, t_exposure_s)
            if meas is None:
                reason = f"{self.method.value} estimator: no solution from {det.n_points} point(s)"
            if learn and pnp is not None:
                bias.offer(pnp, float(roll_rad), float(pitch_rad), det.height_m)
        else:
            reason = det.reason
        t2 = time.perf_counter()
        timings = {f"detect.{k}": v for k, v in det.timings_s.items()}
        timings.update({"detect": t1 - t0, "estimate": t2 - t1, "total": t2 - t0})
        return PerceptionResult(meas, det, timings, reason, False, idx)


def _isnum(v: object) -> bool:
    try:
        float(v)  # type: ignore[arg-type]
        return True
    except (TypeError, ValueError):
        return False


__all__ = ["AttitudeBiasConfig", "DetectionMode", "EstimateMethod", "Perception", "PerceptionResult", "frames_identical"]
