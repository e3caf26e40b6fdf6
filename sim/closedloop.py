"""Lockstep closed loop on one simulated clock: vehicle, sensors, perception, EKF, guidance.

Everything advances by ``dt_s`` (default 10 ms) on the simulated clock ``t_s``; nothing sleeps
and nothing reads the wall clock except the optional timing figures. One step at time t::

    1. truth  = vehicle.step(dt, last guidance setpoint)          sim.vehicle.Multicopter
    2. attitude (autopilot roll/pitch, biased), IMU -> ekf.predict_imu
    3. radar (20 Hz, dropouts)                      -> ekf.update_radar
    4. camera due (10 Hz): exposure at t -> VisionSource -> PoseMeasurement | None, queued to
       arrive at t + camera_latency_s (with injected faults: dropout, frozen frame, outliers)
    5. arrived fixes                                -> ekf.update_vision
    6. guidance due (20 Hz): guidance.step(t, ekf.output(t), radar height, pad_ready, session_ok,
       autopilot yaw) -> velocity setpoint in the local frame for the next steps

Vision sources behind one interface (``process(t_exposure_s, truth, attitude, height_m,
frozen) -> VisionResult``):

- :class:`RenderedVision`: the real path, ``sim.render.ThermalRenderer`` draws the frame from the
  true pose and the marker temperatures, ``onboard.perception.Perception`` detects and estimates
  (a frozen camera hands the same frame again; Perception flags repeated frames);
- :class:`GeometricVisionSource`: truth + noise (``sim.vehicle.vision``), for fast tests (a frozen
  camera re-sends the same fix, which the EKF rejects as stale).

Deterministic for a seed: every generator is derived from it with ``numpy.random.SeedSequence``.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from onboard.estimate.ekf import Ekf, EkfConfig, EkfOutput
from onboard.estimate.ekf_math import wrap_pi
from onboard.estimate.measurement import EstimateMethod, PoseMeasurement
from onboard.guidance import Guidance, GuidanceConfig, GuidanceOutput, GuidancePhase, camera_over_plate_yaw_rad
from protocol.messages import PadInfo, default_pad_info
from sim.vehicle import (
    AttitudeConfig,
    AttitudeSample,
    AutopilotAttitude,
    Imu,
    ImuConfig,
    Multicopter,
    MulticopterParams,
    RadarAltimeter,
    RadarConfig,
    VehicleTruth,
)
from sim.vehicle.vision import GeometricVision, GeometricVisionConfig


class VisionKind(enum.Enum):
    RENDERED = "rendered"
    GEOMETRIC = "geometric"


@dataclass(frozen=True, kw_only=True)
class SimConfig:
    dt_s: float = 0.01
    camera_rate_hz: float = 10.0
    camera_latency_s: float = 0.08
    guidance_rate_hz: float = 20.0
    vehicle: MulticopterParams = field(default_factory=MulticopterParams)
    imu: ImuConfig = field(default_factory=ImuConfig)
    radar: RadarConfig = field(default_factory=RadarConfig)
    attitude: AttitudeConfig = field(default_factory=AttitudeConfig)
    ekf: EkfConfig = field(default_factory=EkfConfig)
    guidance: GuidanceConfig = field(default_factory=GuidanceConfig)
    landing_yaw_camera_over_plate: bool = True
    """With the guidance's ``landing_yaw_pad_rad`` unset and a camera model: land with the yaw that
    keeps the plate in view (onboard.guidance.landing_yaw); False keeps the yaw the landing began with."""
    vision: VisionKind = VisionKind.RENDERED
    geometric: GeometricVisionConfig = field(default_factory=GeometricVisionConfig)
    estimate_method: EstimateMethod = EstimateMethod.IMU
    background_temp_c: float = 10.0
    marker_contrast_k: float | None = None
    """Face minus background; None: the pad's ``contrast_target_k``."""

    def __post_init__(self) -> None:
        for name in ("dt_s", "camera_rate_hz", "guidance_rate_hz"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SimConfig.{name} must be > 0, got {getattr(self, name)!r}")
        if self.camera_latency_s < 0:
            raise ValueError(f"SimConfig.camera_latency_s must be >= 0, got {self.camera_latency_s}")
        if self.guidance_rate_hz < 10.0:
            raise ValueError(f"SimConfig.guidance_rate_hz must be >= 10 Hz, got {self.guidance_rate_hz}")

    def replace(self, **changes: Any) -> SimConfig:
        return dataclasses.replace(self, **changes)


@dataclass
class Faults:
    """Fault switches a scenario flips while the loop runs."""

    vision_dropout: bool = False
    camera_frozen: bool = False
    outlier_probability: float = 0.0
    outlier_offset_m: tuple[float, float] = (0.5, 3.0)
    radar_dropout: bool = False


@dataclass(frozen=True, kw_only=True)
class VisionResult:
    measurement: PoseMeasurement | None
    reason: str
    wall_s: float = 0.0


class VisionSource(Protocol):
    def process(self, t_exposure_s: float, truth: VehicleTruth, attitude: AttitudeSample,
                height_m: float | None, frozen: bool) -> VisionResult: ...


class GeometricVisionSource:
    def __init__(self, config: GeometricVisionConfig, rng: np.random.Generator) -> None:
        self._vision = GeometricVision(config, rng)
        self._last: PoseMeasurement | None = None

    def process(self, t_exposure_s: float, truth: VehicleTruth, attitude: AttitudeSample,
                height_m: float | None, frozen: bool) -> VisionResult:
        if frozen and self._last is not None:
            return VisionResult(measurement=self._last, reason="frozen camera: the same fix again")
        m = self._vision.measure(t_exposure_s, truth, attitude)
        self._last = m
        return VisionResult(measurement=m, reason="ok" if m is not None else "pad not in view")


class RenderedVision:
    """Renderer + the onboard perception pipeline (imported lazily: they pull in OpenCV)."""

    def __init__(self, camera: Any, pad_info: PadInfo, method: EstimateMethod, seed: int,
                 marker_temps: Callable[[float], tuple[dict[int, float], float]],
                 shadow_method: EstimateMethod | None = None) -> None:
        from onboard.perception import Perception
        from sim.render import ThermalRenderer, VehiclePose

        self._pose_cls = VehiclePose
        self._renderer = ThermalRenderer(camera, pad_info, seed=seed)
        self._perception = Perception(camera, pad_info, method=method)
        self.shadow = Perception(camera, pad_info, method=shadow_method) if shadow_method is not None else None
        """A second estimator on the same frames, logged only (e.g. PnP beside the IMU method)."""
        self.last_shadow: PoseMeasurement | None = None
        self.repeated_frames = 0
        self._temps = marker_temps
        self._last_frame: np.ndarray | None = None
        self.render_wall_s = 0.0
        self.perception_wall_s = 0.0
        self.frames = 0

    def process(self, t_exposure_s: float, truth: VehicleTruth, attitude: AttitudeSample,
                height_m: float | None, frozen: bool) -> VisionResult:
        w0 = time.perf_counter()
        if frozen and self._last_frame is not None:
            frame = self._last_frame
        else:
            faces, bg = self._temps(t_exposure_s)
            pose = self._pose_cls(x_m=float(truth.position_m[0]), y_m=float(truth.position_m[1]),
                                  z_m=float(truth.position_m[2]), roll_rad=truth.roll_rad,
                                  pitch_rad=truth.pitch_rad, yaw_rad=truth.yaw_rad)
            frame = self._renderer.render(pose, faces, bg)
            self._last_frame = frame
        w1 = time.perf_counter()
        self.frames += 1
        h = height_m if height_m is not None else max(truth.height_m, 0.0)
        res = self._perception.process(frame, t_exposure_s, h, attitude.roll_rad, attitude.pitch_rad)
        w2 = time.perf_counter()
        if res.repeated:
            self.repeated_frames += 1
        if self.shadow is not None:
            self.last_shadow = self.shadow.process(frame, t_exposure_s, h, attitude.roll_rad,
                                                   attitude.pitch_rad).measurement
        self.render_wall_s += w1 - w0
        self.perception_wall_s += w2 - w1
        reason = "ok" if res.measurement is not None else _short_reason(res.reason or "no fix")
        return VisionResult(measurement=res.measurement, reason=reason, wall_s=w2 - w0)


@dataclass
class Trace:
    """Per-step log (arrays after :meth:`freeze`)."""

    t_s: list[float] = field(default_factory=list)
    truth_p: list[np.ndarray] = field(default_factory=list)
    truth_v: list[np.ndarray] = field(default_factory=list)
    truth_yaw: list[float] = field(default_factory=list)
    est_p: list[np.ndarray] = field(default_factory=list)
    est_v: list[np.ndarray] = field(default_factory=list)
    est_yaw: list[float] = field(default_factory=list)
    est_std: list[np.ndarray] = field(default_factory=list)
    healthy: list[bool] = field(default_factory=list)
    blind_s: list[float] = field(default_factory=list)
    phase: list[str] = field(default_factory=list)
    pad_ready: list[bool] = field(default_factory=list)
    sp_pad: list[np.ndarray] = field(default_factory=list)
    """The velocity setpoint in the pad frame (what the guidance asked for)."""
    # vision fixes: exposure time, fix, truth at exposure
    meas_t_s: list[float] = field(default_factory=list)
    meas_p: list[np.ndarray] = field(default_factory=list)
    meas_yaw: list[float] = field(default_factory=list)
    meas_truth_p: list[np.ndarray] = field(default_factory=list)
    meas_truth_yaw: list[float] = field(default_factory=list)
    meas_outlier: list[bool] = field(default_factory=list)
    # the shadow estimator (RenderedVision.shadow), same frames
    shadow_t_s: list[float] = field(default_factory=list)
    shadow_p: list[np.ndarray] = field(default_factory=list)
    shadow_yaw: list[float] = field(default_factory=list)
    shadow_truth_p: list[np.ndarray] = field(default_factory=list)
    shadow_truth_yaw: list[float] = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in dataclasses.asdict(self).items()}


