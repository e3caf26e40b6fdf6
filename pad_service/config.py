"""Configuration of the pad service: ``pad.toml`` (see ``pad_service/examples/pad.toml``) plus
command-line overrides. Every value is validated at start; a bad one raises
:class:`~pad_service.errors.ConfigError` naming the file, the field and the reason, e.g.
``pad.toml: firmware.baudrate must be one of 9600, 19200, 38400, 57600, 115200, got 1234``.

Sections: ``[pad]`` (id, name, site, optional ``info_file`` with a PadInfo JSON, else the
paper's default geometry), ``[firmware]`` (serial port, baud, Modbus address, poll rate,
timeouts), ``[i2c]`` (bus, INA226 and MLX90614 addresses, shunt), ``[budget]``,
``[readiness]``, ``[sessions]`` (lease, clock skew), ``[trust]`` (the pad's own key file and the
fleet trust store, see pad_service/README.md "Trust"), ``[zenoh]`` (mode,
endpoints, an optional zenoh JSON5 file for TLS/ACL), ``[http]`` (bind, operator token,
web dir), ``[store]`` (data dir, telemetry period, retention), ``[sim]`` (``--sim`` only).

There is no built-in key: outside ``--sim`` a pad without ``[trust] key_file`` and ``trust_file``
does not start (the error says how to make them); ``tland pad --sim`` without them generates a
throw-away fleet in a temporary directory and says so. Development operator token (``--sim``
only, never on a field pad): :data:`DEV_OPERATOR_TOKEN`.
"""

from __future__ import annotations

import dataclasses
import enum
import json
import tomllib
from pathlib import Path
from typing import Any

from pad_service.budget import BudgetConfig, IdleMode
from pad_service.operators import Operator, parse_hash, validate_name
from pad_service.operators import Role as OperatorRole
from pad_service.errors import ConfigError
from pad_service.readiness import ReadinessConfig
from pad_service.sessions import SessionConfig
from protocol.errors import InvalidIdError, MessageValidationError
from protocol.keys import validate_id
from protocol.messages import PadInfo, Site, default_pad_info, parse
from protocol.trust import Credentials, KeyFileError, Role

DEV_OPERATOR_TOKEN = "tland-dev-operator"
DEFAULT_ZENOH_LISTEN = "tcp/127.0.0.1:7447"
DEFAULT_HTTP = "127.0.0.1:8080"
BAUD_RATES = (9600, 19200, 38400, 57600, 115200)
REPO_WEB_DIR = Path(__file__).resolve().parent.parent / "web"


class ZenohMode(str, enum.Enum):
    PEER = "peer"
    CLIENT = "client"


@dataclasses.dataclass(frozen=True, kw_only=True)
class FirmwareConfig:
    port: str = "/dev/ttyUSB0"
    baudrate: int = 115200
    device_id: int = 1
    poll_hz: float = 10.0
    timeout_s: float = 0.25
    heartbeat_s: float = 0.5
    watchdog_timeout_s: float = 3.0
    reconnect_min_s: float = 0.2
    reconnect_max_s: float = 5.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class I2cConfig:
    enabled: bool = True
    bus: int = 1
    ina226_address: int = 0x40
    mlx90614_address: int = 0x5A
    shunt_ohm: float = 0.01
    max_current_a: float = 4.0
    poll_hz: float = 4.0
    quiescent_w: float = 0.0
    """Supply power the electronics draw besides the Peltiers (subtracted before the cross-check)."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class ZenohConfig:
    mode: ZenohMode = ZenohMode.PEER
    listen: tuple[str, ...] = (DEFAULT_ZENOH_LISTEN,)
    connect: tuple[str, ...] = ()
    config_file: Path | None = None
    """A zenoh JSON5 config loaded first (TLS certificates, access control); mode and endpoints
    given here or on the command line are applied on top."""
    status_hz: float = 2.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class HttpConfig:
    host: str = "127.0.0.1"
    port: int = 8080
    operator_token: str | None = None
    web_dir: Path | None = None
    enabled: bool = True
    public_url: str | None = None
    """The dashboard URL advertised in PadInfo.dashboard_url (default: the bound address)."""
    operators: tuple[Operator, ...] = ()
    """Named accounts (``[[http.operators]]``, :mod:`pad_service.operators`)."""
    tls_cert_file: Path | None = None
    """HTTPS: the server certificate (PEM, chain after it); with ``tls_key_file``."""
    tls_key_file: Path | None = None
    allowed_hosts: tuple[str, ...] | None = None
    """Host header values answered (DNS rebinding); default: loopback, the bound address and the
    public URL's host (:func:`pad_service.api.default_allowed_hosts`); ``["*"]`` answers any."""


