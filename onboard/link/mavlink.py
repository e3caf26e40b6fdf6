"""The MAVLink link to the flight controller (pymavlink), for PX4 and ArduPilot.

    link = MavLink("udpout:127.0.0.1:14550", clock=ScaledClock())   # or udp:, tcp:, serial:/dev/ttyACM0:921600
    link.start(); link.wait_heartbeat(timeout_s=5)
    link.set_mode(FlightMode.OFFBOARD)     # PX4 OFFBOARD / ArduPilot GUIDED, raises CommandRejectedError
    link.arm(); link.send_velocity_ned((0, 0, -1.0), yaw_rad=0.0)   # stream at >= 10 Hz
    tel = link.telemetry()                 # latest attitude, IMU, distance, local position, landed state

One receive thread decodes what the autopilot sends into :class:`Telemetry`; one send thread keeps
the companion HEARTBEAT (1 Hz) and TIMESYNC requests going. Everything is on the given clock, so a
simulated flight controller and this link agree on rates at any ``--speed``.

Link health: :attr:`state` is CONNECTING until the first autopilot heartbeat, OK while heartbeats
arrive within ``heartbeat_timeout_s``, LOST after that (and OK again when they come back). Every
transition, every rejected command and every STATUSTEXT is kept as a :class:`LinkEvent` for the
caller to report (:meth:`drain_events`); nothing is dropped silently.
"""

from __future__ import annotations

import enum
import logging
import math
import re
import threading
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from onboard.link import messages as msgs
from onboard.link._mav import mavlink, mavutil
from onboard.link.clock import Clock
from onboard.link.errors import CommandRejectedError, CommandTimeoutError, LinkConnectError, LinkLostError
from onboard.link.modes import Autopilot, FlightMode, autopilot_of, decode_mode, encode_mode, mode_name
from onboard.link.timesync import TimeSync

log = logging.getLogger("tland.link")

MAV_COMP_ID_ONBOARD_COMPUTER = 191
DEFAULT_HEARTBEAT_TIMEOUT_S = 3.0  # three missed 1 Hz heartbeats
_URL = re.compile(r"^(udp|udpin|udpout|tcp|tcpin|serial):(.+)$")


class LinkState(enum.Enum):
    CONNECTING = "connecting"
    OK = "ok"
    LOST = "lost"


class LandedState(enum.Enum):
    UNDEFINED = 0
    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


@dataclass(frozen=True)
class LinkEvent:
    t_s: float
    kind: str  # "link", "command", "statustext", "mode"
    message: str


@dataclass(frozen=True, kw_only=True)
class Attitude:
    t_s: float
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rates_rps: tuple[float, float, float]


@dataclass(frozen=True, kw_only=True)
class Imu:
    t_s: float
    accel_b_mps2: np.ndarray
    gyro_b_rps: np.ndarray


@dataclass(frozen=True, kw_only=True)
class Distance:
    t_s: float
    distance_m: float
    min_m: float
    max_m: float
    orientation: int
    signal_quality: int

    @property
    def valid(self) -> bool:
        return self.min_m <= self.distance_m <= self.max_m and self.signal_quality != 1


@dataclass(frozen=True, kw_only=True)
class LocalPosition:
    t_s: float
    position_ned_m: np.ndarray
    velocity_ned_mps: np.ndarray


@dataclass(frozen=True, kw_only=True)
class Telemetry:
    """The latest of everything, times on the local clock (converted through TIMESYNC)."""

    autopilot: Autopilot | None = None
    heartbeat_t_s: float | None = None
    armed: bool = False
    mode: FlightMode = FlightMode.OTHER
    custom_mode: int = 0
    system_status: int = 0
    landed: LandedState = LandedState.UNDEFINED
    attitude: Attitude | None = None
    imu: Imu | None = None
    distance: Distance | None = None
    local_position: LocalPosition | None = None
    home_amsl_m: float | None = None
    """Home altitude above mean sea level (HOME_POSITION), None until the autopilot reported it."""
    counts: dict[str, int] = field(default_factory=dict)


