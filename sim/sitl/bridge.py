"""Between a real autopilot's simulator and tland: truth in, camera frames out.

:class:`SitlBridge` is the ground station on the autopilot's first link (ArduCopter SERIAL0). It
asks for SIM_STATE (the simulator's true pose) and ATTITUDE (for the autopilot's boot clock) at
50 Hz, and for each SIM_STATE:

- converts the true latitude, longitude and altitude into the pad frame P (flat earth around the
  pad's site: x along the pad's heading, y to its right, z down; yaw relative to the pad's x);
- every ``1 / camera_hz`` of autopilot time renders the pad from that pose
  (:class:`sim.render.feed.PadCameraFeed`) and publishes the frame, stamped with the autopilot's
  boot time of the pose, on ``tland/sim/vehicle/{id}/camera``;
- writes a truth row (JSON line, 10 Hz) in the same form as ``tland sim-fc --truth-log``.

It keeps every STATUSTEXT and mode change with the autopilot time (the autopilot's own words, for
test logs), answers "is it armable" from SYS_STATUS, and sets parameters (PARAM_SET, confirmed by
PARAM_VALUE). :class:`TcpCutProxy` sits between tland and the autopilot's companion port and can
drop everything both ways for a while: a radio link lost mid-flight.
"""

from __future__ import annotations

import json
import math
import socket
import threading
import time
from dataclasses import dataclass
from pathlib import Path

from onboard.link._mav import mavlink, mavutil
from onboard.link.modes import Autopilot, decode_mode, mode_name
from sim.render import VehiclePose

EARTH_RADIUS_M = 6378137.0  # WGS-84 equatorial radius
MAV_SYS_STATUS_PREARM_CHECK = 1 << 28
MSG_SIM_STATE = 108
MSG_ATTITUDE = 30
MSG_SYS_STATUS = 1
MSG_EXTENDED_SYS_STATE = 245
MSG_EKF_STATUS_REPORT = 193
MSG_LOCAL_POSITION_NED = 32
MSG_GPS_RAW_INT = 24
EKF_POS_HORIZ_ABS = 16  # EKF_STATUS_FLAGS: a horizontal position estimate (GUIDED needs it to arm)


def pad_frame(lat_deg: float, lon_deg: float, alt_m: float, site) -> tuple[float, float, float]:
    """(x, y, z) of a geodetic point in the pad frame P of ``site`` (PadInfo.site), flat earth."""
    dn = math.radians(lat_deg - site.lat_deg) * EARTH_RADIUS_M
    de = math.radians(lon_deg - site.lon_deg) * EARTH_RADIUS_M * math.cos(math.radians(site.lat_deg))
    h = math.radians(site.heading_deg)
    return (dn * math.cos(h) + de * math.sin(h), -dn * math.sin(h) + de * math.cos(h), -(alt_m - site.alt_m))


def offset_latlon(lat_deg: float, lon_deg: float, north_m: float, east_m: float) -> tuple[float, float]:
    """Latitude and longitude ``north_m``/``east_m`` from (lat, lon), flat earth (the inverse of
    :func:`pad_frame` over a few metres)."""
    lat = lat_deg + math.degrees(north_m / EARTH_RADIUS_M)
    lon = lon_deg + math.degrees(east_m / (EARTH_RADIUS_M * math.cos(math.radians(lat_deg))))
    return lat, lon


def offset_geodetic(site, north_m: float, east_m: float) -> tuple[float, float]:
    """Latitude and longitude ``north_m``/``east_m`` from the site (the SITL home of an offset start)."""
    return offset_latlon(site.lat_deg, site.lon_deg, north_m, east_m)


@dataclass(frozen=True)
class Truth:
    t_s: float
    """Autopilot boot time of the pose."""
    position_m: tuple[float, float, float]
    velocity_ned_mps: tuple[float, float, float]
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    """Relative to the pad's x axis."""

    @property
    def height_m(self) -> float:
        return -self.position_m[2]


class BridgeError(RuntimeError):
    """The autopilot's simulator did not answer as expected."""


