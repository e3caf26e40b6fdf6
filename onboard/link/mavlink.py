"""The MAVLink link to the flight controller (pymavlink), for PX4 and ArduPilot.

    link = MavLink("udpout:127.0.0.1:14550", clock=ScaledClock())   # or udp:, tcp:, serial:/dev/ttyACM0:921600
    link.start(); link.wait_heartbeat(timeout_s=5)
    link.request_streams(distance=True)    # ask for every message tland uses, at its rate
    link.wait_streams(("ATTITUDE", "IMU", "EXTENDED_SYS_STATE"), timeout_s=5.0)   # or StreamTimeoutError
    link.add_imu_listener(on_imu); link.add_attitude_listener(on_attitude)    # decoded, local clock
    link.set_mode(FlightMode.OFFBOARD)     # PX4 OFFBOARD / ArduPilot GUIDED, raises CommandRejectedError
    link.wait_armable(timeout_s=60); link.arm()
    link.send_velocity_ned((0, 0, -1.0), yaw_rad=0.0)   # stream at >= 10 Hz
    tel = link.telemetry()                 # latest attitude, IMU, distance, positions, landed/armed, SYS_STATUS
    link.wait_landed(timeout_s=30); link.disarm_when_landed(timeout_s=10)

One receive thread decodes what the autopilot sends into :class:`Telemetry`; one send thread keeps
the companion HEARTBEAT (1 Hz) and TIMESYNC requests going. Everything is on the given clock, so a
simulated flight controller and this link agree on rates at any ``--speed``.

Telemetry is asked for, never assumed (:meth:`MavLink.request_streams`): MAV_CMD_SET_MESSAGE_INTERVAL
per message, REQUEST_DATA_STREAM for the message's group when that is refused or unanswered
(``messages.stream_plan`` lists what and how fast). ArduCopter streams nothing on its TCP/serial
links until asked and sends EXTENDED_SYS_STATE only when asked for by id; PX4's offboard link
streams a default set but not ATTITUDE. :meth:`MavLink.wait_streams` says which never came.

The IMU comes from ONE source, the best that arrives (HIGHRES_IMU > RAW_IMU = SCALED_IMU >
SCALED_IMU2 > SCALED_IMU3; a worse one only when the chosen one has been silent for
``IMU_STALE_S``); two IMUs are never mixed into one stream. RAW_IMU is used only from ArduPilot,
which scales it like SCALED_IMU (mG, mrad/s). A sample with zero acceleration on all axes is no
sample (ArduCopter SITL sends SCALED_IMU3 all zero when there is no third IMU).

Landed and armed state are what the autopilot says: EXTENDED_SYS_STATE ``landed_state`` and the
HEARTBEAT armed flag; ready-to-arm is the SYS_STATUS pre-arm bit (MAV_SYS_STATUS_PREARM_CHECK).
Every wait has a timeout and a :class:`~onboard.link.errors.WaitTimeoutError` that says what it
waited for and the last value seen.

Link health: :attr:`state` is CONNECTING until the first autopilot heartbeat, OK while heartbeats
arrive within ``heartbeat_timeout_s``, LOST after that (and OK again when they come back, when the
streams are asked for again in case the autopilot rebooted). Every transition, every rejected
command and every STATUSTEXT (with its severity) is kept as a :class:`LinkEvent` for the caller to
report (:meth:`drain_events`; the STATUSTEXTs also in :meth:`statustexts`); nothing is dropped silently.
"""

from __future__ import annotations

import enum
import logging
import math
import threading
from collections import deque
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from onboard.link import messages as msgs
from onboard.link._mav import mavlink, mavutil
from onboard.link.clock import Clock
from onboard.link.errors import (
    CommandRejectedError,
    CommandTimeoutError,
    DisarmTimeoutError,
    LandedTimeoutError,
    LinkConnectError,
    LinkLostError,
    NotArmableError,
    StreamTimeoutError,
)
from onboard.link.modes import Autopilot, FlightMode, autopilot_of, decode_mode, encode_mode, mode_name
from onboard.link.timesync import TimeSync
from onboard.link.url import check_url, prepare_url  # noqa: F401 - check_url is re-exported

log = logging.getLogger("tland.link")