@dataclasses.dataclass(frozen=True, kw_only=True)
class StoreConfig:
    data_dir: Path = Path("pad-data")
    telemetry_period_s: float = 1.0
    retention_s: float = 7 * 24 * 3600.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class SimConfig:
    time_scale: float = 1.0
    ambient_c: float = 20.0
    background_c: float | None = None
    """Ground temperature; default: the ambient."""
    supply_v: float = 12.0


@dataclasses.dataclass(frozen=True, kw_only=True)
class ServiceConfig:
    source: str
    pad: PadInfo
    firmware: FirmwareConfig = FirmwareConfig()
    i2c: I2cConfig = I2cConfig()
    budget: BudgetConfig = BudgetConfig()
    readiness: ReadinessConfig = ReadinessConfig()
    sessions: SessionConfig = SessionConfig()
    key_file: Path | None = None
    """The pad's own private key (``tland keys new --role pad``); its certificate beside it (.cert)."""
    trust_file: Path | None = None
    """The fleet trust store (``tland keys fleet-init``)."""
    zenoh: ZenohConfig = ZenohConfig()
    http: HttpConfig = HttpConfig()
    store: StoreConfig = StoreConfig()
    sim: SimConfig | None = None

    @property
    def pad_id(self) -> str:
        return self.pad.pad_id


# ---- parsing helpers -------------------------------------------------------------------------

class _Section:
    """Typed access to one TOML table that names the file and field in every error."""

    def __init__(self, source: str, path: str, data: Any):
        self.source, self.path = source, path
        if data is None:
            data = {}
        if not isinstance(data, dict):
            raise ConfigError(source, path, f"must be a table, got {type(data).__name__}")
        self.data: dict[str, Any] = data
        self.used: set[str] = set()

    def field(self, name: str) -> str:
        return f"{self.path}.{name}" if self.path else name

    def err(self, name: str, reason: str) -> ConfigError:
        return ConfigError(self.source, self.field(name), reason)

    def get(self, name: str, kind: type | tuple[type, ...], default: Any) -> Any:
        self.used.add(name)
        if name not in self.data:
            return default
        v = self.data[name]
        kinds = kind if isinstance(kind, tuple) else (kind,)
        if float in kinds and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)
        if isinstance(v, bool) and bool not in kinds or not isinstance(v, kinds):
            names = " or ".join(k.__name__ for k in kinds)
            raise self.err(name, f"must be {names}, got {v!r}")
        return v

    def number(self, name: str, default: float, *, gt: float | None = None, ge: float | None = None,
               le: float | None = None) -> float:
        v = self.get(name, float, default)
        if v is None:
            return v
        if gt is not None and not v > gt:
            raise self.err(name, f"must be > {gt:g}, got {v:g}")
        if ge is not None and not v >= ge:
            raise self.err(name, f"must be >= {ge:g}, got {v:g}")
        if le is not None and not v <= le:
            raise self.err(name, f"must be <= {le:g}, got {v:g}")
        return v

    def integer(self, name: str, default: int, lo: int, hi: int) -> int:
        v = self.get(name, int, default)
        if not lo <= v <= hi:
            raise self.err(name, f"must be in {lo}..{hi}, got {v}")
        return v

    def sub(self, name: str) -> _Section:
        self.used.add(name)
        return _Section(self.source, self.field(name), self.data.get(name))

    def check_unknown(self, *extra: str) -> None:
        unknown = sorted(set(self.data) - self.used - set(extra))
        if unknown:
            raise self.err(unknown[0], f"is not a known setting (known here: {', '.join(sorted(self.used | set(extra)))})")


def _endpoint(sec: _Section, name: str, value: Any) -> str:
    if not isinstance(value, str) or "/" not in value or not value.split("/", 1)[1]:
        raise sec.err(name, f"must be a zenoh endpoint like tcp/127.0.0.1:7447, got {value!r}")
    proto = value.split("/", 1)[0]
    if proto not in ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream"):
        raise sec.err(name, f"has an unknown protocol {proto!r} in {value!r}")
    return value


