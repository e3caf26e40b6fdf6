"""PX4's ground truth -> camera frames: :class:`Px4Bridge`, the PX4 flavour of :class:`SitlBridge`.

It is a ground station on PX4's ground-station link (PX4 sends from 18570+N to 14550) and:

- sends a GCS HEARTBEAT at 1 Hz: PX4 v1.15 sends STATUSTEXT on a link only while a heartbeat of
  type MAV_TYPE_GCS comes in on it (an ONBOARD_CONTROLLER heartbeat is not enough; measured), so
  this is where the autopilot's own words are collected (chunks joined, PX4's trailing tab of a
  message it also sent as an event dropped);
- asks for HIL_STATE_QUATERNION (115, SIH's ground truth: vehicle_*_groundtruth) at 50 Hz and
  HIGHRES_IMU at 100 Hz. PX4 leaves HIL_STATE_QUATERNION's ``time_usec`` at 0, so a pose is stamped
  with the boot time of the latest HIGHRES_IMU on the same link (at most 10 ms older). Not ATTITUDE:
  PX4 sends none until its estimator has aligned, about 34 s after start;
- converts each truth to the pad frame from its latitude, longitude (degE7: 1.1 cm north, 0.7 cm
  east steps here) and altitude (mm), renders and publishes frames and writes truth rows in
  :class:`SitlBridge`'s form, with PX4's own estimate (LOCAL_POSITION_NED) beside it. Not from
  integrated velocity: PX4 truncates the truth velocity to whole cm/s (int16 from a float), a bias
  of up to 1 cm/s that integrates to decimetres in a flight;
- decodes PX4 modes (AUTO.LOITER, OFFBOARD, AUTO.PRECLAND, ...), reads the SYS_STATUS pre-arm bit
  from ``health`` alone (PX4 never sets it in ``present``), keeps HOME_POSITION, and sets
  parameters with PX4's byte-wise INT32 encoding.

``python -m sim.sitl.px4_bridge`` (inside a private network namespace) boots PX4 at a site and
prints, as JSON, where the truth puts the vehicle, when it became armable and the speed achieved.
"""

from __future__ import annotations

import argparse
import json
import math
import struct
import sys
import threading
import time
from pathlib import Path
from types import SimpleNamespace

from onboard.link._mav import mavlink
from onboard.link.modes import Autopilot, decode_mode, mode_name
from sim.render import VehiclePose
from sim.sitl.bridge import MAV_SYS_STATUS_PREARM_CHECK, BridgeError, SitlBridge, Truth, offset_latlon, pad_frame

MSG_HIL_STATE_QUATERNION = 115
MSG_HIGHRES_IMU = 105
MSG_SYS_STATUS = 1
MSG_EXTENDED_SYS_STATE = 245
MSG_HOME_POSITION = 242
MSG_LOCAL_POSITION_NED = 32
STREAMS_HZ = ((MSG_HIL_STATE_QUATERNION, 50.0), (MSG_HIGHRES_IMU, 100.0), (MSG_SYS_STATUS, 2.0),
              (MSG_EXTENDED_SYS_STATE, 5.0), (MSG_HOME_POSITION, 1.0), (MSG_LOCAL_POSITION_NED, 10.0))
# what px4-rc.mavlink streams on the GCS link at 20-50 Hz and nothing here reads: off, so the
# receive loop keeps up (ATTITUDE, ATTITUDE_QUATERNION, GLOBAL_POSITION_INT, LOCAL_POSITION_NED,
# POSITION_TARGET_LOCAL_NED, ATTITUDE_TARGET, SERVO_OUTPUT_RAW, RC_CHANNELS, OPTICAL_FLOW_RAD);
# LOCAL_POSITION_NED stays, at 10 Hz: PX4's own estimate beside the truth in the rows
GCS_STREAMS_OFF = (30, 31, 33, 85, 83, 36, 65, 106)
STATUSTEXT_CHUNK = 50
_INT_TYPES = {mavlink.MAV_PARAM_TYPE_UINT8: "<B", mavlink.MAV_PARAM_TYPE_INT8: "<b",
              mavlink.MAV_PARAM_TYPE_UINT16: "<H", mavlink.MAV_PARAM_TYPE_INT16: "<h",
              mavlink.MAV_PARAM_TYPE_UINT32: "<I", mavlink.MAV_PARAM_TYPE_INT32: "<i"}


