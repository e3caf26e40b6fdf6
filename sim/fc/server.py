"""The real-time flight-controller simulator: MAVLink on UDP, the vehicle model, camera on Zenoh.

One loop on a :class:`~onboard.link.clock.ScaledClock` (``speed`` x real time):

1. drain the MAVLink socket: HEARTBEAT (the companion's), COMMAND_LONG -> COMMAND_ACK,
   SET_POSITION_TARGET_LOCAL_NED, LANDING_TARGET, TIMESYNC (answered with our boot clock);
2. step :class:`sim.vehicle.Multicopter` (the closed-loop issue's dynamics and velocity controller)
   at ``physics_hz`` with what :class:`~sim.fc.autopilot.AutopilotLogic` commands;
3. send telemetry the way the flavour's autopilot does (``sim.fc.streams``): HEARTBEAT 1 Hz and
   STATUSTEXT always; everything else only as asked by SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM
   (ArduPilot) or PX4's offboard default set plus what is asked (PX4; ATTITUDE only when asked).
   The IMU is what each sends: PX4 HIGHRES_IMU (SI units); ArduPilot RAW_IMU and SCALED_IMU (IMU 0,
   mG and mrad/s), SCALED_IMU2 (a second IMU model) and SCALED_IMU3 all zero (ArduCopter SITL has
   two IMUs and sends the third as zeros, measured). MAV_CMD_REQUEST_MESSAGE sends one message now.
   STATUSTEXT longer than 50 characters goes out in MAVLink 2 chunks (id, chunk_seq), like PX4's;
4. render a thermal frame at ``camera_hz`` with :class:`sim.render.ThermalRenderer` from the true
   pose and the pad's TRUE marker temperatures (``tland/sim/pad/{pad_id}/plant``, published by
   ``tland pad --sim``) and publish it on ``tland/sim/vehicle/{vehicle_id}/camera``;
5. optionally write TI mmWave demo frames of the ground return to a pseudo-terminal (``--radar-pty``),
   so ``tland onboard --radar /dev/pts/N`` runs the real serial parser;
6. log the truth at 10 Hz (JSON lines) and print events (JSON lines) on stdout.

Frames: the world is the pad frame P; the autopilot's local NED frame L has its origin where the
vehicle booted and is rotated by the pad's heading (``C_L_P = Rz(heading)``: local north is true
north, pad x is ``heading_deg`` clockwise from it).

Link-loss injection (tests, demo): ``drop_link_below_m`` makes the simulator go deaf and mute on
MAVLink once the vehicle descends below that height, for ``drop_link_for_s`` seconds.
"""

from __future__ import annotations

import json
import math
import os
import sys
import threading
import tty
from dataclasses import dataclass, field
from pathlib import Path
from typing import TextIO

import numpy as np

from onboard.link._mav import mavlink, mavutil
from onboard.link.clock import ScaledClock
from onboard.link.messages import message_name
from onboard.link.modes import Autopilot, FlightMode, encode_mode, mav_autopilot_of, mode_name
from sim.fc.autopilot import AutopilotLogic, FcConfig, VehicleView
from sim.fc.streams import NEEDS_ESTIMATOR, StreamTable

GRAVITY_MPS2 = 9.80665
HOME_LAT_DEG, HOME_LON_DEG = 47.397742, 8.545594  # PX4 SITL's default home
EARTH_RADIUS_M = 6378137.0
_MAG_MGAUSS = (212, 14, 436)  # what ArduCopter SITL reports at rest (measured), for the IMU messages
_SENSORS = (mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
            | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
            | mavlink.MAV_SYS_STATUS_SENSOR_LASER_POSITION | mavlink.MAV_SYS_STATUS_AHRS)


SETTLE_ERROR_MPS = 0.6
"""Velocity error of a settling estimate at boot (PX4 SIH read 0.2-0.8 m/s, and worse, for a vehicle
standing on the ground, until some 40 s after start)."""