def parse_host_port(text: str, source: str = "command line", field: str = "--http") -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep or not host:
        raise ConfigError(source, field, f"must be HOST:PORT, got {text!r}")
    try:
        p = int(port)
    except ValueError:
        raise ConfigError(source, field, f"port must be a number, got {port!r}") from None
    if not 0 <= p <= 65535:
        raise ConfigError(source, field, f"port must be 0..65535, got {p}")
    return host, p


def _dataclass(sec: _Section, cls: type, build: Any) -> Any:
    try:
        return build()
    except ValueError as exc:
        if isinstance(exc, ConfigError):
            raise
        msg = str(exc)
        name = msg.split(" ", 1)[0]
        if name in {f.name for f in dataclasses.fields(cls)}:
            raise sec.err(name, msg.split(" ", 1)[1]) from None
        raise ConfigError(sec.source, sec.path, msg) from None


def _pad_info(sec: _Section, base_dir: Path) -> PadInfo:
    info_file = sec.get("info_file", str, None)
    if info_file is not None:
        path = (base_dir / info_file).expanduser()
        try:
            text = path.read_text(encoding="utf-8")
        except OSError as exc:
            raise sec.err("info_file", f"cannot be read: {path}: {exc.strerror}") from None
        try:
            info = parse(PadInfo, text)
        except MessageValidationError as exc:
            raise sec.err("info_file", f"{path} is not a valid PadInfo: " + "; ".join(f"{p or '<root>'}: {r}" for p, r in exc.errors)) from None
    else:
        info = default_pad_info()
    update: dict[str, Any] = {}
    pad_id = sec.get("pad_id", str, None)
    if pad_id is not None:
        try:
            update["pad_id"] = validate_id(pad_id, "pad id")
        except InvalidIdError as exc:
            raise sec.err("pad_id", str(exc)) from None
    name = sec.get("name", str, None)
    if name is not None:
        update["name"] = name
    if "site" in sec.data:
        s = sec.sub("site")
        try:
            update["site"] = Site(lat_deg=s.number("lat_deg", info.site.lat_deg), lon_deg=s.number("lon_deg", info.site.lon_deg),
                                  alt_m=s.number("alt_m", info.site.alt_m), heading_deg=s.number("heading_deg", info.site.heading_deg))
        except ValueError as exc:
            raise ConfigError(sec.source, s.path, str(exc).replace("\n", " ")) from None
        s.check_unknown()
    markers = sec.get("markers", list, None)
    data = info.model_dump()
    data.update({k: (v.model_dump() if hasattr(v, "model_dump") else v) for k, v in update.items()})
    if markers is not None:
        data["markers"] = markers
    for key in ("contrast_target_k", "power_budget_w", "notes", "size_x_m", "size_y_m"):
        if key in sec.data:
            data[key] = sec.data[key]
            sec.used.add(key)
    try:
        return parse(PadInfo, data)
    except MessageValidationError as exc:
        path, reason = exc.errors[0]
        raise ConfigError(sec.source, f"{sec.path}.{path}" if path else sec.path, reason) from None