class SitlBridge:
    def __init__(self, url: str, *, pad_info, zenoh_session=None, camera=None, vehicle_id: str = "uav-01",
                 camera_hz: float = 10.0, truth_log: Path | None = None, seed: int = 0,
                 start_xy_m: tuple[float, float] | None = None) -> None:
        self.url = url
        self.pad_info = pad_info
        self.site = pad_info.site
        self.camera_hz = camera_hz
        self._start_xy = start_xy_m
        self._xy: list[float] | None = None
        self._prev: tuple[float, float, float] | None = None
        self._feed = None
        if zenoh_session is not None:
            from onboard.camera import boson640
            from sim.render.feed import PadCameraFeed

            self._feed = PadCameraFeed(zenoh_session, pad_info, camera or boson640(), vehicle_id=vehicle_id, seed=seed)
        self._truth_f = open(truth_log, "w") if truth_log is not None else None
        self._conn = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._lock = threading.Lock()
        self.truth: Truth | None = None
        self.t_boot_s: float | None = None
        self._t_boot_wall: float | None = None
        self.mode = "?"
        self.armed = False
        self.prearm_ok = False
        self.landed_state = 0
        self.ekf_flags = 0
        self.local_ned_m: tuple[float, float, float] | None = None
        """The autopilot's own estimate (LOCAL_POSITION_NED), logged beside the truth."""
        self.gps_fix = -1
        self.counts: dict[str, int] = {}
        self.statustexts: list[tuple[float, int, str]] = []
        self.modes: list[tuple[float, str, bool]] = []
        self.params: dict[str, float] = {}
        self.frames = 0
        self.camera_paused = False
        """True: no frames are published (a camera that died, a lens covered)."""
        self._next_frame_t = 0.0
        self._next_truth_t = 0.0
        self._speed_probe: tuple[float, float] | None = None

    # ------------------------------------------------------------------ lifecycle
    def start(self, connect_timeout_s: float = 30.0) -> SitlBridge:
        t_end = time.monotonic() + connect_timeout_s
        while True:
            try:
                self._conn = mavutil.mavlink_connection(self.url, source_system=255, source_component=190)
                break
            except OSError as exc:  # SITL not listening yet
                if time.monotonic() > t_end:
                    raise BridgeError(f"cannot connect to the autopilot's simulator at {self.url}: {exc}") from exc
                time.sleep(0.2)
        self._thread = threading.Thread(target=self._rx_loop, name="sitl-bridge", daemon=True)
        self._thread.start()
        self.wait(lambda: self.t_boot_s is not None or self.mode != "?", 30.0, "a first message from the autopilot")
        for msg_id, hz in ((MSG_SIM_STATE, 50.0), (MSG_ATTITUDE, 50.0), (MSG_SYS_STATUS, 2.0),
                           (MSG_EXTENDED_SYS_STATE, 5.0), (MSG_EKF_STATUS_REPORT, 2.0),
                           (MSG_LOCAL_POSITION_NED, 10.0), (MSG_GPS_RAW_INT, 5.0)):
            self._conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e6 / hz,
                                             0, 0, 0, 0, 0)
        self.wait(lambda: self.truth is not None, 30.0, "SIM_STATE (the simulator's true pose)")
        return self

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(2.0)
        if self._feed is not None:
            self._feed.close()
        if self._conn is not None:
            self._conn.close()
        if self._truth_f is not None:
            self._truth_f.close()

    def wait(self, cond, timeout_s: float, what: str) -> None:
        """Wall-clock wait for ``cond()``; raises saying what was awaited and the state seen."""
        t_end = time.monotonic() + timeout_s
        while not cond():
            if time.monotonic() > t_end:
                raise BridgeError(f"waited {timeout_s:g} s for {what}; last: mode {self.mode}, "
                                  f"{'armed' if self.armed else 'disarmed'}, height "
                                  f"{self.truth.height_m if self.truth else float('nan'):.2f} m, "
                                  f"statustexts {[s for _, _, s in self.statustexts[-5:]]}")
            time.sleep(0.02)

    # ------------------------------------------------------------------ commands
    def send_until(self, send, cond, timeout_s: float, what: str, *, resend_s: float = 1.0) -> None:
        """``send()`` then wait for ``cond()``, sending again every ``resend_s`` until
        ``timeout_s``: on a loaded machine a PARAM_SET or its PARAM_VALUE can be lost, and
        PARAM_SET is idempotent."""
        t_end = time.monotonic() + timeout_s
        while True:
            send()
            try:
                self.wait(cond, min(resend_s, max(0.0, t_end - time.monotonic())), what)
                return
            except BridgeError:
                if time.monotonic() >= t_end:
                    raise BridgeError(f"waited {timeout_s:g} s (sent every {resend_s:g} s) for {what}; last: "
                                      f"mode {self.mode}, {'armed' if self.armed else 'disarmed'}, statustexts "
                                      f"{[s for _, _, s in self.statustexts[-5:]]}") from None

    def set_param(self, name: str, value: float, timeout_s: float = 20.0, *, tol: float = 1e-3) -> None:
        self.send_until(
            lambda: self._conn.mav.param_set_send(1, 1, name.encode(), float(value), mavlink.MAV_PARAM_TYPE_REAL32),
            lambda: name in self.params and abs(self.params[name] - value) <= max(tol, 1e-6 * abs(value)),
            timeout_s, f"PARAM_VALUE {name} = {value:g}")

    def wait_armable(self, timeout_s: float) -> None:
        """The pre-arm checks passed (SYS_STATUS) and the EKF has a horizontal position (what
        ArduCopter's GUIDED needs to arm: "PreArm: Need Position Estimate" otherwise)."""
        self.wait(lambda: self.prearm_ok and self.ekf_flags & EKF_POS_HORIZ_ABS, timeout_s,
                  "the autopilot's pre-arm checks (SYS_STATUS) and a position estimate (EKF_STATUS_REPORT)")

    def reset_speed_probe(self) -> None:
        """Measure the speed-up from now on (after a SIM_SPEEDUP change)."""
        self._speed_probe = (self.t_boot_s, time.monotonic()) if self.t_boot_s is not None else None

    def speed_ratio(self) -> float | None:
        """Autopilot seconds per wall second since the first ATTITUDE (its real speed-up)."""
        if self._speed_probe is None or self.t_boot_s is None:
            return None
        t0_ap, t0_wall = self._speed_probe
        dt = time.monotonic() - t0_wall
        return (self.t_boot_s - t0_ap) / dt if dt > 1.0 else None

    # ------------------------------------------------------------------ receive
    def _rx_loop(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._conn.recv_match(blocking=True, timeout=0.1)
            except (OSError, mavlink.MAVError):
                time.sleep(0.05)
                continue
            if msg is None:
                continue
            try:
                self._handle(msg)
            except (ValueError, TypeError, KeyError):
                continue

    def _handle(self, msg) -> None:
        mtype = msg.get_type()
        self.counts[mtype] = self.counts.get(mtype, 0) + 1
        if mtype == "ATTITUDE":
            self.t_boot_s = msg.time_boot_ms * 1e-3
            if self._speed_probe is None:
                self._speed_probe = (self.t_boot_s, time.monotonic())
        elif mtype == "HEARTBEAT":
            if msg.get_srcComponent() != 1 or msg.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER):
                return
            mode = mode_name(Autopilot.ARDUPILOT, decode_mode(Autopilot.ARDUPILOT, msg.custom_mode))
            if mode == "OTHER":
                mode = f"mode {msg.custom_mode}"
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if mode != self.mode or armed != self.armed:
                self.modes.append((self._now(), mode, armed))
            self.mode, self.armed = mode, armed
        elif mtype == "STATUSTEXT":
            self.statustexts.append((self._now(), int(msg.severity), str(msg.text)))
        elif mtype == "SYS_STATUS":
            if msg.onboard_control_sensors_present & MAV_SYS_STATUS_PREARM_CHECK:
                self.prearm_ok = bool(msg.onboard_control_sensors_health & MAV_SYS_STATUS_PREARM_CHECK)
        elif mtype in ("EKF_STATUS_REPORT", "UNKNOWN_193"):
            # ardupilotmega's message, outside the common dialect tland speaks: pymavlink keeps the
            # whole frame (10-byte MAVLink 2 header, then the payload: five floats and the uint16
            # flags, trailing zero bytes trimmed)
            if mtype == "EKF_STATUS_REPORT":
                self.ekf_flags = int(msg.flags)
            else:
                raw = bytes(msg.data)
                payload = raw[10:10 + raw[1]] + bytes(22) if raw[:1] == b"\xfd" else b""
                self.ekf_flags = int.from_bytes(payload[20:22], "little") if payload else 0
        elif mtype == "LOCAL_POSITION_NED":
            self.local_ned_m = (float(msg.x), float(msg.y), float(msg.z))
        elif mtype == "GPS_RAW_INT":
            self.gps_fix = int(msg.fix_type)
        elif mtype == "EXTENDED_SYS_STATE":
            self.landed_state = int(msg.landed_state)
        elif mtype == "PARAM_VALUE":
            self.params[msg.param_id] = float(msg.param_value)
        elif mtype == "SIM_STATE":
            self._on_sim_state(msg)

    def _now(self) -> float:
        return self.t_boot_s if self.t_boot_s is not None else 0.0

    def _on_sim_state(self, msg) -> None:
        # SIM_STATE's latitude and longitude are degE7 integers (1.1 cm and 0.7 cm steps here; its
        # float copies are worse): too coarse to measure a touchdown to the centimetre. The
        # horizontal truth is the start position (the SITL home, known exactly) plus the true
        # velocity integrated on the autopilot's clock (trapezoid, 50 Hz); the latitude and
        # longitude position is logged beside it as a cross-check.
        lat = msg.lat_int * 1e-7 if getattr(msg, "lat_int", 0) else msg.lat * 1e-7
        lon = msg.lon_int * 1e-7 if getattr(msg, "lon_int", 0) else msg.lon * 1e-7
        x_ll, y_ll, z = pad_frame(lat, lon, msg.alt, self.site)
        yaw_p = math.remainder(msg.yaw - math.radians(self.site.heading_deg), 2 * math.pi)
        t = self._now()
        h = math.radians(self.site.heading_deg)
        vx = msg.vn * math.cos(h) + msg.ve * math.sin(h)
        vy = -msg.vn * math.sin(h) + msg.ve * math.cos(h)
        if self._xy is None:
            self._xy = list(self._start_xy) if self._start_xy is not None else [x_ll, y_ll]
        elif self._prev is not None and t > self._prev[0]:
            dt = t - self._prev[0]
            self._xy[0] += 0.5 * (vx + self._prev[1]) * dt
            self._xy[1] += 0.5 * (vy + self._prev[2]) * dt
        self._prev = (t, vx, vy)
        x, y = self._xy
        tr = Truth(t_s=t, position_m=(x, y, z), velocity_ned_mps=(float(msg.vn), float(msg.ve), float(msg.vd)),
                   roll_rad=float(msg.roll), pitch_rad=float(msg.pitch), yaw_rad=yaw_p)
        self.truth = tr
        if self._truth_f is not None and t >= self._next_truth_t:
            self._next_truth_t = t + 0.1
            self._truth_f.write(json.dumps({
                "t_s": round(t, 3), "x_m": x, "y_m": y, "z_m": z, "vx_mps": vx, "vy_mps": vy, "vz_mps": float(msg.vd),
                "x_latlon_m": x_ll, "y_latlon_m": y_ll,
                "roll_rad": tr.roll_rad, "pitch_rad": tr.pitch_rad, "yaw_rad": yaw_p, "mode": self.mode,
                "armed": self.armed, "landed_state": self.landed_state, "ekf_ned_m": self.local_ned_m,
                "gps_fix": self.gps_fix}) + "\n")
            self._truth_f.flush()
        if self._feed is not None and t >= self._next_frame_t and self.t_boot_s is not None and not self.camera_paused:
            self._next_frame_t = t + 1.0 / self.camera_hz
            self._feed.publish(VehiclePose(x_m=x, y_m=y, z_m=z, roll_rad=tr.roll_rad, pitch_rad=tr.pitch_rad,
                                           yaw_rad=yaw_p), t_exposure_s=t)
            self.frames += 1