def euler_from_quaternion(q) -> tuple[float, float, float]:
    """(roll, pitch, yaw) ZYX of ``q`` = (w, x, y, z), body FRD -> NED."""
    w, x, y, z = (float(v) for v in q)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def decode_param(value: float, ptype: int) -> float:
    """PARAM_VALUE's value as PX4 means it: integers travel byte-wise in the float's four bytes."""
    fmt = _INT_TYPES.get(ptype)
    if fmt is None:
        return float(value)
    raw = struct.pack("<f", value)
    return float(struct.unpack(fmt, raw[:struct.calcsize(fmt)])[0])


def encode_param(value: float, ptype: int) -> float:
    fmt = _INT_TYPES.get(ptype)
    if fmt is None:
        return float(value)
    raw = struct.pack(fmt, int(round(value))).ljust(4, b"\0")
    return struct.unpack("<f", raw)[0]


class Px4Bridge(SitlBridge):
    def __init__(self, url: str, **kw) -> None:
        super().__init__(url, **kw)
        self.home: tuple[float, float, float] | None = None
        """PX4's home (lat, lon, alt AMSL) from HOME_POSITION."""
        self.hil_states = 0
        self.px4_local: tuple[float, ...] | None = None
        """PX4's estimate (LOCAL_POSITION_NED x, y, z, vx, vy, vz), logged beside the truth."""
        self._param_types: dict[str, int] = {}
        self._tx_lock = threading.Lock()
        self._text_id: int | None = None
        self._text_parts: list[str] = []
        self._text_severity = 0
        self._hb_thread: threading.Thread | None = None
        self._render_thread: threading.Thread | None = None
        self._frame_pose: tuple[float, VehiclePose] | None = None
        self._frame_ready = threading.Event()
        self.frames_skipped = 0
        self._frames_f = None
        """Poses for a frame replaced by a newer one before the renderer took them."""
        self.gnss_spoof_ne_m: tuple[float, float] | None = None
        """Set (north, east metres): a second GNSS receiver (HIL_GPS, 5 Hz) reports the true position
        moved by this, with the true velocity, at a confident 0.5 m (:meth:`spoof_gnss`)."""
        self._next_spoof_t = 0.0
        self.spoofed_fixes = 0

    # ------------------------------------------------------------------ lifecycle
    def start(self, connect_timeout_s: float = 30.0) -> Px4Bridge:
        from onboard.link._mav import mavutil

        self._conn = mavutil.mavlink_connection(self.url, source_system=255, source_component=190)
        self._thread = threading.Thread(target=self._rx_loop, name="px4-bridge", daemon=True)
        self._thread.start()
        # udpin: nothing can be sent before PX4's first datagram tells us where it is
        self.wait(lambda: self.t_boot_s is not None or self.mode != "?", connect_timeout_s,
                  f"a first message from PX4 on {self.url}")
        self._hb_thread = threading.Thread(target=self._heartbeats, name="px4-bridge-hb", daemon=True)
        self._hb_thread.start()
        if self._feed is not None:
            self._render_thread = threading.Thread(target=self._render_loop, name="px4-bridge-render", daemon=True)
            self._render_thread.start()
        for msg_id, hz in STREAMS_HZ:
            self._set_interval(msg_id, 1e6 / hz)
        for msg_id in GCS_STREAMS_OFF:
            self._set_interval(msg_id, -1)
        self.wait(lambda: self.truth is not None, 30.0, "HIL_STATE_QUATERNION (SIH's ground truth)")
        return self

    def close(self) -> None:
        self._stop.set()
        for th in (self._hb_thread, self._render_thread):
            if th is not None:
                th.join(2.0)
        if self._frames_f is not None:
            self._frames_f.close()
        super().close()

    def _set_interval(self, msg_id: int, interval_us: float) -> None:
        with self._tx_lock:
            self._conn.mav.command_long_send(1, 1, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, interval_us,
                                             0, 0, 0, 0, 0)

    def _heartbeats(self) -> None:
        while not self._stop.wait(1.0 if self.t_boot_s is not None else 0.2):
            try:
                with self._tx_lock:
                    self._conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            except OSError:
                continue

    # ------------------------------------------------------------------ commands
    def set_param(self, name: str, value: float, timeout_s: float = 20.0) -> None:
        def request():
            with self._tx_lock:
                self._conn.mav.param_request_read_send(1, 1, name.encode(), -1)

        def send():
            ptype = self._param_types[name]
            with self._tx_lock:
                self._conn.mav.param_set_send(1, 1, name.encode(), encode_param(value, ptype), ptype)

        if name not in self._param_types:
            self.send_until(request, lambda: name in self._param_types, timeout_s,
                            f"PARAM_VALUE {name} (does PX4 have it?)")
        self.send_until(send, lambda: abs(self.params.get(name, math.nan) - value) < 1e-3, timeout_s,
                        f"PARAM_VALUE {name} = {value:g}")

    def command(self, command: int, *params: float) -> None:
        """A COMMAND_LONG to PX4 on this link (its ACK is not awaited: watch the state it changes)."""
        p = [float(v) for v in params] + [0.0] * (7 - len(params))
        with self._tx_lock:
            self._conn.mav.command_long_send(1, 1, command, 0, *p)

    def wait_armable(self, timeout_s: float, stable_s: float = 1.0) -> None:
        """PX4's pre-arm checks pass (the SYS_STATUS health bit) and stay passed for ``stable_s``
        wall seconds: on the ground they can drop again briefly after they first pass."""
        since: list[float] = []

        def ok() -> bool:
            if not self.prearm_ok:
                since.clear()
                return False
            if not since:
                since.append(time.monotonic())
            return time.monotonic() - since[0] >= stable_s

        self.wait(ok, timeout_s, f"PX4's pre-arm checks (SYS_STATUS pre-arm health bit, {stable_s:g} s stable)")

    # ------------------------------------------------------------------ receive
    def _handle(self, msg) -> None:
        mtype = msg.get_type()
        if mtype == "HIL_STATE_QUATERNION":
            self._on_hil_state(msg)
        elif mtype == "HIGHRES_IMU":
            t = msg.time_usec * 1e-6
            if self.t_boot_s is None or t > self.t_boot_s:
                self.t_boot_s = t
            if self._speed_probe is None:
                self._speed_probe = (self.t_boot_s, time.monotonic())
        elif mtype == "ATTITUDE":
            return  # its sample time is older than HIGHRES_IMU's: one clock only
        elif mtype == "HEARTBEAT":
            if (msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1
                    or msg.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER)):
                return
            fm = decode_mode(Autopilot.PX4, msg.custom_mode)
            mode = mode_name(Autopilot.PX4, fm)
            if mode == "OTHER":
                mode = f"mode {(msg.custom_mode >> 16) & 0xFF}.{(msg.custom_mode >> 24) & 0xFF}"
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            if mode != self.mode or armed != self.armed:
                self.modes.append((self._now(), mode, armed))
            self.mode, self.armed = mode, armed
        elif mtype == "STATUSTEXT":
            if msg.get_srcSystem() == 1:
                self._on_statustext(msg)
        elif mtype == "SYS_STATUS":
            # PX4 reports the pre-arm check in health only (never in present or enabled)
            self.prearm_ok = bool(msg.onboard_control_sensors_health & MAV_SYS_STATUS_PREARM_CHECK)
        elif mtype == "LOCAL_POSITION_NED":
            self.px4_local = (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)
        elif mtype == "HOME_POSITION":
            self.home = (msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3)
        elif mtype == "PARAM_VALUE":
            self._param_types[msg.param_id] = int(msg.param_type)
            self.params[msg.param_id] = decode_param(msg.param_value, int(msg.param_type))
        else:
            super()._handle(msg)

    def _on_statustext(self, msg) -> None:
        """PX4 cuts a long text into 50-character chunks with one ``id`` and rising ``chunk_seq``."""
        text = str(msg.text)
        if self._text_parts and (msg.id != self._text_id or msg.chunk_seq == 0):
            self._flush_text()
        self._text_id, self._text_severity = msg.id, int(msg.severity)
        self._text_parts.append(text)
        if len(text) < STATUSTEXT_CHUNK:
            self._flush_text()

    def _flush_text(self) -> None:
        text = "".join(self._text_parts).rstrip("\t")
        self._text_parts = []
        if text:
            self.statustexts.append((self._now(), self._text_severity, text))

    def _on_hil_state(self, msg) -> None:
        if self.t_boot_s is None or not any(msg.attitude_quaternion):
            return
        self.hil_states += 1
        t = self._now()
        roll, pitch, yaw = euler_from_quaternion(msg.attitude_quaternion)
        x, y, z = pad_frame(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3, self.site)
        hdg = math.radians(self.site.heading_deg)
        yaw_p = math.remainder(yaw - hdg, 2 * math.pi)
        vn, ve, vd = msg.vx * 0.01, msg.vy * 0.01, msg.vz * 0.01
        tr = Truth(t_s=t, position_m=(x, y, z), velocity_ned_mps=(vn, ve, vd), roll_rad=roll, pitch_rad=pitch,
                   yaw_rad=yaw_p)
        self.truth = tr
        if self._truth_f is not None and t >= self._next_truth_t:
            self._next_truth_t = t + 0.1
            self._truth_f.write(json.dumps({
                "t_s": round(t, 3), "x_m": x, "y_m": y, "z_m": z,
                "vx_mps": vn * math.cos(hdg) + ve * math.sin(hdg), "vy_mps": -vn * math.sin(hdg) + ve * math.cos(hdg),
                "vz_mps": vd, "roll_rad": roll, "pitch_rad": pitch, "yaw_rad": yaw_p, "mode": self.mode,
                "armed": self.armed, "landed_state": self.landed_state, "vn_mps": vn, "ve_mps": ve,
                "px4_local_ned": self.px4_local}) + "\n")
            self._truth_f.flush()
        if self.gnss_spoof_ne_m is not None and t >= self._next_spoof_t:
            self._next_spoof_t = t + 0.2
            self._send_spoofed_fix(msg)
        if self._feed is not None and t >= self._next_frame_t and not self.camera_paused:
            self._next_frame_t = t + 1.0 / self.camera_hz
            with self._lock:
                if self._frame_pose is not None:
                    self.frames_skipped += 1
                self._frame_pose = (t, VehiclePose(x_m=x, y_m=y, z_m=z, roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw_p))
            self._frame_ready.set()

    def spoof_gnss(self, north_m: float, east_m: float) -> None:
        """From now on a second GNSS receiver reports the vehicle ``north_m``, ``east_m`` from where it
        is, with a 3D fix at 0.5 m and the true velocity, 5 times a second: GNSS present but wrong.
        PX4 1.15's SIH GNSS simulator has no offset of its own, so the receiver is HIL_GPS, which PX4
        takes with MAV_USEHILGPS 1 from its own system id; switch SIH's off (SIM_GPS_USED 0) in the
        same step, so that the wrong one is the only receiver with a fix."""
        self.gnss_spoof_ne_m = (float(north_m), float(east_m))

    def _send_spoofed_fix(self, msg) -> None:
        lat, lon = offset_latlon(msg.lat * 1e-7, msg.lon * 1e-7, *self.gnss_spoof_ne_m)
        vn, ve, vd = msg.vx, msg.vy, msg.vz  # cm/s
        with self._tx_lock:
            mav = self._conn.mav
            own = mav.srcSystem
            mav.srcSystem = 1  # PX4 takes HIL_GPS from its own system id only (mavlink_receiver)
            try:
                mav.hil_gps_send(int(msg.time_usec), 3, round(lat * 1e7), round(lon * 1e7), int(msg.alt), 50, 80,
                                 int(math.hypot(vn, ve)), vn, ve, vd, int(math.degrees(math.atan2(ve, vn)) % 360 * 100),
                                 16)
            finally:
                mav.srcSystem = own
        self.spoofed_fixes += 1

    def _render_loop(self) -> None:
        """Frames are drawn here, not in the receive loop: a render takes tens of milliseconds, and
        a receive loop that falls behind PX4's UDP stream stamps every later frame seconds late."""
        while not self._stop.is_set():
            if not self._frame_ready.wait(0.1):
                continue
            with self._lock:
                job, self._frame_pose = self._frame_pose, None
                self._frame_ready.clear()
            if job is not None:
                self._feed.publish(job[1], t_exposure_s=job[0])
                self.frames += 1
                self._log_frame(*job)

    def _log_frame(self, t_s: float, pose: VehiclePose) -> None:
        """frames.jsonl beside the truth log: the true pose of every frame at its exposure (PX4's
        clock), to hold tland's ``--log-fixes`` against."""
        if self._truth_f is None:
            return
        if self._frames_f is None:
            self._frames_f = open(Path(self._truth_f.name).with_name("frames.jsonl"), "w")
        self._frames_f.write(json.dumps({"t_s": round(t_s, 4), "frame": self.frames - 1, "x_m": pose.x_m,
                                         "y_m": pose.y_m, "z_m": pose.z_m, "roll_rad": pose.roll_rad,
                                         "pitch_rad": pose.pitch_rad, "yaw_rad": pose.yaw_rad}) + "\n")