@dataclass(frozen=True, kw_only=True)
class RunResult:
    final_phase: GuidancePhase
    reason: str
    failsafe_reason: str | None
    landed: bool
    false_land_detection: bool
    """The guidance declared a landing while the vehicle was still in the air."""
    touchdown_xy_m: tuple[float, float] | None
    touchdown_error_m: float | None
    touchdown_speed_mps: float | None
    on_pad: bool | None
    sim_duration_s: float
    wall_s: float
    transitions: list[dict[str, Any]]
    counters: dict[str, int]
    vision_frames: int
    max_wind_mps: float
    """Largest wind speed met (mean + gust, at the vehicle's height)."""
    render_wall_s: float
    perception_wall_s: float

    def to_dict(self) -> dict[str, Any]:
        d = dataclasses.asdict(self)
        d["final_phase"] = self.final_phase.value
        return d


def constant_marker_temps(pad_info: PadInfo, background_temp_c: float, contrast_k: float | None = None
                          ) -> Callable[[float], tuple[dict[int, float], float]]:
    """Every enabled marker at background +/- contrast (by its polarity), constant in time."""
    from protocol.messages import Polarity

    k = pad_info.contrast_target_k if contrast_k is None else contrast_k
    faces = {m.marker_id: background_temp_c + (k if m.polarity is Polarity.HOT else -k) for m in pad_info.markers}
    return lambda _t: (faces, background_temp_c)


