"""``tland onboard`` put together: set-up, the two threads, the mission, the way out.

:class:`OnboardApp` owns the parts (MAVLink link, camera source, radar, pad client, perception,
EKF, guidance) and their shared state; the real-time loops are in :mod:`onboard.mission.loops`,
the mission sequence in :mod:`onboard.mission.sequence`, what it reports in
:mod:`onboard.mission.status`.

Set-up order: everything local is opened and checked before anything is asked of another device
(the MAVLink URL and port, the camera source, the radar port), then the autopilot (HEARTBEAT, the
messages tland needs requested and awaited), then the pad (its info). A failure at any step ends
the run with the reason and exit code 1 before anything has been commanded.
"""

from __future__ import annotations

import math
import sys
import threading
from collections import deque
from typing import TextIO

from onboard.link.clock import ScaledClock
from onboard.link.errors import LinkLostError
from onboard.link.mavlink import MavLink
from onboard.link.modes import mode_name
from onboard.mission.config import FlyMode, Mission, MissionAbort, OnboardConfig, Outcome
from onboard.mission.loops import RealtimeLoops
from onboard.mission.sequence import MissionSequence
from onboard.mission.status import LatencyStats, Reporter, log_estimates

EXIT_CODES = {Outcome.LANDED: 0, Outcome.DIVERT: 3}
SIGNAL_EXIT_CODES = {"SIGINT": 130, "SIGTERM": 143}


def open_zenoh(cfg: OnboardConfig):
    """The mission's Zenoh session: a peer on the configured endpoints, or, with
    ``zenoh_config_file`` (``--zenoh-config``), the file's mode and certificates with those
    endpoints on top. Raises :class:`onboard.pad.PadLinkError`."""
    from onboard.pad import open_session

    return open_session(mode=None if cfg.zenoh_config_file else "peer", connect=cfg.zenoh_connect,
                        listen=cfg.zenoh_listen, config_file=cfg.zenoh_config_file)