@dataclass(frozen=True, kw_only=True)
class SimFcConfig:
    flavour: Autopilot = Autopilot.PX4
    mavlink_url: str = "udpin:127.0.0.1:14550"
    speed: float = 1.0
    seed: int = 0
    vehicle_id: str = "uav-01"
    pad_id: str = "pad-01"
    zenoh_connect: tuple[str, ...] = ()
    camera: bool = True
    camera_hz: float = 10.0
    physics_hz: float = 100.0
    start_xy_m: tuple[float, float] = (0.03, -0.02)
    start_height_m: float = 0.0
    """> 0: start airborne, armed and holding position there (a vehicle arriving over the pad)."""
    start_yaw_rad: float = math.radians(20.0)
    heading_deg: float | None = None
    """Local heading offset; None = the pad's site heading."""
    pad_file: str | None = None
    camera_file: str | None = None
    truth_log: str | None = None
    radar_pty: bool = False
    ffc_every_s: float = 0.0
    """Flat-field correction: every this many seconds the camera repeats its last frame for ffc_s (0: never)."""
    ffc_s: float = 0.5
    drop_link_below_m: float | None = None
    drop_link_for_s: float = math.inf
    attitude_bias_deg: tuple[float, float] | None = None
    """Roll and pitch offset of the reported attitude (None: random, at most AttitudeConfig's 0.3 deg)."""
    wind_mps: tuple[float, float] = (0.0, 0.0)
    gust_std_mps: float = 0.0
    fc: FcConfig = field(default_factory=FcConfig)
    max_duration_s: float | None = None

    def __post_init__(self) -> None:
        if not self.speed > 0:
            raise ValueError(f"speed must be > 0, got {self.speed}")
        if not 0 < self.camera_hz <= 60:
            raise ValueError(f"camera_hz must be in (0, 60], got {self.camera_hz}")


class _Rate:
    def __init__(self, hz: float) -> None:
        self.period = 1.0 / hz
        self.next = 0.0

    def due(self, t: float) -> bool:
        if t + 1e-9 >= self.next:
            self.next = max(self.next + self.period, t - self.period)
            return True
        return False