# ---------------------------------------------------------------------- probe
def probe(lat: float, lon: float, alt_m: float, speed: float, workdir, armable_timeout_s: float) -> dict:
    """Boot PX4 at (lat, lon, alt), wait until armable, arm and disarm; where the truth is, how
    long it took, what PX4 said."""
    from sim.sitl.px4 import Px4Sitl

    site = SimpleNamespace(lat_deg=lat, lon_deg=lon, alt_m=alt_m, heading_deg=0.0)
    t0 = time.monotonic()
    with Px4Sitl(workdir, home=(lat, lon, alt_m), speed=speed) as px4:
        bridge = Px4Bridge(px4.gcs_url, pad_info=SimpleNamespace(site=site)).start()
        try:
            t_truth = time.monotonic() - t0
            out: dict = {"instance": px4.instance, "offboard_url": px4.offboard_url}
            try:
                bridge.wait_armable(armable_timeout_s)
                out["armable"] = True
            except BridgeError as exc:
                out["armable"], out["error"] = False, str(exc)
            t_arm = time.monotonic() - t0
            t_boot_armable = bridge.t_boot_s
            out["armed_and_disarmed"] = False
            if out["armable"]:
                try:
                    bridge.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1)
                    bridge.wait(lambda: bridge.armed, 10.0, "armed after MAV_CMD_COMPONENT_ARM_DISARM")
                    bridge.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0)
                    bridge.wait(lambda: not bridge.armed, 10.0, "disarmed after MAV_CMD_COMPONENT_ARM_DISARM")
                    bridge.wait(lambda: len(bridge.statustexts) >= 2 and "isarm" in bridge.statustexts[-1][2], 5.0,
                                "PX4's STATUSTEXT about the disarm")
                    out["armed_and_disarmed"] = True
                except BridgeError as exc:
                    out["error"] = str(exc)
            tr = bridge.truth
            out.update({
                "truth_pad_frame_m": [round(v, 3) for v in tr.position_m],
                "truth_yaw_deg": round(math.degrees(tr.yaw_rad), 2),
                "home": bridge.home,
                "home_pad_frame_m": ([round(v, 3) for v in pad_frame(*bridge.home, site)] if bridge.home else None),
                "wall_to_truth_s": round(t_truth, 2), "wall_to_armable_s": round(t_arm, 2),
                "boot_s_at_armable": t_boot_armable, "speed": speed,
                "achieved_speed": round(bridge.speed_ratio() or float("nan"), 3),
                "hil_states": bridge.hil_states,
                "params": {n: px4.get_param(n) for n in ("SIH_LOC_LAT0", "SIH_LOC_LON0", "SIH_LOC_H0", "MAV_SYS_ID")},
                "statustexts": [t for _, _, t in bridge.statustexts], "modes": bridge.modes,
            })
            return out
        finally:
            bridge.close()


def main(argv: list[str] | None = None) -> int:
    import tempfile
    from pathlib import Path

    from sim.sitl.flight import in_private_netns, netns_command

    p = argparse.ArgumentParser(prog="python -m sim.sitl.px4_bridge", description=probe.__doc__)
    p.add_argument("--lat", type=float, default=48.0803)
    p.add_argument("--lon", type=float, default=11.6380)
    p.add_argument("--alt", type=float, default=520.0)
    p.add_argument("--speed", type=float, default=1.0, help="PX4_SIM_SPEED_FACTOR")
    p.add_argument("--timeout", type=float, default=120.0, help="wall seconds to wait for armable")
    p.add_argument("--workdir")
    a = p.parse_args(argv)
    if not in_private_netns():
        import subprocess

        return subprocess.call(netns_command([sys.executable, "-m", "sim.sitl.px4_bridge", *(argv or sys.argv[1:])]))
    workdir = Path(a.workdir) if a.workdir else Path(tempfile.mkdtemp(prefix="tland-px4-probe-"))
    print(json.dumps(probe(a.lat, a.lon, a.alt, a.speed, workdir / "px4", a.timeout)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