def check_url(url: str) -> str:
    """Accept ``udp:``/``udpin:``/``udpout:``/``tcp:``/``tcpin:HOST:PORT`` and ``serial:DEV[:BAUD]`` or a device path."""
    if url.startswith("/dev/") or url.startswith("COM"):
        return url
    m = _URL.match(url)
    if not m:
        raise LinkConnectError(f"MAVLink URL {url!r}: expected udp:|udpin:|udpout:|tcp:|tcpin:HOST:PORT or serial:DEVICE[:BAUD]")
    scheme, rest = m.groups()
    if scheme != "serial":
        host, _, port = rest.rpartition(":")
        if not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise LinkConnectError(f"MAVLink URL {url!r}: expected {scheme}:HOST:PORT")
    return url


class MavLink:
    def __init__(self, url: str, *, clock: Clock, autopilot: Autopilot | None = None,
                 heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S, source_system: int = 1,
                 source_component: int = MAV_COMP_ID_ONBOARD_COMPUTER, timesync_period_s: float = 1.0,
                 sleep: Callable[[float], None] | None = None) -> None:
        self.url = check_url(url)
        self._clock = clock
        self._sleep = sleep or getattr(clock, "sleep", None) or (lambda s: threading.Event().wait(s))
        self._expected_ap = autopilot
        self.heartbeat_timeout_s = heartbeat_timeout_s
        self._timesync_period_s = timesync_period_s
        self._src = (source_system, source_component)
        try:
            if self.url.startswith("serial:"):
                dev, _, baud = self.url[len("serial:"):].partition(":")
                self._conn = mavutil.mavlink_connection(dev, baud=int(baud or 921600), source_system=source_system,
                                                        source_component=source_component)
            else:
                self._conn = mavutil.mavlink_connection(self.url, source_system=source_system,
                                                        source_component=source_component, autoreconnect=True)
        except (OSError, ValueError) as exc:
            raise LinkConnectError(f"cannot open MAVLink {url}: {exc}") from exc
        self._conn.mav.srcSystem, self._conn.mav.srcComponent = source_system, source_component
        self.target = (1, 1)
        self.timesync = TimeSync()
        self._tel = Telemetry()
        self._lock = threading.Lock()
        self._send_lock = threading.Lock()
        self._acks: dict[int, tuple[threading.Event, list[int]]] = {}
        self._events: deque[LinkEvent] = deque(maxlen=500)
        self._state = LinkState.CONNECTING
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._listeners: list[Callable[[object], None]] = []
        self.sent_counts: dict[str, int] = {}

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> MavLink:
        for name, fn in (("mavlink-rx", self._rx_loop), ("mavlink-tx", self._tx_loop)):
            t = threading.Thread(target=fn, name=name, daemon=True)
            t.start()
            self._threads.append(t)
        return self

    def close(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        try:
            self._conn.close()
        except OSError:
            pass

    def __enter__(self) -> MavLink:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.close()

    def add_listener(self, fn: Callable[[object], None]) -> None:
        """``fn(msg)`` for every decoded message, on the receive thread (keep it short)."""
        self._listeners.append(fn)

    # ------------------------------------------------------------------ state
    @property
    def autopilot(self) -> Autopilot | None:
        return self._tel.autopilot

    @property
    def state(self) -> LinkState:
        self._update_state()
        return self._state

    def telemetry(self) -> Telemetry:
        with self._lock:
            return self._tel

    def drain_events(self) -> list[LinkEvent]:
        out = []
        while self._events:
            out.append(self._events.popleft())
        return out

    def _event(self, kind: str, message: str) -> None:
        self._events.append(LinkEvent(self._clock(), kind, message))
        log.info("%s: %s", kind, message)

    def _update_state(self) -> None:
        hb = self._tel.heartbeat_t_s
        if hb is None:
            return
        age = self._clock() - hb
        if self._state is not LinkState.LOST and age > self.heartbeat_timeout_s:
            self._state = LinkState.LOST
            self._event("link", f"link lost: no heartbeat for {age:.1f} s")
        elif self._state is not LinkState.OK and age <= self.heartbeat_timeout_s:
            was = self._state
            self._state = LinkState.OK
            self._event("link", "link up" if was is LinkState.CONNECTING else "link restored")

    def wait_heartbeat(self, timeout_s: float = 10.0) -> Telemetry:
        t_end = self._clock() + timeout_s
        while self._clock() < t_end:
            if self._tel.heartbeat_t_s is not None:
                self._update_state()
                return self.telemetry()
            self._sleep(0.02)
        raise LinkLostError(f"no heartbeat from a flight controller on {self.url} within {timeout_s:.1f} s")

    def require_link(self) -> None:
        if self.state is not LinkState.OK:
            raise LinkLostError(f"flight controller link is {self.state.value}")

    # ------------------------------------------------------------------ receive
    def _rx_loop(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self._conn.recv_match(blocking=True, timeout=0.05)
            except (OSError, mavlink.MAVError) as exc:
                self._event("link", f"receive error: {exc}")
                self._stop.wait(0.1)
                continue
            if msg is None:
                self._update_state()
                continue
            try:
                self._handle(msg)
            except (ValueError, TypeError, KeyError) as exc:  # a malformed field must not kill the thread
                self._event("link", f"could not use {msg.get_type()}: {exc}")

    def _ap_time_s(self, ms: int | None = None, us: int | None = None) -> float:
        ap_s = ms * 1e-3 if ms is not None else (us or 0) * 1e-6
        self.timesync.observe_boot_time(int(ap_s * 1e9), int(self._clock() * 1e9))
        return self.timesync.to_local_s(ap_s)

    def _handle(self, msg: object) -> None:
        mtype = msg.get_type()
        if mtype == "BAD_DATA":
            return
        now = self._clock()
        upd: dict[str, object] = {}
        if mtype == "HEARTBEAT":
            ap = autopilot_of(msg.autopilot)
            if ap is None or msg.type in (mavlink.MAV_TYPE_GCS, mavlink.MAV_TYPE_ONBOARD_CONTROLLER):
                return
            if self._expected_ap is not None and ap is not self._expected_ap:
                self._event("link", f"expected {self._expected_ap.value}, flight controller reports {ap.value}")
            self.target = (msg.get_srcSystem(), msg.get_srcComponent())
            mode = decode_mode(ap, msg.custom_mode)
            armed = bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
            old = self._tel
            if old.heartbeat_t_s is None or old.mode is not mode or old.armed != armed:
                self._event("mode", f"{mode_name(ap, mode)} {'armed' if armed else 'disarmed'}")
            upd = dict(autopilot=ap, heartbeat_t_s=now, armed=armed, mode=mode, custom_mode=msg.custom_mode,
                       system_status=msg.system_status)
        elif mtype == "ATTITUDE":
            upd = dict(attitude=Attitude(t_s=self._ap_time_s(ms=msg.time_boot_ms), roll_rad=msg.roll, pitch_rad=msg.pitch,
                                         yaw_rad=msg.yaw, rates_rps=(msg.rollspeed, msg.pitchspeed, msg.yawspeed)))
        elif mtype == "HIGHRES_IMU":
            upd = dict(imu=Imu(t_s=self._ap_time_s(us=msg.time_usec),
                               accel_b_mps2=np.array([msg.xacc, msg.yacc, msg.zacc]),
                               gyro_b_rps=np.array([msg.xgyro, msg.ygyro, msg.zgyro])))
        elif mtype == "SCALED_IMU":
            g = 9.80665e-3  # mG -> m/s^2
            upd = dict(imu=Imu(t_s=self._ap_time_s(ms=msg.time_boot_ms),
                               accel_b_mps2=np.array([msg.xacc, msg.yacc, msg.zacc]) * g,
                               gyro_b_rps=np.array([msg.xgyro, msg.ygyro, msg.zgyro]) * 1e-3))
        elif mtype == "DISTANCE_SENSOR":
            if msg.orientation != mavlink.MAV_SENSOR_ROTATION_PITCH_270:
                return  # only a downward rangefinder is an altimeter
            upd = dict(distance=Distance(t_s=self._ap_time_s(ms=msg.time_boot_ms), distance_m=msg.current_distance * 0.01,
                                         min_m=msg.min_distance * 0.01, max_m=msg.max_distance * 0.01,
                                         orientation=msg.orientation, signal_quality=msg.signal_quality))
        elif mtype == "LOCAL_POSITION_NED":
            upd = dict(local_position=LocalPosition(t_s=self._ap_time_s(ms=msg.time_boot_ms),
                                                    position_ned_m=np.array([msg.x, msg.y, msg.z]),
                                                    velocity_ned_mps=np.array([msg.vx, msg.vy, msg.vz])))
        elif mtype == "HOME_POSITION":
            upd = dict(home_amsl_m=msg.altitude * 1e-3)  # mm AMSL
        elif mtype == "EXTENDED_SYS_STATE":
            try:
                upd = dict(landed=LandedState(msg.landed_state))
            except ValueError:
                upd = dict(landed=LandedState.UNDEFINED)
        elif mtype == "COMMAND_ACK":
            pending = self._acks.get(msg.command)
            if pending is not None and msg.result != mavlink.MAV_RESULT_IN_PROGRESS:
                pending[1].append(msg.result)
                pending[0].set()
        elif mtype == "TIMESYNC":
            now_ns = int(now * 1e9)
            if msg.tc1 == 0:
                self._send(self._conn.mav.timesync_encode(now_ns, msg.ts1))
            else:
                self.timesync.on_reply(msg.tc1, msg.ts1, now_ns)
        elif mtype == "STATUSTEXT":
            self._event("statustext", str(msg.text))
        with self._lock:
            counts = dict(self._tel.counts)
            counts[mtype] = counts.get(mtype, 0) + 1
            self._tel = replace(self._tel, counts=counts, **upd)
        if mtype == "HEARTBEAT":
            self._update_state()
        for fn in self._listeners:
            fn(msg)

    # ------------------------------------------------------------------ send
    def _send(self, msg: object) -> None:
        with self._send_lock:
            try:
                self._conn.mav.send(msg)
            except OSError as exc:
                self._event("link", f"send failed: {exc}")
                return
        name = msg.get_type()
        self.sent_counts[name] = self.sent_counts.get(name, 0) + 1

    def _tx_loop(self) -> None:
        next_hb = next_ts = self._clock()
        while not self._stop.is_set():
            now = self._clock()
            if now >= next_hb:
                self._send(msgs.companion_heartbeat())
                next_hb = now + 1.0
            if now >= next_ts:
                ns = self.timesync.request(int(now * 1e9))
                self._send(self._conn.mav.timesync_encode(0, ns))
                next_ts = now + self._timesync_period_s
            self._update_state()
            self._sleep(0.05)

    def time_boot_ms(self) -> int:
        return max(0, int(self.timesync.to_autopilot_s(self._clock()) * 1000))

    def autopilot_usec(self, local_t_s: float) -> int:
        return max(0, int(self.timesync.to_autopilot_s(local_t_s) * 1e6))

    def send_velocity_ned(self, velocity_ned_mps: Sequence[float], *, yaw_rad: float | None = None,
                          yaw_rate_rps: float | None = None) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED velocity setpoint (stream these at >= 10 Hz)."""
        self._send(msgs.velocity_setpoint(time_boot_ms=self.time_boot_ms(), target_system=self.target[0],
                                          target_component=self.target[1], velocity_ned_mps=velocity_ned_mps,
                                          yaw_rad=yaw_rad, yaw_rate_rps=yaw_rate_rps))

    def send_landing_target(self, *, t_exposure_s: float, target_rel_body_frd_m: Sequence[float] | None = None,
                            target_local_ned_m: Sequence[float] | None = None,
                            vehicle_local_ned_m: Sequence[float] | None = None) -> None:
        ap = self.autopilot or self._expected_ap
        if ap is None:
            raise LinkLostError("autopilot flavour unknown: no heartbeat yet")
        self._send(msgs.landing_target(ap, time_usec=self.autopilot_usec(t_exposure_s),
                                       target_rel_body_frd_m=target_rel_body_frd_m,
                                       target_local_ned_m=target_local_ned_m, vehicle_local_ned_m=vehicle_local_ned_m))

    def send_vision_position(self, *, t_exposure_s: float, position_m: Sequence[float], roll_rad: float,
                             pitch_rad: float, yaw_rad: float, cov6: np.ndarray | None = None) -> None:
        self._send(msgs.vision_position_estimate(usec=self.autopilot_usec(t_exposure_s), position_m=position_m,
                                                 roll_rad=roll_rad, pitch_rad=pitch_rad, yaw_rad=yaw_rad, cov6=cov6))

    # ------------------------------------------------------------------ commands
    def command(self, command: int, params: Sequence[float] = (), *, timeout_s: float = 1.0, retries: int = 3) -> None:
        """COMMAND_LONG and wait for its COMMAND_ACK; raise unless MAV_RESULT_ACCEPTED."""
        name = msgs.command_name(command)
        self.require_link()
        ev, results = threading.Event(), []
        self._acks[command] = (ev, results)
        try:
            for attempt in range(retries):
                self._send(msgs.command_long(target_system=self.target[0], target_component=self.target[1],
                                             command=command, params=params, confirmation=attempt))
                t_end = self._clock() + timeout_s
                while self._clock() < t_end:
                    if ev.is_set():
                        break
                    self._sleep(0.01)
                if ev.is_set():
                    result = results[-1]
                    if result != mavlink.MAV_RESULT_ACCEPTED:
                        self._event("command", f"{name} rejected: {msgs.result_name(result)}")
                        raise CommandRejectedError(name, msgs.result_name(result))
                    return
            self._event("command", f"{name}: no acknowledgement")
            raise CommandTimeoutError(name, retries)
        finally:
            self._acks.pop(command, None)

    def arm(self, force: bool = False) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1.0, 21196.0 if force else 0.0])

    def disarm(self, force: bool = False) -> None:
        self.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [0.0, 21196.0 if force else 0.0])

    def set_mode(self, mode: FlightMode) -> None:
        ap = self.autopilot or self._expected_ap
        if ap is None:
            raise LinkLostError("autopilot flavour unknown: no heartbeat yet")
        _, main, sub = encode_mode(ap, mode)
        self.command(mavlink.MAV_CMD_DO_SET_MODE, [float(mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)])

    def takeoff(self, altitude_m: float, *, home_amsl_m: float | None = None, home_wait_s: float = 1.0) -> float:
        """MAV_CMD_NAV_TAKEOFF to ``altitude_m`` above home; returns the param7 it sent.

        ArduPilot (GUIDED) reads param7 as metres above home. PX4 reads it as metres above mean sea
        level: home's altitude comes from ``home_amsl_m`` or HOME_POSITION (asked for with
        MAV_CMD_REQUEST_MESSAGE and awaited ``home_wait_s`` when none has come). Without a home (no
        global position: GNSS denied) PX4 gets NaN and climbs to its MIS_TAKEOFF_ALT instead."""
        rel = float(altitude_m)
        if self.autopilot is not Autopilot.PX4:
            alt = rel
        else:
            home = home_amsl_m if home_amsl_m is not None else self._home_amsl(home_wait_s)
            alt = rel + home if home is not None else math.nan
            if home is None:
                self._event("command", "no HOME_POSITION from PX4: takeoff altitude NaN (PX4 uses MIS_TAKEOFF_ALT)")
        self.command(mavlink.MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, math.nan, math.nan, math.nan, alt])
        return alt

    def _home_amsl(self, wait_s: float) -> float | None:
        home = self.telemetry().home_amsl_m
        if home is not None or wait_s <= 0:
            return home
        try:
            self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, [float(mavlink.MAVLINK_MSG_ID_HOME_POSITION)], retries=1)
        except (CommandRejectedError, CommandTimeoutError):
            return None
        t_end = self._clock() + wait_s
        while self._clock() < t_end:
            home = self.telemetry().home_amsl_m
            if home is not None:
                return home
            self._sleep(0.02)
        return None

    def land(self) -> None:
        self.command(mavlink.MAV_CMD_NAV_LAND, [0.0, 0.0, 0.0, math.nan, math.nan, math.nan, 0.0])

    def wait_for(self, predicate: Callable[[Telemetry], bool], timeout_s: float) -> Telemetry:
        t_end = self._clock() + timeout_s
        while self._clock() < t_end:
            tel = self.telemetry()
            if predicate(tel):
                return tel
            self._sleep(0.02)
        raise TimeoutError(f"condition not reached within {timeout_s:.1f} s")