class FirstOrderPadModel:
    """A pad whose marker faces follow a first-order response to the heating (time constant
    ``tau_s``): warm-up towards background +/- contrast when heating, back to the background when
    not. ``ready`` when every marker holds ``ready_fraction`` of the contrast. Its ``temps`` is a
    ``marker_temps`` callable for :class:`ClosedLoop`; a fault scenario flips ``set_heating``.
    (For the firmware's own plant, run ``tland pad --sim``; this is the lockstep stand-in.)
    """

    def __init__(self, pad_info: PadInfo, background_temp_c: float = 10.0, contrast_k: float | None = None,
                 tau_s: float = 20.0, ready_fraction: float = 0.8, heating: bool = True,
                 initial_fraction: float = 1.0) -> None:
        from protocol.messages import Polarity

        self._sign = {m.marker_id: (1.0 if m.polarity is Polarity.HOT else -1.0) for m in pad_info.markers}
        self.background_temp_c = background_temp_c
        self.contrast_k = pad_info.contrast_target_k if contrast_k is None else contrast_k
        self.tau_s = tau_s
        self.ready_fraction = ready_fraction
        self._heating = heating
        self._fraction = initial_fraction
        self._t: float | None = None

    def set_heating(self, on: bool) -> None:
        self._heating = on

    def _advance(self, t_s: float) -> None:
        if self._t is not None and t_s > self._t:
            target = 1.0 if self._heating else 0.0
            self._fraction = target + (self._fraction - target) * math.exp(-(t_s - self._t) / self.tau_s)
        self._t = t_s if self._t is None else max(self._t, t_s)

    def temps(self, t_s: float) -> tuple[dict[int, float], float]:
        self._advance(t_s)
        k = self.contrast_k * self._fraction
        return {mid: self.background_temp_c + sign * k for mid, sign in self._sign.items()}, self.background_temp_c

    def ready(self, t_s: float) -> bool:
        self._advance(t_s)
        return self._heating and self._fraction >= self.ready_fraction