class TcpCutProxy:
    """TCP between tland (it connects to ``listen_port``) and the autopilot's port; ``cut(s)`` drops
    every byte both ways for ``s`` wall seconds, as a radio link out of range would."""

    def __init__(self, target_port: int, listen_port: int) -> None:
        self.target_port = target_port
        self.listen_port = listen_port
        self.url = f"tcp:127.0.0.1:{listen_port}"
        self._srv = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._srv.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._srv.bind(("127.0.0.1", listen_port))
        self._srv.listen(1)
        self._cut_until = 0.0
        self.cuts: list[tuple[float, float]] = []
        self._stop = threading.Event()
        threading.Thread(target=self._accept, daemon=True).start()

    def cut(self, seconds: float) -> None:
        self._cut_until = time.monotonic() + seconds
        self.cuts.append((time.monotonic(), seconds))

    @property
    def is_cut(self) -> bool:
        return time.monotonic() < self._cut_until

    def _accept(self) -> None:
        while not self._stop.is_set():
            try:
                a, _ = self._srv.accept()
            except OSError:
                return
            try:
                b = socket.create_connection(("127.0.0.1", self.target_port), timeout=5)
            except OSError:
                a.close()
                continue
            for src, dst in ((a, b), (b, a)):
                threading.Thread(target=self._pump, args=(src, dst), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket) -> None:
        try:
            while not self._stop.is_set():
                data = src.recv(65536)
                if not data:
                    break
                if not self.is_cut:
                    dst.sendall(data)
        except OSError:
            pass
        finally:
            for s in (src, dst):
                try:
                    s.close()
                except OSError:
                    pass

    def close(self) -> None:
        self._stop.set()
        self._srv.close()