def load_config(path: Path | str | None, *, sim: bool = False) -> ServiceConfig:
    """Read and validate a pad.toml (``None``: defaults only, as ``tland pad --sim`` does)."""
    if path is None:
        source, doc, base = "defaults", {}, Path.cwd()
    else:
        p = Path(path)
        source, base = str(p), p.parent
        try:
            doc = tomllib.loads(p.read_text(encoding="utf-8"))
        except OSError as exc:
            raise ConfigError(str(p), "", f"cannot be read: {exc.strerror}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(str(p), "", f"is not valid TOML: {exc}") from None
    return config_from_dict(doc, source=source, base_dir=base, sim=sim)


def config_from_dict(doc: dict[str, Any], *, source: str = "pad.toml", base_dir: Path = Path("."), sim: bool = False) -> ServiceConfig:
    root = _Section(source, "", doc)
    pad = _pad_info(root.sub("pad"), base_dir)
    root.sub("pad")  # mark used
    # ---- firmware
    fs = root.sub("firmware")
    fw = _dataclass(fs, FirmwareConfig, lambda: FirmwareConfig(
        port=fs.get("port", str, FirmwareConfig.port),
        baudrate=fs.get("baudrate", int, 115200),
        device_id=fs.integer("device_id", 1, 1, 247),
        poll_hz=fs.number("poll_hz", 10.0, ge=5.0, le=100.0),
        timeout_s=fs.number("timeout_s", 0.25, gt=0.0, le=5.0),
        heartbeat_s=fs.number("heartbeat_s", 0.5, gt=0.0, le=10.0),
        watchdog_timeout_s=fs.number("watchdog_timeout_s", 3.0, ge=0.1, le=60.0),
        reconnect_min_s=fs.number("reconnect_min_s", 0.2, gt=0.0, le=60.0),
        reconnect_max_s=fs.number("reconnect_max_s", 5.0, gt=0.0, le=600.0),
    ))
    if fw.baudrate not in BAUD_RATES:
        raise fs.err("baudrate", f"must be one of {', '.join(map(str, BAUD_RATES))}, got {fw.baudrate}")
    if fw.heartbeat_s >= fw.watchdog_timeout_s / 2:
        raise fs.err("heartbeat_s", f"must be below half of watchdog_timeout_s ({fw.watchdog_timeout_s:g} s), got {fw.heartbeat_s:g}")
    if fw.reconnect_max_s < fw.reconnect_min_s:
        raise fs.err("reconnect_max_s", f"must be >= reconnect_min_s ({fw.reconnect_min_s:g}), got {fw.reconnect_max_s:g}")
    fs.check_unknown()
    # ---- i2c
    isec = root.sub("i2c")
    i2c = I2cConfig(
        enabled=isec.get("enabled", bool, True),
        bus=isec.integer("bus", 1, 0, 255),
        ina226_address=isec.integer("ina226_address", 0x40, 0x40, 0x4F),
        mlx90614_address=isec.integer("mlx90614_address", 0x5A, 0x01, 0x7F),
        shunt_ohm=isec.number("shunt_ohm", 0.01, gt=0.0, le=10.0),
        max_current_a=isec.number("max_current_a", 4.0, gt=0.0, le=100.0),
        poll_hz=isec.number("poll_hz", 4.0, gt=0.0, le=50.0),
        quiescent_w=isec.number("quiescent_w", 0.0, ge=0.0, le=10.0),
    )
    try:
        from pad_service.i2c import ina226_calibration
        ina226_calibration(i2c.shunt_ohm, i2c.max_current_a)
    except ValueError as exc:
        raise isec.err("shunt_ohm", f"and max_current_a give an impossible INA226 calibration: {exc}") from None
    isec.check_unknown()
    # ---- budget
    bs = root.sub("budget")
    idle_text = bs.get("idle", str, IdleMode.READY.value)
    try:
        idle = IdleMode(idle_text)
    except ValueError:
        raise bs.err("idle", f"must be one of {', '.join(m.value for m in IdleMode)}, got {idle_text!r}") from None
    d = BudgetConfig()
    budget = _dataclass(bs, BudgetConfig, lambda: BudgetConfig(
        total_w=bs.number("total_w", min(d.total_w, pad.power_budget_w), gt=0.0, le=10.0),
        idle=idle,
        keep_warm_w=bs.number("keep_warm_w", d.keep_warm_w, ge=0.0),
        keep_warm_contrast_k=bs.number("keep_warm_contrast_k", d.keep_warm_contrast_k, gt=0.0),
        high_band_m=bs.number("high_band_m", d.high_band_m, gt=0.0),
        low_band_m=bs.number("low_band_m", d.low_band_m, gt=0.0),
        blob_conductance_w_per_k=bs.number("blob_conductance_w_per_k", d.blob_conductance_w_per_k, gt=0.0),
        plate_conductance_w_per_k=bs.number("plate_conductance_w_per_k", d.plate_conductance_w_per_k, gt=0.0),
        heat_cop=bs.number("heat_cop", d.heat_cop, gt=0.0),
        cool_cop=bs.number("cool_cop", d.cool_cop, gt=0.0),
    ))
    bs.check_unknown()
    # ---- readiness
    rs = root.sub("readiness")
    r = ReadinessConfig()
    readiness = _dataclass(rs, ReadinessConfig, lambda: ReadinessConfig(
        contrast_target_k=rs.number("contrast_target_k", pad.contrast_target_k, gt=0.0, le=30.0),
        tolerance_k=rs.number("tolerance_k", r.tolerance_k, gt=0.0),
        hold_s=rs.number("hold_s", r.hold_s, ge=0.0),
        stale_after_s=rs.number("stale_after_s", r.stale_after_s, gt=0.0),
        power_mismatch_w=rs.number("power_mismatch_w", r.power_mismatch_w, gt=0.0),
        converge_timeout_s=rs.number("converge_timeout_s", r.converge_timeout_s, gt=0.0),
        max_excess_k=rs.number("max_excess_k", r.max_excess_k, gt=0.0, le=100.0),
    ))
    rs.check_unknown()
    # ---- sessions
    ss = root.sub("sessions")
    sessions = _dataclass(ss, SessionConfig, lambda: SessionConfig(
        lease_s=ss.number("lease_s", 15.0, gt=0.0, le=3600.0),
        max_skew_s=ss.number("max_skew_s", 30.0, gt=0.0, le=3600.0),
    ))
    if "fleet_key_file" in ss.data:
        raise ss.err("fleet_key_file", "is gone: each device signs with its own key now; use [trust] key_file and "
                                       "trust_file (see pad_service/README.md, Trust)")
    ss.check_unknown()
    # ---- trust
    ts = root.sub("trust")
    kf, tf = ts.get("key_file", str, None), ts.get("trust_file", str, None)
    key_file = base_dir / kf if kf else None
    trust_file = base_dir / tf if tf else None
    if not sim and (key_file is None or trust_file is None):
        raise ts.err("key_file" if key_file is None else "trust_file",
                     "is required outside --sim: make them with `tland keys fleet-init` and `tland keys new --role pad "
                     "--id PAD_ID` + `tland keys sign` (pad_service/README.md, Trust)")
    ts.check_unknown()
    # ---- zenoh
    zs = root.sub("zenoh")
    mode_text = zs.get("mode", str, "peer")
    try:
        mode = ZenohMode(mode_text)
    except ValueError:
        raise zs.err("mode", f"must be peer or client, got {mode_text!r}") from None
    listen = tuple(_endpoint(zs, f"listen[{i}]", e) for i, e in enumerate(zs.get("listen", list, [DEFAULT_ZENOH_LISTEN])))
    connect = tuple(_endpoint(zs, f"connect[{i}]", e) for i, e in enumerate(zs.get("connect", list, [])))
    zcfg_file = zs.get("config_file", str, None)
    zpath = None
    if zcfg_file is not None:
        zpath = base_dir / zcfg_file
        if not zpath.is_file():
            raise zs.err("config_file", f"does not exist: {zpath}")
    zenoh = ZenohConfig(mode=mode, listen=listen, connect=connect, config_file=zpath,
                        status_hz=zs.number("status_hz", 2.0, ge=2.0, le=50.0))
    if mode is ZenohMode.CLIENT and not connect:
        raise zs.err("connect", "must name at least one router endpoint in client mode")
    zs.check_unknown()
    # ---- http
    hs = root.sub("http")
    host, port = parse_host_port(hs.get("bind", str, DEFAULT_HTTP), source, hs.field("bind"))
    token = hs.get("operator_token", str, None)
    token_file = hs.get("operator_token_file", str, None)
    if token_file is not None:
        token = read_key_file(base_dir / token_file, source, hs.field("operator_token_file")).decode()
    if token is not None and len(token) < 8:
        raise hs.err("operator_token", "must be at least 8 characters")
    if token is None and sim:
        token = DEV_OPERATOR_TOKEN
    web = hs.get("web_dir", str, None)
    public = hs.get("public_url", str, None)
    if public is not None and not public.startswith(("http://", "https://")):
        raise hs.err("public_url", f"must start with http:// or https://, got {public!r}")
    hosts = hs.get("allowed_hosts", list, None)
    if hosts is not None:
        for i, h in enumerate(hosts):
            if not isinstance(h, str) or not h or (h != "*" and ("*" in h[1:] or (h.startswith("*") and not h.startswith("*.")))):
                raise hs.err(f"allowed_hosts[{i}]", f"must be a host name, an address, '*.domain' or '*', got {h!r}")
        hosts = tuple(h.lower() for h in hosts)
    operators = []
    for i, entry in enumerate(hs.get("operators", list, [])):
        field = f"operators[{i}]"
        if not isinstance(entry, dict):
            raise hs.err(field, "must be a table with name, role and token_hash")
        unknown = set(entry) - {"name", "role", "token_hash"}
        if unknown:
            raise hs.err(f"{field}.{sorted(unknown)[0]}", "is not a known setting (name, role, token_hash)")
        try:
            name = validate_name(str(entry.get("name", "")))
        except ValueError as exc:
            raise hs.err(f"{field}.name", str(exc)) from None
        if any(o.name == name for o in operators):
            raise hs.err(f"{field}.name", f"{name!r} is there twice")
        try:
            role = OperatorRole(entry.get("role", "operator"))
        except ValueError:
            raise hs.err(f"{field}.role", f"must be viewer or operator, got {entry.get('role')!r}") from None
        try:
            parse_hash(str(entry.get("token_hash", "")))
        except ValueError as exc:
            raise hs.err(f"{field}.token_hash", str(exc)) from None
        operators.append(Operator(name=name, role=role, token_hash=str(entry["token_hash"])))
    tls = {}
    for name in ("tls_cert_file", "tls_key_file"):
        v = hs.get(name, str, None)
        if v is not None:
            tls[name] = base_dir / v
            if not tls[name].is_file():
                raise hs.err(name, f"does not exist: {tls[name]}")
    if len(tls) == 1:
        raise hs.err("tls_key_file" if "tls_cert_file" in tls else "tls_cert_file",
                     "is needed too: HTTPS takes tls_cert_file and tls_key_file together")
    http = HttpConfig(host=host, port=port, operator_token=token, web_dir=(base_dir / web) if web else None,
                      enabled=hs.get("enabled", bool, True), public_url=public, allowed_hosts=hosts,
                      operators=tuple(operators), **tls)
    hs.check_unknown()
    # ---- store
    st = root.sub("store")
    store = StoreConfig(
        data_dir=base_dir / st.get("data_dir", str, "pad-data"),
        telemetry_period_s=st.number("telemetry_period_s", 1.0, gt=0.0, le=3600.0),
        retention_s=st.number("retention_days", 7.0, gt=0.0, le=3650.0) * 86400.0,
    )
    st.check_unknown()
    # ---- sim
    sm = root.sub("sim")
    simcfg = None
    if sim:
        simcfg = SimConfig(
            time_scale=sm.number("time_scale", 1.0, ge=0.1, le=1000.0),
            ambient_c=sm.number("ambient_c", 20.0, ge=-40.0, le=60.0),
            background_c=sm.number("background_c", None, ge=-40.0, le=80.0) if "background_c" in sm.data else None,
            supply_v=sm.number("supply_v", 12.0, ge=0.0, le=30.0),
        )
    sm.check_unknown()
    root.check_unknown()
    return ServiceConfig(source=source, pad=pad, firmware=fw, i2c=i2c, budget=budget, readiness=readiness,
                         sessions=sessions, key_file=key_file, trust_file=trust_file, zenoh=zenoh, http=http, store=store, sim=simcfg)


def read_key_file(path: Path, source: str, field: str) -> bytes:
    try:
        key = path.expanduser().read_bytes().strip()
    except OSError as exc:
        raise ConfigError(source, field, f"cannot be read: {path}: {exc.strerror}") from None
    return key


def load_credentials(cfg: ServiceConfig) -> Credentials:
    """The pad's signer and trust store, checked (a pad key with this pad's id); ConfigError if not."""
    try:
        return Credentials.load(cfg.key_file, cfg.trust_file, role=Role.PAD, id=cfg.pad_id, what=f"pad {cfg.pad_id}")
    except KeyFileError as exc:
        raise ConfigError(cfg.source, "trust", str(exc)) from None


def pad_info_from_file(path: Path | str) -> PadInfo:
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError as exc:
        raise ConfigError(str(path), "", f"cannot be read: {exc.strerror}") from None
    try:
        return parse(PadInfo, text)
    except MessageValidationError as exc:
        p, reason = exc.errors[0]
        raise ConfigError(str(path), p, reason) from None


def to_json(cfg: ServiceConfig) -> str:
    """A readable dump (keys redacted), for the config-change event and ``--print-config``."""
    def conv(o: Any) -> Any:
        if dataclasses.is_dataclass(o):
            return {f.name: conv(getattr(o, f.name)) for f in dataclasses.fields(o)}
        if isinstance(o, (bytes, bytearray)):
            return "<redacted>"
        if isinstance(o, enum.Enum):
            return o.value
        if isinstance(o, Path):
            return str(o)
        if isinstance(o, tuple):
            return [conv(x) for x in o]
        if hasattr(o, "model_dump"):
            return o.model_dump(mode="json")
        return o
    d = conv(cfg)
    if d.get("http", {}).get("operator_token"):
        d["http"]["operator_token"] = "<redacted>"
    return json.dumps(d, indent=2)