class ClosedLoop:
    """One simulated flight. Drive it with :meth:`run` (or :meth:`step` for custom scripts)."""

    def __init__(
        self,
        config: SimConfig | None = None,
        *,
        seed: int = 0,
        pad_info: PadInfo | None = None,
        camera: Any = None,
        start_position_m: tuple[float, float, float] = (0.0, 0.0, 0.0),
        start_yaw_rad: float = 0.0,
        marker_temps: Callable[[float], tuple[dict[int, float], float]] | None = None,
        t0_s: float = 0.0,
        shadow_method: EstimateMethod | None = None,
    ) -> None:
        self.config = c = config or SimConfig()
        self.seed = seed
        self.pad_info = pad_info or default_pad_info()
        ss = np.random.SeedSequence(seed)
        s_vehicle, s_imu, s_att, s_radar, s_vision, s_faults, s_render = ss.spawn(7)
        self.vehicle = Multicopter(c.vehicle, seed=int(s_vehicle.generate_state(1)[0]),
                                   position_m=start_position_m, yaw_rad=start_yaw_rad, t0_s=t0_s)
        self.imu = Imu(c.imu, np.random.default_rng(s_imu))
        self.attitude = AutopilotAttitude(c.attitude, np.random.default_rng(s_att))
        self.radar = RadarAltimeter(c.radar, np.random.default_rng(s_radar))
        self._fault_rng = np.random.default_rng(s_faults)
        self.marker_temps = marker_temps or constant_marker_temps(self.pad_info, c.background_temp_c, c.marker_contrast_k)
        if c.vision is VisionKind.GEOMETRIC:
            geo = dataclasses.replace(c.geometric, marker_xy_m=tuple((m.x_m, m.y_m) for m in self.pad_info.markers))
            if camera is not None:
                half = 0.5 * math.radians(min(camera.hfov_deg, camera.hfov_deg * camera.height_px / camera.width_px))
                geo = dataclasses.replace(geo, half_fov_rad=half,
                                          camera_lever_arm_m=tuple(float(v) for v in camera.r_b_c_m))
            self.vision: VisionSource = GeometricVisionSource(geo, np.random.default_rng(s_vision))
        else:
            if camera is None:
                from onboard.camera import boson640
                camera = boson640()
            self.vision = RenderedVision(camera, self.pad_info, c.estimate_method,
                                         int(s_render.generate_state(1)[0]), self.marker_temps, shadow_method)
        self.camera = camera
        self.ekf = Ekf(c.ekf, t0_s)
        g = c.guidance
        if g.landing_yaw_pad_rad is None and c.landing_yaw_camera_over_plate and camera is not None:
            g = dataclasses.replace(g, landing_yaw_pad_rad=camera_over_plate_yaw_rad(self.pad_info, camera))
        self.guidance = Guidance(g, t0_s)
        self.faults = Faults()
        self.pad_ready = True
        self.session_ok = True
        self.trace = Trace()
        self.t_s = t0_s
        self._k = 0
        self._cam_every = max(1, round(1.0 / (c.camera_rate_hz * c.dt_s)))
        self._guid_every = max(1, round(1.0 / (c.guidance_rate_hz * c.dt_s)))
        self._queue: deque[tuple[float, PoseMeasurement]] = deque()
        self._setpoint: GuidanceOutput | None = None
        self.radar_height_m: float | None = None
        self._radar_t_s = -math.inf
        self.last_attitude: AttitudeSample | None = None
        self.truth: VehicleTruth = self.vehicle.truth()
        self.last_output: EkfOutput = self.ekf.output(t0_s)
        self.vision_reasons: dict[str, int] = {}
        self.setpoint_override: Callable[[ClosedLoop, EkfOutput, AttitudeSample], GuidanceOutput] | None = None
        """When set, called at the guidance rate instead of the guidance (scripted flights)."""
        self._wall_s = 0.0
        self._max_wind_mps = 0.0

    # -- one step -----------------------------------------------------------------------------
    def step(self) -> None:
        c = self.config
        w0 = time.perf_counter()
        sp = self._setpoint
        if sp is None:
            truth = self.vehicle.step(c.dt_s, (0.0, 0.0, 0.0), motors_off=self.truth.on_ground)
        else:
            truth = self.vehicle.step(c.dt_s, sp.velocity_sp_local_ned_mps, yaw_sp_rad=sp.yaw_sp_rad,
                                      yaw_rate_sp_rps=sp.yaw_rate_sp_rps,
                                      motors_off=sp.disarm and self.truth.on_ground)
        self._k += 1
        t = self.t_s = truth.t_s
        self.truth = truth
        att = self.attitude.sample(t, truth)
        self.last_attitude = att
        imu = self.imu.sample(t, truth)
        if imu is not None:
            self.ekf.predict_imu(t, imu.accel_b_mps2, imu.gyro_b_rps, att.roll_rad, att.pitch_rad)
        self.radar.forced_dropout = self.faults.radar_dropout
        r = self.radar.sample(t, truth, att.roll_rad, att.pitch_rad)
        if r is not None:
            self.radar_height_m, self._radar_t_s = r.height_m, t
            self.ekf.update_radar(t, r.height_m)
        elif t - self._radar_t_s > 0.5:
            self.radar_height_m = None
        if self._k % self._cam_every == 0:
            self._camera_frame(t, truth, att)
        while self._queue and self._queue[0][0] <= t + 1e-9:
            self.ekf.update_vision(self._queue.popleft()[1])
        if self._k % self._guid_every == 0 or self._setpoint is None:
            est = self.ekf.output(t)
            self.last_output = est
            if self.setpoint_override is not None:
                self._setpoint = self.setpoint_override(self, est, att)
            else:
                self._setpoint = self.guidance.step(t, est, self.radar_height_m, self.pad_ready, self.session_ok,
                                                    att.yaw_local_rad)
        self._record(truth)
        self._wall_s += time.perf_counter() - w0

    def _camera_frame(self, t: float, truth: VehicleTruth, att: AttitudeSample) -> None:
        f = self.faults
        if f.vision_dropout:
            self.vision_reasons["dropout (injected)"] = self.vision_reasons.get("dropout (injected)", 0) + 1
            return
        res = self.vision.process(t, truth, att, self.radar_height_m, f.camera_frozen)
        self.vision_reasons[res.reason] = self.vision_reasons.get(res.reason, 0) + 1
        sh = getattr(self.vision, "last_shadow", None)
        if sh is not None:
            tr = self.trace
            tr.shadow_t_s.append(sh.t_exposure_s)
            tr.shadow_p.append(np.array(sh.position_m, dtype=float))
            tr.shadow_yaw.append(float(sh.yaw_rad))
            tr.shadow_truth_p.append(truth.position_m)
            tr.shadow_truth_yaw.append(truth.yaw_rad)
            self.vision.last_shadow = None  # type: ignore[attr-defined]
        m = res.measurement
        if m is None:
            return
        outlier = False
        if f.outlier_probability > 0.0 and self._fault_rng.random() < f.outlier_probability:
            lo, hi = f.outlier_offset_m
            ang = self._fault_rng.uniform(0.0, 2.0 * math.pi)
            d = self._fault_rng.uniform(lo, hi)
            pos = np.array(m.position_m, dtype=float) + np.array([d * math.cos(ang), d * math.sin(ang), 0.0])
            m = dataclasses.replace(m, position_m=pos, yaw_rad=wrap_pi(m.yaw_rad + self._fault_rng.uniform(-0.5, 0.5)))
            outlier = True
        tr = self.trace
        tr.meas_t_s.append(m.t_exposure_s)
        tr.meas_p.append(np.array(m.position_m, dtype=float))
        tr.meas_yaw.append(float(m.yaw_rad))
        tr.meas_truth_p.append(truth.position_m)
        tr.meas_truth_yaw.append(truth.yaw_rad)
        tr.meas_outlier.append(outlier)
        self._queue.append((t + self.config.camera_latency_s, m))

    def _record(self, truth: VehicleTruth) -> None:
        self._max_wind_mps = max(self._max_wind_mps, float(np.linalg.norm(truth.wind_mps)))
        o = self.ekf.output(self.t_s)
        tr = self.trace
        tr.t_s.append(self.t_s)
        tr.truth_p.append(truth.position_m)
        tr.truth_v.append(truth.velocity_mps)
        tr.truth_yaw.append(truth.yaw_rad)
        tr.est_p.append(o.position_m)
        tr.est_v.append(o.velocity_mps)
        tr.est_yaw.append(o.yaw_rad)
        tr.est_std.append(np.sqrt(np.maximum(np.diag(o.cov)[[0, 1, 2, 6]], 0.0)))
        tr.healthy.append(o.healthy)
        tr.blind_s.append(min(o.blind_s, 1e6))
        tr.phase.append(self.guidance.phase.value)
        tr.pad_ready.append(self.pad_ready)
        tr.sp_pad.append(self._setpoint.velocity_sp_pad_mps if self._setpoint is not None else np.zeros(3))

    # -- running ------------------------------------------------------------------------------
    def run(self, max_duration_s: float, *, until: Callable[[ClosedLoop], bool] | None = None,
            on_step: Callable[[ClosedLoop], None] | None = None) -> RunResult:
        """Step until ``until(loop)`` is true, the guidance lands or fails safe, or the time is up."""
        t_end = self.t_s + max_duration_s
        terminal = {GuidancePhase.LANDED, GuidancePhase.FAILSAFE}
        while self.t_s < t_end - 1e-9:
            if on_step is not None:
                on_step(self)
            self.step()
            if until is not None and until(self):
                break
            if until is None and self.guidance.phase in terminal:
                # let a landing settle (land detection already waited), a failsafe stop here
                break
        return self.result()

    def result(self) -> RunResult:
        v = self.vehicle
        td = v.touchdown_position_m
        # landed means the guidance detected it AND the vehicle really stands on the ground
        false_land = self.guidance.phase is GuidancePhase.LANDED and not self.truth.on_ground
        landed = self.guidance.phase is GuidancePhase.LANDED and not false_land
        rv = self.vision if isinstance(self.vision, RenderedVision) else None
        return RunResult(
            final_phase=self.guidance.phase,
            reason=self.guidance.reason,
            failsafe_reason=self.guidance.failsafe_reason,
            landed=landed,
            false_land_detection=false_land,
            touchdown_xy_m=None if td is None else (float(td[0]), float(td[1])),
            touchdown_error_m=None if td is None else float(math.hypot(td[0], td[1])),
            touchdown_speed_mps=v.touchdown_speed_mps,
            on_pad=None if td is None else bool(abs(td[0]) <= self.pad_info.size_x_m / 2
                                                and abs(td[1]) <= self.pad_info.size_y_m / 2),
            sim_duration_s=self.t_s,
            wall_s=self._wall_s,
            transitions=[{"t_s": round(tr.t_s, 3), "from": tr.from_phase.value, "to": tr.to_phase.value,
                          "reason": tr.reason} for tr in self.guidance.transitions],
            counters=dict(self.ekf.counters),
            vision_frames=len(self.trace.meas_t_s),
            max_wind_mps=self._max_wind_mps,
            render_wall_s=rv.render_wall_s if rv else 0.0,
            perception_wall_s=rv.perception_wall_s if rv else 0.0,
        )


def _short_reason(reason: str) -> str:
    """Group perception reasons (which carry numbers) into counters."""
    return reason.split(":")[0].split("(")[0].strip()[:60]