MAV_COMP_ID_ONBOARD_COMPUTER = 191
DEFAULT_HEARTBEAT_TIMEOUT_S = 3.0  # three missed 1 Hz heartbeats
IMU_STALE_S = 0.5
"""An IMU source silent this long may be replaced by a worse one that is still arriving."""
IMU_PRIORITY = {"HIGHRES_IMU": 0, "RAW_IMU": 1, "SCALED_IMU": 1, "SCALED_IMU2": 2, "SCALED_IMU3": 3}
"""Lower is better. RAW_IMU and SCALED_IMU are the same IMU 0 on ArduPilot."""
IMU = "IMU"
"""The name :meth:`MavLink.wait_streams` takes for "an IMU, whichever message carries it"."""
DEFAULT_REQUIRED = ("ATTITUDE", IMU, "EXTENDED_SYS_STATE")
_MG_TO_MPS2 = 9.80665e-3
_NOT_YET = frozenset({mavlink.MAV_RESULT_FAILED, mavlink.MAV_RESULT_TEMPORARILY_REJECTED, mavlink.MAV_RESULT_DENIED})
"""Disarm answers that mean "not yet": ArduCopter FAILED until its land detector agrees, PX4 DENIED
("Disarming denied: not landed"), TEMPORARILY_REJECTED for a busy autopilot."""
_PREARM_PREFIXES = ("prearm", "arm:", "preflight", "arming denied", "arming refused")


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
    kind: str  # "link", "command", "statustext", "mode", "streams"
    message: str
    severity: int | None = None
    """MAV_SEVERITY of a STATUSTEXT (0 EMERGENCY .. 7 DEBUG), None for the link's own events."""


@dataclass(frozen=True)
class StatusText:
    """One STATUSTEXT from the autopilot (chunks joined), time on the local clock."""

    t_s: float
    severity: int
    text: str

    @property
    def severity_name(self) -> str:
        return msgs.severity_name(self.severity)


@dataclass(frozen=True)
class StreamStatus:
    """How one message was asked for (:meth:`MavLink.request_streams`)."""

    message: str
    """The message that will come (the alternate, when the first choice was refused)."""
    rate_hz: float
    how: str
    """e.g. "SET_MESSAGE_INTERVAL accepted", "SET_MESSAGE_INTERVAL MAV_RESULT_DENIED; REQUEST_DATA_STREAM EXTRA1 at 50 Hz"."""
    accepted: bool
    """The autopilot acknowledged the request (REQUEST_DATA_STREAM has no acknowledgement: False)."""
    t_s: float
    """When it was asked (local clock)."""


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
    source: str = ""
    """The message it came in (HIGHRES_IMU, RAW_IMU, SCALED_IMU, SCALED_IMU2, SCALED_IMU3)."""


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
class GlobalPosition:
    t_s: float
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    relative_alt_m: float
    velocity_ned_mps: np.ndarray


@dataclass(frozen=True, kw_only=True)
class SysStatus:
    t_s: float
    present: int
    enabled: int
    health: int
    reports_prearm: bool = True
    """The autopilot reports MAV_SYS_STATUS_PREARM_CHECK: ArduPilot sets it in ``present`` and
    ``health``; PX4 (v1.15, measured) only in ``health``, so PX4 counts as reporting it; any other
    autopilot only with the bit in ``present`` (or once it was seen set)."""

    @property
    def prearm_ok(self) -> bool | None:
        """The pre-arm check passed (True/False), or None when the autopilot does not report it."""
        if not self.reports_prearm:
            return None
        return bool(self.health & mavlink.MAV_SYS_STATUS_PREARM_CHECK)


@dataclass(frozen=True)
class Disarmed:
    """How :meth:`MavLink.disarm_when_landed` ended."""

    by_autopilot: bool
    """The HEARTBEAT showed it disarmed before an accepted command (ArduPilot's LAND, PX4's auto-disarm)."""
    attempts: int
    waited_s: float
    results: tuple[str, ...]
    """The MAV_RESULT of every attempt, in order."""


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
    landed_t_s: float | None = None
    """When the last EXTENDED_SYS_STATE came (None: never; ``landed`` is then UNDEFINED)."""
    attitude: Attitude | None = None
    imu: Imu | None = None
    distance: Distance | None = None
    local_position: LocalPosition | None = None
    global_position: GlobalPosition | None = None
    sys_status: SysStatus | None = None
    home_amsl_m: float | None = None
    """Home altitude above mean sea level (HOME_POSITION), None until the autopilot reported it."""
    counts: dict[str, int] = field(default_factory=dict)
    first_t_s: dict[str, float] = field(default_factory=dict)
    """When each message type first arrived (local clock)."""