class FcServer:
    def __init__(self, cfg: SimFcConfig, *, out: TextIO = sys.stdout) -> None:
        from sim.vehicle import (
            AttitudeConfig,
            AutopilotAttitude,
            Imu,
            ImuConfig,
            Multicopter,
            MulticopterParams,
            RadarAltimeter,
            RadarConfig,
            WindConfig,
        )

        self.cfg = cfg
        self.out = out
        self.clock = ScaledClock(cfg.speed)
        self.flavour = cfg.flavour
        fc_cfg = cfg.fc if cfg.start_height_m <= 0 else _replace(cfg.fc, prearm_s=0.0)  # arrived from a mission
        self.logic = AutopilotLogic(cfg.flavour, fc_cfg)
        self.streams = StreamTable(cfg.flavour)
        self._stop = threading.Event()
        self._zenoh = None
        self.pad_info = self._load_pad_info()
        heading = cfg.heading_deg if cfg.heading_deg is not None else self.pad_info.site.heading_deg
        self.heading_rad = math.radians(heading)
        c, s = math.cos(self.heading_rad), math.sin(self.heading_rad)
        self.C_L_P = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        params = MulticopterParams(local_heading_offset_rad=self.heading_rad,
                                   wind=WindConfig(mean_north_mps=cfg.wind_mps[0], mean_east_mps=cfg.wind_mps[1],
                                                   gust_std_mps=cfg.gust_std_mps))
        start = (cfg.start_xy_m[0], cfg.start_xy_m[1], -cfg.start_height_m if cfg.start_height_m > 0 else 0.0)
        self.vehicle = Multicopter(params, seed=cfg.seed, position_m=start, yaw_rad=cfg.start_yaw_rad)
        self.p_boot_P = np.array([start[0], start[1], 0.0])  # the local frame's origin: the boot point on the ground
        if cfg.start_height_m > 0:
            self.logic.armed = True  # arrived from a mission: armed, holding position
        rng = np.random.default_rng(cfg.seed + 1)
        self.imu = Imu(ImuConfig(rate_hz=100.0), rng)
        self.imu2 = Imu(ImuConfig(rate_hz=100.0), np.random.default_rng(cfg.seed + 4))  # ArduPilot's second IMU
        self._imu_samples: list = [None, None]
        self._statustext_id = 0
        self.att = AutopilotAttitude(AttitudeConfig(), rng)
        if cfg.attitude_bias_deg is not None:
            self.att.roll_bias_rad, self.att.pitch_bias_rad = (math.radians(v) for v in cfg.attitude_bias_deg)
        self.radar = RadarAltimeter(RadarConfig(dropout_probability=0.0), rng)
        self._pos_noise_rng = np.random.default_rng(cfg.seed + 2)
        self.truth = self.vehicle.truth()
        self._plant: dict | None = None
        self._plant_lock = threading.Lock()
        self._frame_index = 0
        self._last_img = None
        self.ffc_frames = 0
        self._renderer = None
        self._publisher = None
        self._conn = None
        self._companion_seen = False
        self._link_dropped_until: float | None = None
        self._link_drop_armed = False
        self._radar_master: int | None = None
        self.radar_pty_path: str | None = None
        self._radar_rng = np.random.default_rng(cfg.seed + 3)
        self._truth_file = open(cfg.truth_log, "w") if cfg.truth_log else None  # noqa: SIM115
        self.touchdown: dict | None = None
        self._was_airborne = False
        self.counts: dict[str, int] = {}
        self.rates = {k: _Rate(hz) for k, hz in (("hb", 1.0), ("log", 10.0), ("cam", cfg.camera_hz), ("radar", 20.0))}
        self._radar_sample = None

    # ------------------------------------------------------------------ setup
    def _load_pad_info(self):
        from protocol.messages import PadInfo, default_pad_info, parse

        if self.cfg.pad_file:
            return parse(PadInfo, Path(self.cfg.pad_file).read_bytes())
        if self.cfg.zenoh_connect:
            from onboard.pad.client import fetch_pad_info

            self._open_zenoh()
            try:
                return fetch_pad_info(self._zenoh, self.cfg.pad_id, timeout_s=10.0)
            except Exception as exc:  # noqa: BLE001 - fall back visibly
                self.emit("warning", message=f"pad info unavailable ({exc}); using the default pad geometry")
        return default_pad_info(self.cfg.pad_id)

    def _open_zenoh(self) -> None:
        if self._zenoh is None:
            from onboard.pad.zsession import open_session

            self._zenoh = open_session(mode="peer", connect=self.cfg.zenoh_connect, listen=("tcp/127.0.0.1:0",))

    def _setup_camera(self) -> None:
        if not self.cfg.camera:
            return
        from onboard.camera import CameraModel, boson640
        from protocol.keys import sim_pad_plant, sim_vehicle_camera
        from sim.render import ThermalRenderer

        self._open_zenoh()
        cam = CameraModel.from_json(self.cfg.camera_file) if self.cfg.camera_file else boson640()
        self._renderer = ThermalRenderer(cam, self.pad_info, seed=self.cfg.seed)
        self._publisher = self._zenoh.declare_publisher(sim_vehicle_camera(self.cfg.vehicle_id))
        self._plant_sub = self._zenoh.declare_subscriber(sim_pad_plant(self.cfg.pad_id), self._on_plant)

    def _on_plant(self, sample) -> None:
        from protocol.errors import MessageValidationError
        from protocol.messages import PlantState, parse

        try:
            st = parse(PlantState, sample.payload.to_bytes())
        except MessageValidationError:
            return
        with self._plant_lock:
            self._plant = {"faces": dict(st.face_temp_c), "background": st.background_c}

    def _setup_radar_pty(self) -> None:
        if not self.cfg.radar_pty:
            return
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._radar_master = master
        self._radar_slave = slave
        self.radar_pty_path = os.ttyname(slave)

    # ------------------------------------------------------------------ output
    def emit(self, event: str, **fields: object) -> None:
        t = self.clock() if hasattr(self, "clock") else 0.0
        self.out.write(json.dumps({"event": event, "t_s": round(t, 3), **fields}) + "\n")
        self.out.flush()

    def _send(self, msg) -> None:
        if self._link_dropped_until is not None or not self._companion_seen:
            return
        try:
            self._conn.mav.send(msg)
        except OSError:
            return
        name = msg.get_type()
        self.counts[name] = self.counts.get(name, 0) + 1

    # ------------------------------------------------------------------ main loop
    def run(self) -> int:
        self._conn = mavutil.mavlink_connection(self.cfg.mavlink_url, source_system=1, source_component=1)
        self._setup_camera()
        self._setup_radar_pty()
        self.out.write(f"tland-sim-fc ready mavlink={self.cfg.mavlink_url} flavour={self.flavour.value} "
                       f"speed={self.cfg.speed:g} vehicle_id={self.cfg.vehicle_id} pad_id={self.cfg.pad_id}"
                       + (f" radar={self.radar_pty_path}" if self.radar_pty_path else "") + "\n")
        self.out.flush()
        dt = 1.0 / self.cfg.physics_hz
        t_phys = 0.0
        self.clock = ScaledClock(self.cfg.speed)
        try:
            while not self._stop.is_set():
                now = self.clock()
                if self.cfg.max_duration_s is not None and now > self.cfg.max_duration_s:
                    break
                self._receive(now)
                while t_phys + dt <= now:
                    t_phys += dt
                    self._physics(t_phys, dt)
                self._telemetry(t_phys)
                self.clock.sleep(max(0.0, t_phys + dt - self.clock()))
        except KeyboardInterrupt:
            pass
        finally:
            self.close()
        return 0

    def stop(self) -> None:
        self._stop.set()

    def close(self) -> None:
        self.emit("exit", touchdown=self.touchdown, sent=self.counts, landing_targets=self.logic.landing_targets,
                  ffc_frames=self.ffc_frames)
        if self._truth_file:
            self._truth_file.close()
            self._truth_file = None
        for fd in (self._radar_master, getattr(self, "_radar_slave", None)):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._radar_master = None
        if self._zenoh is not None:
            try:
                self._zenoh.close()
            except Exception:  # noqa: BLE001
                pass
            self._zenoh = None
        if self._conn is not None:
            self._conn.close()

    # ------------------------------------------------------------------ steps
    def _link_drop_update(self, t: float) -> None:
        below = self.cfg.drop_link_below_m
        if below is None:
            return
        h = self.truth.height_m
        if not self._link_drop_armed and h > below + 0.5:
            self._link_drop_armed = True
        if self._link_drop_armed and self._link_dropped_until is None and h < below and self.truth.velocity_mps[2] > 0.05:
            self._link_dropped_until = t + self.cfg.drop_link_for_s
            self._link_drop_armed = False
            self.cfg = _replace(self.cfg, drop_link_below_m=None)
            self.emit("link_drop", height_m=round(h, 3), until_s=self._link_dropped_until)
        if self._link_dropped_until is not None and t >= self._link_dropped_until:
            self._link_dropped_until = None
            self.emit("link_restore")

    def _receive(self, now: float) -> None:
        for _ in range(200):
            msg = self._conn.recv_msg()
            if msg is None:
                return
            if self._link_dropped_until is not None:
                continue  # deaf while the link is down
            mtype = msg.get_type()
            if mtype == "HEARTBEAT":
                if not self._companion_seen:
                    self._companion_seen = True
                    self.emit("companion", system=msg.get_srcSystem(), component=msg.get_srcComponent())
            elif mtype == "COMMAND_LONG":
                self._on_command(now, msg)
            elif mtype == "REQUEST_DATA_STREAM":
                names = self.streams.request_data_stream(msg.req_stream_id, msg.req_message_rate, bool(msg.start_stop))
                self.emit("stream", request="REQUEST_DATA_STREAM", stream=msg.req_stream_id, rate_hz=msg.req_message_rate,
                          start=bool(msg.start_stop), messages=names)
            elif mtype == "SET_POSITION_TARGET_LOCAL_NED":
                self.logic.on_setpoint(now, msg)
            elif mtype == "LANDING_TARGET":
                self.logic.on_landing_target(now, msg)
            elif mtype == "TIMESYNC":
                if msg.tc1 == 0:
                    self._send(self._conn.mav.timesync_encode(int(now * 1e9), msg.ts1))

    def _on_command(self, now: float, msg) -> None:
        cmd = msg.command
        if cmd == mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            result = self.streams.set_message_interval(int(msg.param1), msg.param2)
            self.emit("stream", request="SET_MESSAGE_INTERVAL", message=message_name(int(msg.param1)),
                      interval_us=msg.param2, result=_result_name(result))
        elif cmd == mavlink.MAV_CMD_REQUEST_MESSAGE:
            name = message_name(int(msg.param1))
            ready = self.logic.estimator_ready(now) or name not in NEEDS_ESTIMATOR[self.flavour]
            result = (mavlink.MAV_RESULT_ACCEPTED if name in self.streams.supported and ready
                      else mavlink.MAV_RESULT_TEMPORARILY_REJECTED if name in self.streams.supported
                      else mavlink.MAV_RESULT_DENIED)
        else:
            ack = self.logic.on_command(now, msg)
            result = ack.result
            self.emit("command", command=_cmd_name(ack.command), result=_result_name(ack.result), reason=ack.reason)
        self._send(self._conn.mav.command_ack_encode(cmd, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))
        if cmd == mavlink.MAV_CMD_REQUEST_MESSAGE and result == mavlink.MAV_RESULT_ACCEPTED:
            self._send_stream(message_name(int(msg.param1)), now)

    def _send_home(self) -> None:
        """HOME_POSITION: PX4 SITL's default home (47.397742 N, 8.545594 E) at ``home_amsl_m``, the
        local origin (where the vehicle booted)."""
        self._send(self._conn.mav.home_position_encode(round(HOME_LAT_DEG * 1e7), round(HOME_LON_DEG * 1e7),
                                                       int(round(self.logic.cfg.home_amsl_m * 1000)),
                                                       0.0, 0.0, 0.0, [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0))

    def _local_pos(self, p_P: np.ndarray) -> np.ndarray:
        return self.C_L_P @ (p_P - self.p_boot_P)

    def _physics(self, t: float, dt: float) -> None:
        tr = self.truth
        v_L = self.C_L_P @ tr.velocity_mps
        view = VehicleView(t_s=t, position_ned_m=self._local_pos(tr.position_m), velocity_ned_mps=v_L,
                           yaw_rad=tr.yaw_local_rad, roll_rad=tr.roll_rad, pitch_rad=tr.pitch_rad, on_ground=tr.on_ground)
        cmd = self.logic.step(view)
        pos_sp = None
        if cmd.position_ned_m is not None:
            pos_sp = cmd.position_ned_m + self.C_L_P @ self.p_boot_P  # model's L shares P's origin
        self.truth = self.vehicle.step(dt, cmd.velocity_ned_mps, yaw_sp_rad=cmd.yaw_rad, yaw_rate_sp_rps=cmd.yaw_rate_rps,
                                       position_sp_local_ned_m=pos_sp, accel_sp_local_ned_mps2=cmd.acceleration_ned_mps2,
                                       motors_off=cmd.motors_off)
        for i, model in enumerate((self.imu, self.imu2)):
            sample = model.sample(t, self.truth)
            if sample is not None:
                self._imu_samples[i] = sample
        radar = self.radar.sample(t, self.truth)
        if radar is not None:
            self._radar_sample = radar
        state = (self.logic.mode, self.logic.armed)
        if state != getattr(self, "_last_state", None):
            self._last_state = state
            self.emit("mode", mode=mode_name(self.flavour, self.logic.mode), armed=self.logic.armed,
                      height_m=round(self.truth.height_m, 3))
        for _, text in list(self.logic.events):
            self.emit("fc", message=text)
        self.logic.events.clear()
        if not self.truth.on_ground and self.truth.height_m > 0.3:
            self._was_airborne = True
        if self._was_airborne and self.truth.on_ground and self.touchdown is None:
            p = self.truth.position_m
            spd = self.vehicle.touchdown_speed_mps
            self.touchdown = {"t_s": round(t, 3), "x_m": float(p[0]), "y_m": float(p[1]),
                              "error_m": float(math.hypot(p[0], p[1])), "speed_mps": None if spd is None else float(spd)}
            self.emit("touchdown", **self.touchdown)
        self._link_drop_update(t)

    def _telemetry(self, t: float) -> None:
        tr = self.truth
        mav = self._conn.mav
        r = self.rates
        if r["hb"].due(t):
            mode = self.logic.mode
            if mode is FlightMode.TAKEOFF and self.flavour is Autopilot.ARDUPILOT:
                mode = FlightMode.OFFBOARD  # ArduCopter takes off inside GUIDED
            custom, _, _ = encode_mode(self.flavour, mode)
            base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.logic.armed else 0)
            status = mavlink.MAV_STATE_ACTIVE if self.logic.armed else mavlink.MAV_STATE_STANDBY
            self._send(mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, mav_autopilot_of(self.flavour), base, custom, status))
        waiting = () if self.logic.estimator_ready(t) else NEEDS_ESTIMATOR[self.flavour]
        for name in self.streams.supported:
            if self.streams.due(name, t) and name not in waiting:
                self._send_stream(name, t)
        for severity, text in self.logic.take_texts():
            self._send_statustext(severity, text)
        if r["log"].due(t) and self._truth_file:
            p = tr.position_m
            self._truth_file.write(json.dumps({
                "t_s": round(t, 3), "x_m": float(p[0]), "y_m": float(p[1]), "z_m": float(p[2]),
                "vx_mps": float(tr.velocity_mps[0]), "vy_mps": float(tr.velocity_mps[1]), "vz_mps": float(tr.velocity_mps[2]),
                "roll_rad": float(tr.roll_rad), "pitch_rad": float(tr.pitch_rad), "yaw_rad": float(tr.yaw_rad),
                "mode": mode_name(self.flavour, self.logic.mode), "armed": bool(self.logic.armed),
                "on_ground": bool(tr.on_ground),
                "link": self._link_dropped_until is None}) + "\n")
        if self._renderer is not None and r["cam"].due(t):
            self._render(t)
        if self._radar_master is not None and r["radar"].due(t):
            self._radar_frame(t)

    def _estimated_velocity(self, t: float, tr) -> np.ndarray:
        """The autopilot's velocity estimate in L: the truth, less the estimate's bias in the air (it
        flies setpoints on the estimate), and while it settles after boot off by up to
        SETTLE_ERROR_MPS, fading out over ``FcConfig.estimate_settle_s``."""
        fc = self.cfg.fc
        v = self.C_L_P @ tr.velocity_mps
        if not tr.on_ground:
            v[:2] -= np.asarray(fc.velocity_estimate_bias_mps, dtype=float)
        if fc.estimate_settle_s > 0 and t < fc.estimate_settle_s:
            v[1] += SETTLE_ERROR_MPS * (1.0 - t / fc.estimate_settle_s)
        return v

    def _send_stream(self, name: str, t: float) -> None:
        """One message of a stream, now."""
        tr = self.truth
        mav = self._conn.mav
        ms = int(t * 1000) & 0xFFFFFFFF
        if name == "ATTITUDE":
            a = self.att.sample(t, tr)
            w = tr.angular_rate_b_rps
            self._send(mav.attitude_encode(ms, a.roll_rad, a.pitch_rad, a.yaw_local_rad, w[0], w[1], w[2]))
        elif name == "HIGHRES_IMU":
            imu = self._imu_samples[0]
            if imu is not None:
                acc, gyr = imu.accel_b_mps2, imu.gyro_b_rps
                self._send(mav.highres_imu_encode(int(t * 1e6), acc[0], acc[1], acc[2], gyr[0], gyr[1], gyr[2],
                                                  0.0, 0.0, 0.0, 1013.25, 0.0, 0.0, 25.0, 0x3F))
        elif name in ("RAW_IMU", "SCALED_IMU", "SCALED_IMU2", "SCALED_IMU3"):
            imu = None if name == "SCALED_IMU3" else self._imu_samples[1 if name == "SCALED_IMU2" else 0]
            if imu is None and name != "SCALED_IMU3":
                return
            if imu is None:  # no third IMU: zeros, as ArduCopter SITL sends it
                acc, gyr, temp = (0, 0, 0), (0, 0, 0), 0
            else:
                acc = tuple(_int16(v * 1000.0 / GRAVITY_MPS2) for v in imu.accel_b_mps2)  # mG
                gyr = tuple(_int16(v * 1000.0) for v in imu.gyro_b_rps)  # mrad/s
                temp = 2548
            if name == "RAW_IMU":
                self._send(mav.raw_imu_encode(int(t * 1e6), *acc, *gyr, *_MAG_MGAUSS, 0, temp))
            else:
                enc = {"SCALED_IMU": mav.scaled_imu_encode, "SCALED_IMU2": mav.scaled_imu2_encode,
                       "SCALED_IMU3": mav.scaled_imu3_encode}[name]
                self._send(enc(ms, *acc, *gyr, *_MAG_MGAUSS, temp))
        elif name == "LOCAL_POSITION_NED":
            p = self._local_pos(tr.position_m) + 0.005 * self._pos_noise_rng.standard_normal(3)
            v = self._estimated_velocity(t, tr)
            self._send(mav.local_position_ned_encode(ms, p[0], p[1], p[2], v[0], v[1], v[2]))
        elif name == "GLOBAL_POSITION_INT":
            p = self._local_pos(tr.position_m)
            v = self.C_L_P @ tr.velocity_mps
            lat = HOME_LAT_DEG + math.degrees(p[0] / EARTH_RADIUS_M)
            lon = HOME_LON_DEG + math.degrees(p[1] / (EARTH_RADIUS_M * math.cos(math.radians(HOME_LAT_DEG))))
            hdg = round(math.degrees(tr.yaw_local_rad) % 360.0 * 100) % 36000
            self._send(mav.global_position_int_encode(ms, round(lat * 1e7), round(lon * 1e7),
                                                      round((self.logic.cfg.home_amsl_m - p[2]) * 1000), round(-p[2] * 1000),
                                                      *(_int16(c * 100) for c in v), hdg))
        elif name == "DISTANCE_SENSOR":
            s = self._radar_sample
            if s is not None:
                cm = int(round(max(0.0, s.range_m) * 100))
                self._send(mav.distance_sensor_encode(ms, 5, 4000, cm, mavlink.MAV_DISTANCE_SENSOR_RADAR, 0,
                                                      mavlink.MAV_SENSOR_ROTATION_PITCH_270, 255))
        elif name == "EXTENDED_SYS_STATE":
            self._send(mav.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_MC, self.logic.landed_state()))
        elif name == "SYS_STATUS":  # the pre-arm bit: ArduPilot in present and health, PX4 in health only (measured)
            present = _SENSORS | (mavlink.MAV_SYS_STATUS_PREARM_CHECK if self.flavour is Autopilot.ARDUPILOT else 0)
            health = _SENSORS | (mavlink.MAV_SYS_STATUS_PREARM_CHECK if self.logic.prearm_ok(t) else 0)
            self._send(mav.sys_status_encode(present, present, health, 0, 12600, 0, 100, 0, 0, 0, 0, 0, 0))
        elif name == "HOME_POSITION":
            self._send_home()
        elif name == "SYSTEM_TIME":
            self._send(mav.system_time_encode(0, ms))
        elif name == "TIMESYNC":  # PX4 asks the companion for its clock
            self._send(mav.timesync_encode(0, int(t * 1e9)))

    def _send_statustext(self, severity: int, text: str) -> None:
        """One STATUSTEXT, or MAVLink 2 chunks of 50 characters with one id when longer (the last shorter)."""
        data = text.encode()
        if len(data) <= 50:
            self._send(self._conn.mav.statustext_encode(severity, data))
            return
        self._statustext_id = self._statustext_id % 0xFFFF + 1
        chunks = [data[i:i + 50] for i in range(0, len(data), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        for seq, chunk in enumerate(chunks):
            self._send(self._conn.mav.statustext_encode(severity, chunk, self._statustext_id, seq))

    def _render(self, t: float) -> None:
        from onboard.camera.sources import encode_frame_message
        from sim.render import VehiclePose

        tr = self.truth
        cfg = self.cfg
        if cfg.ffc_every_s > 0 and self._last_img is not None and (t % cfg.ffc_every_s) < cfg.ffc_s and t > cfg.ffc_every_s:
            # a Boson freezes its output during FFC: the same pixels again, with a new frame number
            self._frame_index += 1
            self._publisher.put(encode_frame_message(self._last_img, index=self._frame_index, t_exposure_s=t))
            self.ffc_frames += 1
            return
        with self._plant_lock:
            plant = self._plant
        if plant is None:
            faces, background = {}, 15.0
        else:
            faces, background = plant["faces"], plant["background"]
        p = tr.position_m
        img = self._renderer.render(VehiclePose(x_m=p[0], y_m=p[1], z_m=p[2], roll_rad=tr.roll_rad,
                                                pitch_rad=tr.pitch_rad, yaw_rad=tr.yaw_rad), faces, background)
        self._frame_index += 1
        self._last_img = img
        try:
            self._publisher.put(encode_frame_message(img, index=self._frame_index, t_exposure_s=t))
        except Exception as exc:  # noqa: BLE001 - zenoh errors must not stop the flight
            self.emit("warning", message=f"camera publish failed: {exc}")

    def _radar_frame(self, t: float) -> None:
        from sim.fc.radar import ground_frame

        tr = self.truth
        self._radar_seq = getattr(self, "_radar_seq", 0) + 1
        data = ground_frame(self._radar_seq, tr.height_m, tr.roll_rad, tr.pitch_rad, float(tr.velocity_mps[2]),
                            self._radar_rng)
        try:
            os.write(self._radar_master, data)
        except (BlockingIOError, OSError):
            pass  # nobody reading: the UART would drop bytes too


def _replace(cfg, **kw: object):
    import dataclasses

    return dataclasses.replace(cfg, **kw)


def _int16(v: float) -> int:
    return int(max(-32768, min(32767, round(v))))


def _cmd_name(c: int) -> str:
    e = mavlink.enums["MAV_CMD"].get(c)
    return e.name if e else str(c)


def _result_name(r: int) -> str:
    e = mavlink.enums["MAV_RESULT"].get(r)
    return e.name if e else str(r)