class OnboardApp(MissionSequence, RealtimeLoops):
    def __init__(self, cfg: OnboardConfig, *, out: TextIO = sys.stdout, err: TextIO = sys.stderr) -> None:
        self.cfg = cfg
        self.out = out
        self.err = err
        self.clock = ScaledClock(cfg.speed)
        self.reporter = Reporter(out, self.clock, err)
        self.emit = self.reporter.emit
        self._stop = threading.Event()
        self._stop_reason = "stop requested"
        self.latency = LatencyStats()
        self.outcome: Outcome | None = None
        self.outcome_reason = ""
        self._imu_q: deque = deque(maxlen=2000)
        self._att_hist: deque = deque(maxlen=200)
        self._meas_q: deque = deque(maxlen=50)
        self._pending_fix_t: list[float] = []
        self._radar_h: float | None = None
        self._radar_t = -math.inf
        self._height_hist: deque = deque(maxlen=100)  # (t, height) for frames paired late (_height_at)
        self._lp_hist: deque = deque(maxlen=100)  # (t, LOCAL_POSITION_NED position) for LANDING_TARGET
        self._phase_name = "idle"
        self._last_status_wall = 0.0
        self._last_out = None
        self._last_frame_t: float | None = None
        self._gate_reason = ""
        self._gate_closed_since: float | None = None
        self._safety_note = ""
        self._safety_abort: str | None = None
        self._bad_estimate_since: float | None = None
        self._blind_warned = False
        self._lost_since: float | None = None
        self._ceiling_m = cfg.ceiling_m
        # who flies: set by the mission (nothing is streamed or commanded in mission none)
        self._stream_setpoints = False
        self._commanded = False
        self._flying_own = cfg.fly_mode is FlyMode.OWN
        self._precland_active = False
        self._expect_offboard = False
        self._offboard_since = math.inf
        self._landing = False
        self._ground_contact_t: float | None = None
        self._land_t0 = 0.0
        self.divert_target: dict | None = None
        self.frames = 0
        self.fixes = 0
        self.vision_reasons: dict[str, int] = {}
        self.transitions: list[dict] = []
        self._zenoh = None
        self.pad = None
        self.link: MavLink | None = None
        self.source = None
        self.radar = None
        self._guidance_lock = threading.Lock()
        self._wake = threading.Event()

    def stop(self, reason: str = "stop requested") -> None:
        """Ends the run from any thread (a signal handler): the mission's exit action follows."""
        self._stop_reason = reason
        self._stop.set()

    # ------------------------------------------------------------------ set-up
    def _setup(self) -> None:
        from onboard.camera import CameraModel, boson640
        from onboard.camera.sources import open_source
        from onboard.estimate.ekf import Ekf, EkfConfig
        from onboard.estimate.imu_noise import ImuNoiseMeter
        from onboard.guidance import Guidance, GuidanceConfig
        from onboard.pad import PadClient
        from onboard.perception import Perception
        from protocol.keys import vehicle_state

        cfg = self.cfg
        camera = CameraModel.from_json(cfg.camera_file) if cfg.camera_file else boson640()
        self.camera_model = camera
        self._zenoh = open_zenoh(cfg)
        # local parts first: the link's URL and port, the camera, the radar
        self.link = MavLink(cfg.mavlink_url, clock=self.clock, autopilot=cfg.autopilot)
        self.source = open_source(cfg.camera, clock=self.clock, zenoh_session=self._zenoh,
                                  time_map=self.link.timesync.to_local_s)
        if cfg.radar != "mavlink":
            from onboard.radar import SerialRadar, altimeter_config_from_cfg, config_lines, send_config

            alt_cfg = altimeter_config_from_cfg(cfg.radar_cfg) if cfg.radar_cfg else None
            if alt_cfg is not None:
                self.emit("radar_scale", cfg=cfg.radar_cfg, range_bin_m=round(alt_cfg.range_bin_m, 5))
            if cfg.radar_cli and cfg.radar_cfg:
                send_config(cfg.radar_cli, config_lines(cfg.radar_cfg))
                self.emit("radar", configured=cfg.radar_cfg, cli=cfg.radar_cli)
            self.radar = SerialRadar(cfg.radar, clock=self.clock, config=alt_cfg)
        # the autopilot
        self.imu_noise = ImuNoiseMeter()
        self.link.add_imu_listener(self._on_imu)
        self.link.add_attitude_listener(self._on_attitude)
        self.link.add_listener(self._on_message)
        self.link.start()
        tel = self._wait_heartbeat(cfg.heartbeat_timeout_s)
        try:
            self._accel_xy = cfg.accelerates_xy(tel.autopilot)
        except ValueError as exc:
            raise MissionAbort(Outcome.REFUSED, str(exc)) from None
        self.emit("link", state="up", autopilot=tel.autopilot.value, mode=mode_name(tel.autopilot, tel.mode),
                  horizontal="acceleration" if self._accel_xy else "velocity")
        self.link.request_streams(distance=self.radar is None)
        required = ["ATTITUDE", "IMU"] + (["DISTANCE_SENSOR"] if self.radar is None else [])
        if cfg.mission is not Mission.NONE:
            required.append("EXTENDED_SYS_STATE")
        self.link.wait_streams(required=tuple(required), timeout_s=cfg.stream_timeout_s)
        self.emit("telemetry", ok=True, required=required)
        # the pad
        self.pad = PadClient(self._zenoh, pad_id=cfg.pad_id, vehicle_id=cfg.vehicle_id, fleet_key=cfg.fleet_key,
                             status_max_age_s=cfg.status_max_age_s)
        info = self.pad.fetch_info()
        self.emit("pad_info", pad_id=info.pad_id, name=info.name, markers=len(info.markers),
                  heading_deg=info.site.heading_deg)
        self.pad.start()
        self._state_key = vehicle_state(cfg.vehicle_id)
        self._state_pub = self._zenoh.declare_publisher(self._state_key)
        self.perception = Perception(camera, info)
        self.ekf = Ekf(EkfConfig(), self.clock())
        self.guidance = Guidance(GuidanceConfig(takeoff_height_m=cfg.takeoff_height_m,
                                                blind_liftoff_height_m=cfg.search_height_m,
                                                landing_yaw_pad_rad=cfg.landing_yaw_pad_rad(info, camera)), self.clock())

    def _wait_heartbeat(self, timeout_s: float):
        """The first HEARTBEAT, in short slices so a stop request (SIGTERM) ends the wait at once."""
        t_end = self.clock() + timeout_s
        while True:
            if self._stop.is_set():
                raise MissionAbort(Outcome.STOPPED, f"stopped ({self._stop_reason}) while waiting for the autopilot")
            try:
                return self.link.wait_heartbeat(timeout_s=min(0.25 * self.cfg.speed, max(t_end - self.clock(), 0.01)))
            except LinkLostError:
                if self.clock() >= t_end:
                    raise LinkLostError(f"no HEARTBEAT from an autopilot on {self.cfg.mavlink_url} within "
                                        f"{timeout_s:g} s (is it running, and is this its companion link?)") from None

    # ------------------------------------------------------------------ run
    def run(self) -> int:
        threads: list[threading.Thread] = []
        try:
            try:
                self._setup()
            except MissionAbort as exc:
                self.outcome, self.outcome_reason = exc.outcome, exc.reason
                self.emit("error", message=self.outcome_reason)
                return SIGNAL_EXIT_CODES.get(self._stop_reason, 1)
            except Exception as exc:  # noqa: BLE001 - startup failures end the run with the reason
                self.outcome, self.outcome_reason = Outcome.ERROR, f"{type(exc).__name__}: {exc}"
                self.emit("error", message=self.outcome_reason)
                return 1
            def ekf_log() -> None:
                log_estimates(self.ekf, self.clock, self.emit, self._stop, to_autopilot_s=self.link.timesync.to_autopilot_s)

            for name, fn in (("camera", self._camera_loop), ("control", self._control_loop), ("ekf-log", ekf_log)):
                th = threading.Thread(target=fn, name=name, daemon=True)
                th.start()
                threads.append(th)
            try:
                self.outcome = self.run_mission()
                self.outcome_reason = "landed and disarmed" if self.outcome is Outcome.LANDED else "stopped"
            except MissionAbort as exc:
                self.outcome, self.outcome_reason = exc.outcome, exc.reason
            except KeyboardInterrupt:
                self._stop_reason = "SIGINT"
                self.outcome, self.outcome_reason = Outcome.STOPPED, "interrupted (SIGINT)"
            if self.outcome is not Outcome.LANDED:
                self._exit_action(self.outcome)
            self._release_session()
            if self.outcome in EXIT_CODES:
                return EXIT_CODES[self.outcome]
            if self.outcome is Outcome.STOPPED:
                return 0 if self.cfg.mission is Mission.NONE else SIGNAL_EXIT_CODES.get(self._stop_reason, 1)
            return 1
        finally:
            self._stop.set()
            for th in threads:
                th.join(timeout=2.0)
            if self.radar is not None:  # the serial altimeter's counters, once per run
                self.emit("radar", **self.radar.summary())
            self.emit("result", outcome=(self.outcome or Outcome.ERROR).value, reason=self.outcome_reason,
                      divert=self.divert_target,
                      latency=self.latency.summary(self.cfg.speed),
                      latency_samples_ms=self.latency.samples_ms(self.cfg.speed), frames=self.frames, fixes=self.fixes,
                      vision_reasons=self.vision_reasons,
                      ekf=dict(self.ekf.counters) if hasattr(self, "ekf") else None,
                      sent=dict(self.link.sent_counts) if self.link else {})
            self._close()

    def _release_session(self) -> None:
        if self.pad is not None and self.pad.grant is not None:
            try:
                self.pad.release()
                self.emit("session", released=True, intent=self.pad_intent_name())
            except Exception as exc:  # noqa: BLE001 - the pad's lease expires by itself
                self.emit("session", released=False, reason=str(exc))

    def pad_intent_name(self) -> str:
        g = self.pad.grant if self.pad is not None else None
        return g.intent.value if g is not None else "unknown"

    def _close(self) -> None:
        for obj in (self.source, self.radar):
            if obj is not None:
                try:
                    obj.close()
                except Exception:  # noqa: BLE001
                    pass
        if self.link is not None:
            self.link.close()
        if self.pad is not None:
            self.pad.close()
        if self._zenoh is not None:
            try:
                self._zenoh.close()
            except Exception:  # noqa: BLE001
                pass