class MavLink:
    def __init__(self, url: str, *, clock: Clock, autopilot: Autopilot | None = None,
                 heartbeat_timeout_s: float = DEFAULT_HEARTBEAT_TIMEOUT_S, source_system: int = 1,
                 source_component: int = MAV_COMP_ID_ONBOARD_COMPUTER, timesync_period_s: float = 1.0,
                 sleep: Callable[[float], None] | None = None) -> None:
        self.url = prepare_url(url)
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
        self._imu_listeners: list[Callable[[Imu], None]] = []
        self._att_listeners: list[Callable[[Attitude], None]] = []
        self._imu_source: str | None = None
        self._imu_source_t: float = -math.inf
        self._imu_ignored: dict[str, int] = {}
        self._statustexts: deque[StatusText] = deque(maxlen=2000)
        self._chunks: dict[int, list[str]] = {}
        self._streams: dict[str, StreamStatus] = {}
        self._requested: tuple[msgs.StreamRequest, ...] = ()
        self._data_streams: dict[int, float] = {}
        self._resend_streams = False
        self._prearm_since: float | None = None
        self._prearm_seen = False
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

    def add_imu_listener(self, fn: Callable[[Imu], None]) -> None:
        """``fn(imu)`` for every sample of the chosen IMU source, decoded to SI units and the local
        clock, on the receive thread (keep it short). Samples of other IMUs never reach it."""
        self._imu_listeners.append(fn)

    def add_attitude_listener(self, fn: Callable[[Attitude], None]) -> None:
        """``fn(attitude)`` for every ATTITUDE, times on the local clock, on the receive thread."""
        self._att_listeners.append(fn)

    @property
    def imu_source(self) -> str | None:
        """The message the IMU samples come from, None until one arrived."""
        return self._imu_source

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

    def statustexts(self) -> list[StatusText]:
        """Every STATUSTEXT received so far (the last 2000), oldest first, with local times."""
        return list(self._statustexts)

    def _event(self, kind: str, message: str, severity: int | None = None) -> None:
        self._events.append(LinkEvent(self._clock(), kind, message, severity))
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
            if was is LinkState.LOST and self._streams:
                self._resend_streams = True  # the autopilot may have rebooted and forgotten them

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
        imu: Imu | None = None
        att: Attitude | None = None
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
            att = Attitude(t_s=self._ap_time_s(ms=msg.time_boot_ms), roll_rad=msg.roll, pitch_rad=msg.pitch,
                           yaw_rad=msg.yaw, rates_rps=(msg.rollspeed, msg.pitchspeed, msg.yawspeed))
            upd = dict(attitude=att)
        elif mtype in IMU_PRIORITY:
            imu = self._decode_imu(mtype, msg, now)
            if imu is not None:
                upd = dict(imu=imu)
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
        elif mtype == "GLOBAL_POSITION_INT":
            upd = dict(global_position=GlobalPosition(
                t_s=self._ap_time_s(ms=msg.time_boot_ms), lat_deg=msg.lat * 1e-7, lon_deg=msg.lon * 1e-7,
                alt_amsl_m=msg.alt * 1e-3, relative_alt_m=msg.relative_alt * 1e-3,
                velocity_ned_mps=np.array([msg.vx, msg.vy, msg.vz]) * 0.01))
        elif mtype == "HOME_POSITION":
            upd = dict(home_amsl_m=msg.altitude * 1e-3)  # mm AMSL
        elif mtype == "EXTENDED_SYS_STATE":
            try:
                landed = LandedState(msg.landed_state)
            except ValueError:
                landed = LandedState.UNDEFINED
            if landed is not self._tel.landed:
                self._event("mode", f"landed state {landed.name}")
            upd = dict(landed=landed, landed_t_s=now)
        elif mtype == "SYS_STATUS":
            bit = mavlink.MAV_SYS_STATUS_PREARM_CHECK
            self._prearm_seen = self._prearm_seen or bool(msg.onboard_control_sensors_health & bit)
            reports = (bool(msg.onboard_control_sensors_present & bit) or self._prearm_seen
                       or self._tel.autopilot is Autopilot.PX4)
            st = SysStatus(t_s=now, present=msg.onboard_control_sensors_present,
                           enabled=msg.onboard_control_sensors_enabled, health=msg.onboard_control_sensors_health,
                           reports_prearm=reports)
            ok, was = st.prearm_ok, (self._tel.sys_status.prearm_ok if self._tel.sys_status else None)
            if ok and self._prearm_since is None:
                self._prearm_since = now
            elif not ok:
                self._prearm_since = None
            if ok is not None and ok != was:
                self._event("mode", "pre-arm checks passed" if ok else "pre-arm checks not passed")
            upd = dict(sys_status=st)
        elif mtype == "COMMAND_ACK":
            pending = self._acks.get(msg.command)
            if pending is not None and msg.result != mavlink.MAV_RESULT_IN_PROGRESS:
                pending[1].append(msg.result)
                pending[0].set()
        elif mtype == "TIMESYNC":
            now_ns = int(now * 1e9)
            if msg.tc1 == 0:
                # answered on the autopilot's clock as we know it: every stamp tland sends is on that
                # clock already, and PX4 shifts incoming stamps by the offset it learns from these
                # answers (on tland's own clock it moved the vision stamps 56 s into the future once
                # its estimate settled, and EKF2 stopped fusing them)
                tc1 = int(self.timesync.to_autopilot_s(now) * 1e9) if self.timesync.offset_ns is not None else now_ns
                self._send(self._conn.mav.timesync_encode(tc1, msg.ts1))
            else:
                self.timesync.on_reply(msg.tc1, msg.ts1, now_ns)
        elif mtype == "STATUSTEXT":
            self._on_statustext(msg, now)
        with self._lock:
            counts = dict(self._tel.counts)
            counts[mtype] = counts.get(mtype, 0) + 1
            first = self._tel.first_t_s
            if mtype not in first:
                first = {**first, mtype: now}
            self._tel = replace(self._tel, counts=counts, first_t_s=first, **upd)
        if mtype == "HEARTBEAT":
            self._update_state()
        for fn in self._listeners:
            self._call(fn, msg)
        if imu is not None:
            for fn in self._imu_listeners:
                self._call(fn, imu)
        if att is not None:
            for fn in self._att_listeners:
                self._call(fn, att)

    def _call(self, fn: Callable[[object], None], arg: object) -> None:
        try:
            fn(arg)
        except Exception as exc:  # noqa: BLE001 - a listener's bug must not stop the receive thread
            self._event("link", f"listener {getattr(fn, '__qualname__', fn)} failed: {exc!r}")

    def _decode_imu(self, mtype: str, msg: object, now: float) -> Imu | None:
        """The sample in SI units if it comes from the chosen IMU source (choosing one if due)."""
        if mtype == "RAW_IMU" and self._tel.autopilot is not Autopilot.ARDUPILOT:
            return self._ignore_imu(mtype, "RAW_IMU is raw sensor counts except on ArduPilot")
        acc = np.array([msg.xacc, msg.yacc, msg.zacc], dtype=float)
        if not np.any(acc):
            return self._ignore_imu(mtype, "all-zero acceleration (no such IMU)")
        cur = self._imu_source
        if cur != mtype:
            stale = cur is None or now - self._imu_source_t > IMU_STALE_S
            if not (stale or IMU_PRIORITY[mtype] < IMU_PRIORITY[cur]):
                self._imu_ignored[mtype] = self._imu_ignored.get(mtype, 0) + 1
                return None
            self._event("link", f"IMU from {mtype}" + (f" (was {cur})" if cur else ""))
            self._imu_source = mtype
        self._imu_source_t = now
        gyro = np.array([msg.xgyro, msg.ygyro, msg.zgyro], dtype=float)
        if mtype == "HIGHRES_IMU":
            return Imu(t_s=self._ap_time_s(us=msg.time_usec), accel_b_mps2=acc, gyro_b_rps=gyro, source=mtype)
        t_s = self._ap_time_s(us=msg.time_usec) if mtype == "RAW_IMU" else self._ap_time_s(ms=msg.time_boot_ms)
        return Imu(t_s=t_s, accel_b_mps2=acc * _MG_TO_MPS2, gyro_b_rps=gyro * 1e-3, source=mtype)  # mG, mrad/s

    def _ignore_imu(self, mtype: str, why: str) -> None:
        n = self._imu_ignored.get(mtype, 0)
        self._imu_ignored[mtype] = n + 1
        if n == 0:
            self._event("link", f"ignoring {mtype}: {why}")
        return None

    def _on_statustext(self, msg: object, now: float) -> None:
        """MAVLink 2 splits texts over 50 characters into chunks with one ``id``; the last is shorter."""
        text = str(msg.text).rstrip("\x00")
        sid = getattr(msg, "id", 0) or 0
        if sid:
            parts = self._chunks.setdefault(sid, [])
            parts.append(text)
            if len(text) >= 50 and len(parts) < 8:
                return
            text = "".join(self._chunks.pop(sid))
        st = StatusText(t_s=now, severity=int(msg.severity), text=text)
        self._statustexts.append(st)
        self._event("statustext", text, st.severity)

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
            if self._resend_streams:
                self._resend_streams = False
                self._ask_again()
            self._sleep(0.05)

    def _ask_again(self) -> None:
        """After a link loss: the same requests again, without waiting for acknowledgements (the
        send thread must keep the heartbeat going)."""
        for st in self._streams.values():
            if st.how.startswith("SET_MESSAGE_INTERVAL accepted"):
                self._send(msgs.command_long(target_system=self.target[0], target_component=self.target[1],
                                             command=mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                             params=[float(msgs.message_id(st.message)), msgs.interval_us(st.rate_hz)]))
        for sid, hz in self._data_streams.items():
            self._send(msgs.request_data_stream(target_system=self.target[0], target_component=self.target[1],
                                                stream_id=sid, rate_hz=hz))
        self._event("streams", f"link restored: asked again for {len(self._streams)} message(s)")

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

    def send_acceleration_ne(self, accel_ne_mps2: Sequence[float], velocity_down_mps: float, *,
                             yaw_rad: float | None = None) -> None:
        """One SET_POSITION_TARGET_LOCAL_NED with a horizontal acceleration and a vertical velocity
        (PX4 only: ArduCopter would read it as a zero horizontal velocity, see onboard.link.messages)."""
        ap = self.autopilot or self._expected_ap
        if ap is not Autopilot.PX4:
            raise ValueError(f"horizontal acceleration setpoints are for PX4, not {ap.value if ap else 'an unknown autopilot'}")
        self._send(msgs.acceleration_setpoint(time_boot_ms=self.time_boot_ms(), target_system=self.target[0],
                                              target_component=self.target[1], accel_ne_mps2=accel_ne_mps2,
                                              velocity_down_mps=velocity_down_mps, yaw_rad=yaw_rad))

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
        result = self._command_result(command, params, timeout_s=timeout_s, retries=retries)
        if result is None:
            self._event("command", f"{name}: no acknowledgement")
            raise CommandTimeoutError(name, retries)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            self._event("command", f"{name} rejected: {msgs.result_name(result)}")
            raise CommandRejectedError(name, msgs.result_name(result))

    def _command_result(self, command: int, params: Sequence[float], *, timeout_s: float, retries: int) -> int | None:
        """Send up to ``retries`` times; the MAV_RESULT of the first COMMAND_ACK, None without one."""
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
                        return results[-1]
                    self._sleep(0.01)
                if ev.is_set():
                    return results[-1]
            return None
        finally:
            self._acks.pop(command, None)

    # ------------------------------------------------------------------ telemetry requests
    def request_streams(self, *, distance: bool = True, rates_hz: Mapping[str, float] | None = None,
                        ack_timeout_s: float = 0.5, retries: int = 2) -> dict[str, StreamStatus]:
        """Ask for every message tland uses at the rate it needs (``messages.stream_plan``).

        Per message MAV_CMD_SET_MESSAGE_INTERVAL; when that is refused, the request's alternate
        (ArduPilot: SCALED_IMU2 for RAW_IMU) is tried; when it is still refused or unanswered,
        REQUEST_DATA_STREAM for the message's group at the highest rate asked of that group
        (HOME_POSITION, in no group: MAV_CMD_REQUEST_MESSAGE once). ``distance=False`` leaves
        DISTANCE_SENSOR out (the radar is not the autopilot's rangefinder); ``rates_hz`` changes or
        adds messages by name. Returns how each was asked, by the message asked for."""
        ap = self.autopilot or self._expected_ap
        if ap is None:
            raise LinkLostError("autopilot flavour unknown: no heartbeat yet")
        plan = msgs.stream_plan(ap, distance=distance, rates_hz=rates_hz)
        out: dict[str, StreamStatus] = {}
        fallback: dict[str, msgs.StreamRequest] = {}
        for req in plan:
            t = self._clock()
            res = self._set_interval(req.message, req.rate_hz, ack_timeout_s, retries)
            if res == mavlink.MAV_RESULT_ACCEPTED:
                out[req.message] = StreamStatus(req.message, req.rate_hz, "SET_MESSAGE_INTERVAL accepted", True, t)
                continue
            why = f"SET_MESSAGE_INTERVAL {'unanswered' if res is None else msgs.result_name(res)}"
            if req.alternate is not None:
                res2 = self._set_interval(req.alternate, req.rate_hz, ack_timeout_s, retries)
                if res2 == mavlink.MAV_RESULT_ACCEPTED:
                    out[req.message] = StreamStatus(req.alternate, req.rate_hz,
                                                    f"{why}; {req.alternate} instead: SET_MESSAGE_INTERVAL accepted", True, t)
                    continue
                why += f"; {req.alternate}: SET_MESSAGE_INTERVAL {'unanswered' if res2 is None else msgs.result_name(res2)}"
            out[req.message] = StreamStatus(req.message, req.rate_hz, why, False, t)
            fallback[req.message] = req
        groups: dict[int, float] = {}
        for name, req in fallback.items():
            sid = msgs.ARDUPILOT_DATA_STREAM.get(name)
            if sid is not None:
                groups[sid] = max(groups.get(sid, 0.0), req.rate_hz)
        for sid, hz in groups.items():
            self._send(msgs.request_data_stream(target_system=self.target[0], target_component=self.target[1],
                                                stream_id=sid, rate_hz=hz))
            self._data_streams[sid] = hz
        for name in fallback:
            st = out[name]
            sid = msgs.ARDUPILOT_DATA_STREAM.get(name)
            if sid is not None:
                how = f"{st.how}; REQUEST_DATA_STREAM {msgs.data_stream_name(sid)} at {groups[sid]:g} Hz"
            elif name == "HOME_POSITION":
                res = self._command_result(mavlink.MAV_CMD_REQUEST_MESSAGE, [float(msgs.message_id(name))],
                                           timeout_s=ack_timeout_s, retries=1)
                how = f"{st.how}; REQUEST_MESSAGE {'unanswered' if res is None else msgs.result_name(res)}"
            else:
                how = f"{st.how}; in no REQUEST_DATA_STREAM group"
            out[name] = replace(st, how=how)
        self._streams.update(out)
        self._requested = plan
        refused = [f"{n} ({st.how})" for n, st in out.items() if not st.accepted]
        self._event("streams", f"asked for {len(out)} message(s)" + (f"; not accepted: {', '.join(refused)}" if refused else ""))
        return out

    def _set_interval(self, name: str, rate_hz: float, timeout_s: float, retries: int) -> int | None:
        return self._command_result(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                                    [float(msgs.message_id(name)), msgs.interval_us(rate_hz)],
                                    timeout_s=timeout_s, retries=retries)

    @property
    def streams(self) -> dict[str, StreamStatus]:
        """How each message was asked for so far (:meth:`request_streams`)."""
        return dict(self._streams)

    def wait_streams(self, required: Iterable[str] = DEFAULT_REQUIRED, *, timeout_s: float = 5.0) -> dict[str, float]:
        """Return when each ``required`` message has arrived (``"IMU"``: any IMU message, the chosen
        source); its first arrival time by name. Otherwise raise :class:`StreamTimeoutError` saying,
        for each missing one, how long after asking and at what rate it was asked for and how."""
        names = list(dict.fromkeys(required))
        t_end = self._clock() + timeout_s
        while True:
            tel = self.telemetry()
            got = {n: self._arrived(n, tel) for n in names}
            if all(v is not None for v in got.values()):
                return got  # type: ignore[return-value]
            if self._clock() >= t_end:
                break
            self._sleep(0.02)
        now = self._clock()
        missing = {n: self._why_missing(n, now, timeout_s) for n, v in got.items() if v is None}
        err = StreamTimeoutError(missing)
        self._event("streams", str(err))
        raise err

    def _arrived(self, name: str, tel: Telemetry) -> float | None:
        if name == IMU:
            return None if tel.imu is None else tel.imu.t_s
        if name in IMU_PRIORITY:  # an IMU message counts only once it is the chosen source
            return tel.imu.t_s if tel.imu is not None and tel.imu.source == name else None
        return tel.first_t_s.get(name)

    def _why_missing(self, name: str, now: float, waited_s: float) -> str:
        if name == IMU:
            asked = [st for st in self._streams.values() if st.message in IMU_PRIORITY]
            ignored = ", ".join(f"{k} x{v}" for k, v in self._imu_ignored.items())
            if not asked:
                return (f"no IMU (HIGHRES_IMU, RAW_IMU, SCALED_IMU, SCALED_IMU2/3) within {waited_s:.1f} s; "
                        "none was asked for (request_streams)" + (f"; ignored {ignored}" if ignored else ""))
            st = asked[0]
            return (f"no IMU within {now - st.t_s:.1f} s of asking for {st.message} at {st.rate_hz:g} Hz ({st.how})"
                    + (f"; ignored {ignored}" if ignored else ""))
        st = self._streams.get(name)
        if st is None:
            return f"no {name} within {waited_s:.1f} s; it was never asked for (request_streams)"
        alt = f" (asked for {st.message} instead)" if st.message != name else ""
        return f"no {name} within {now - st.t_s:.1f} s of asking for it at {st.rate_hz:g} Hz ({st.how}){alt}"

    # ------------------------------------------------------------------ state waits
    def _describe(self, tel: Telemetry) -> str:
        ap = tel.autopilot or self._expected_ap
        mode = mode_name(ap, tel.mode) if ap is not None else "unknown mode"
        if tel.landed_t_s is None:
            landed = "landed state unknown (no EXTENDED_SYS_STATE; was it asked for? request_streams)"
        else:
            landed = f"landed {tel.landed.name} (EXTENDED_SYS_STATE {self._clock() - tel.landed_t_s:.1f} s ago)"
        return f"{landed}, mode {mode}, {'armed' if tel.armed else 'disarmed'}"

    def wait_landed(self, timeout_s: float = 30.0, *, fresh_s: float = 2.0) -> Telemetry:
        """Return when the autopilot reports ON_GROUND (EXTENDED_SYS_STATE no older than ``fresh_s``),
        else raise :class:`LandedTimeoutError` with the last landed state, mode and armed state."""
        t_end = self._clock() + timeout_s
        while True:
            tel = self.telemetry()
            if (tel.landed is LandedState.ON_GROUND and tel.landed_t_s is not None
                    and self._clock() - tel.landed_t_s <= fresh_s):
                return tel
            if self._clock() >= t_end:
                break
            self._sleep(0.02)
        err = LandedTimeoutError(f"waited {timeout_s:.1f} s for landed state ON_GROUND; last {self._describe(tel)}")
        self._event("command", str(err))
        raise err

    def disarm_when_landed(self, timeout_s: float = 10.0, *, retry_s: float = 0.5) -> Disarmed:
        """Disarm, retrying while the autopilot says "not yet" (ArduCopter MAV_RESULT_FAILED until its
        land detector has confirmed the landing, PX4 DENIED "not landed", TEMPORARILY_REJECTED),
        until it accepts or the HEARTBEAT shows disarmed (ArduPilot's LAND disarms by itself).
        Raise :class:`DisarmTimeoutError` with the last result and landed state on timeout, and
        :class:`CommandRejectedError` at once for any other refusal (UNSUPPORTED)."""
        t0 = self._clock()
        t_end = t0 + timeout_s
        results: list[str] = []
        while True:
            tel = self.telemetry()
            if not tel.armed and tel.heartbeat_t_s is not None:
                self._event("command", f"disarmed by the autopilot after {len(results)} attempt(s)")
                return Disarmed(True, len(results), self._clock() - t0, tuple(results))
            if self._clock() >= t_end:
                break
            res = self._command_result(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [0.0, 0.0],
                                       timeout_s=min(1.0, max(0.05, t_end - self._clock())), retries=1)
            results.append("no COMMAND_ACK" if res is None else msgs.result_name(res))
            if res == mavlink.MAV_RESULT_ACCEPTED:
                self._event("command", f"disarm accepted after {len(results)} attempt(s), "
                                       f"{self._clock() - t0:.1f} s ({', '.join(results[:-1]) or 'first try'})")
                return Disarmed(False, len(results), self._clock() - t0, tuple(results))
            if res is not None and res not in _NOT_YET:
                self._event("command", f"disarm rejected: {results[-1]}")
                raise CommandRejectedError(msgs.command_name(mavlink.MAV_CMD_COMPONENT_ARM_DISARM), results[-1])
            t_next = min(t_end, self._clock() + retry_s)
            while self._clock() < t_next and self.telemetry().armed:
                self._sleep(0.02)
        last = results[-1] if results else None
        err = DisarmTimeoutError(f"disarm not accepted within {timeout_s:.1f} s ({len(results)} attempt(s), "
                                 f"last {last or 'none sent'}); {self._describe(self.telemetry())}",
                                 last_result=last, attempts=len(results))
        self._event("command", str(err))
        raise err

    def wait_armable(self, timeout_s: float = 60.0, *, stable_s: float = 1.0) -> Telemetry:
        """Return when the autopilot's pre-arm check has passed for ``stable_s`` (the SYS_STATUS
        MAV_SYS_STATUS_PREARM_CHECK health bit; ArduPilot reports it in present and health, PX4 in
        health only). An autopilot that does not report it (see :attr:`SysStatus.reports_prearm`)
        is not waited for: an event says so. Raise :class:`NotArmableError` on timeout with the
        last PreArm reasons from its STATUSTEXTs (PX4 sends its reasons on the ground-station link,
        not the offboard one: there may be none).

        ArduCopter's bit covers the current mode's needs: set GUIDED first (measured: in STABILIZE
        it passed 22 s after boot, in GUIDED only at 40 s, once the EKF used GPS; arming in GUIDED
        then succeeded at the first attempt)."""
        t_end = self._clock() + timeout_s
        while True:
            tel = self.telemetry()
            st = tel.sys_status
            if st is not None and st.prearm_ok is None:
                self._event("mode", "the autopilot does not report its pre-arm check (MAV_SYS_STATUS_PREARM_CHECK "
                                    "neither in SYS_STATUS present nor ever in health): not waiting for it")
                return tel
            since = self._prearm_since
            if st is not None and st.prearm_ok and since is not None and self._clock() - since >= stable_s:
                return tel
            if self._clock() >= t_end:
                break
            self._sleep(0.02)
        reasons = self._prearm_reasons()
        if st is None:
            last = "no SYS_STATUS came (was it asked for? request_streams)"
        elif st.prearm_ok:
            last = f"passed for only {self._clock() - (self._prearm_since or self._clock()):.1f} s"
        else:
            last = "not passed"
        said = "; ".join(reasons) if reasons else "no PreArm/Arm STATUSTEXT"
        err = NotArmableError(f"waited {timeout_s:.1f} s for the pre-arm check (SYS_STATUS PREARM_CHECK bit): "
                              f"last {last}; the autopilot said: {said}", reasons)
        self._event("command", str(err))
        raise err

    def prearm_reasons(self, n: int = 4) -> tuple[str, ...]:
        """The autopilot's latest distinct Arm/PreArm STATUSTEXTs (oldest first)."""
        return self._prearm_reasons(n)

    def _prearm_reasons(self, n: int = 4) -> tuple[str, ...]:
        out: list[str] = []
        for st in reversed(self._statustexts):
            if st.text.lower().startswith(_PREARM_PREFIXES) and st.text not in out:
                out.append(st.text)
                if len(out) >= n:
                    break
        return tuple(reversed(out))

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
