"""Message models of the tland contract (pydantic v2), all JSON on the wire.

Every message carries ``schema_version`` (:data:`SCHEMA_VERSION`); a receiver refuses other
versions. Parse untrusted bytes with :func:`parse`, which raises only
:class:`~protocol.errors.MessageValidationError` (with the field path of every problem).

Frames and units follow DESIGN.md: the pad frame P has its origin at the landing point,
x along the pad's reference edge ("pad north"), y to its right, z down. Positions in metres,
temperatures in degrees Celsius, contrasts in kelvin, power in watts, times in seconds
(``stamp_s`` is Unix time on the wire, since the parties do not share a monotonic clock).

The default pad (:func:`default_pad_info`) is the paper's (section 4.2): 1 m x 1 m, one 10 cm
ArUco plate a little off the centre (so it sits under the camera when the vehicle stands on the
landing point with the camera ahead of its centre), and three 4 cm blobs. The blobs are placed
so that the pattern is unambiguous under any yaw, which the association (paper Fig. 6) needs:

    marker     x_m     y_m    distance to the plate centre
    aruco      0.08    0.00   -
    blob 1     0.42   -0.40   0.525 m
    blob 2     0.46    0.46   0.597 m
    blob 3    -0.46   -0.42   0.684 m

The three plate-to-blob distances differ by 7.2 cm and 8.7 cm (more than the 5 cm the detector
needs to tell them apart at 15 m), so each blob is identified by its distance alone, and since
no blob lies on a line through the plate with another, no mirror image of the pattern matches
it (a mirror would have to map each blob onto itself). The angular gaps between the blobs seen
from the plate are 92, 100 and 167 degrees, so no two blobs crowd each other in yaw.
"""

from __future__ import annotations

import enum
import json
from typing import Annotated, Any, Literal, TypeVar

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    ValidationError,
    field_validator,
    model_validator,
)

from protocol.errors import InvalidIdError, MessageValidationError
from protocol.keys import validate_id

SCHEMA_VERSION = 1

# Number of marker ids in each OpenCV ArUco dictionary (cv2.aruco.DICT_*), so that PadInfo can be
# validated without importing OpenCV on the pad.
ARUCO_DICTIONARIES: dict[str, int] = {
    **{f"DICT_{b}X{b}_{n}": n for b in (4, 5, 6, 7) for n in (50, 100, 250, 1000)},
    "DICT_ARUCO_ORIGINAL": 1024,
    "DICT_APRILTAG_16h5": 30,
    "DICT_APRILTAG_25h9": 35,
    "DICT_APRILTAG_36h10": 2320,
    "DICT_APRILTAG_36h11": 587,
    "DICT_ARUCO_MIP_36h12": 250,
}

DEFAULT_CONTRAST_TARGET_K = 8.0
DEFAULT_POWER_BUDGET_W = 10.0


class _Message(BaseModel):
    """Base of every wire message: strict about unknown fields and the schema version."""

    model_config = ConfigDict(extra="forbid", frozen=True, use_enum_values=False)

    schema_version: Literal[1] = SCHEMA_VERSION

    def to_json(self) -> str:
        return self.model_dump_json()

    def to_bytes(self) -> bytes:
        return self.model_dump_json().encode()


class _Part(BaseModel):
    """Base of nested parts (no schema_version of their own)."""

    model_config = ConfigDict(extra="forbid", frozen=True)


def _check_id(value: str, what: str) -> str:
    try:
        return validate_id(value, what)
    except InvalidIdError as exc:
        raise ValueError(str(exc)) from None


PadId = Annotated[str, Field(min_length=1, max_length=64)]
Finite = Annotated[float, Field(allow_inf_nan=False)]


# --------------------------------------------------------------------------------------------
# Pad geometry
# --------------------------------------------------------------------------------------------


class MarkerKind(str, enum.Enum):
    ARUCO = "aruco"
    BLOB = "blob"


class Polarity(str, enum.Enum):
    """HOT: the face is driven above the background; COLD: below it (a hot day, a warm roof)."""

    HOT = "hot"
    COLD = "cold"


class Site(_Part):
    lat_deg: Annotated[float, Field(ge=-90.0, le=90.0, allow_inf_nan=False)]
    lon_deg: Annotated[float, Field(ge=-180.0, le=180.0, allow_inf_nan=False)]
    alt_m: Finite = 0.0
    heading_deg: Annotated[float, Field(ge=0.0, lt=360.0, allow_inf_nan=False)] = 0.0
    """Direction of the pad's x axis ("pad north"), degrees clockwise from true north."""


class Marker(_Part):
    """One heated (or cooled) marker face. Markers are squares aligned with the pad axes."""

    marker_id: Annotated[int, Field(ge=0, le=15)]
    kind: MarkerKind
    x_m: Finite
    y_m: Finite
    size_m: Annotated[float, Field(gt=0.0, le=1.0, allow_inf_nan=False)]
    """Edge of the square: for ArUco the marker itself (black border included), for blobs the face."""
    polarity: Polarity = Polarity.HOT
    channel: Annotated[int, Field(ge=0, le=15)] | None = None
    """Firmware channel driving this marker (default: the marker id)."""
    aruco_dictionary: str | None = None
    aruco_id: Annotated[int, Field(ge=0)] | None = None
    margin_m: Annotated[float, Field(ge=0.0, le=0.2, allow_inf_nan=False)] = 0.0
    """Heated plate margin around an ArUco pattern, so the marker's outer border has contrast."""
    required_for_ready: bool = True

    @model_validator(mode="after")
    def _aruco_fields(self) -> Marker:
        if self.kind is MarkerKind.ARUCO:
            if self.aruco_dictionary is None or self.aruco_id is None:
                raise ValueError("an aruco marker needs aruco_dictionary and aruco_id")
            if self.aruco_dictionary not in ARUCO_DICTIONARIES:
                raise ValueError(
                    f"unknown ArUco dictionary {self.aruco_dictionary!r} "
                    f"(known: {', '.join(sorted(ARUCO_DICTIONARIES))})"
                )
            n = ARUCO_DICTIONARIES[self.aruco_dictionary]
            if self.aruco_id >= n:
                raise ValueError(f"aruco_id {self.aruco_id} is not in {self.aruco_dictionary} (ids 0..{n - 1})")
        elif self.aruco_dictionary is not None or self.aruco_id is not None:
            raise ValueError("only aruco markers have aruco_dictionary / aruco_id")
        return self

    @property
    def fw_channel(self) -> int:
        return self.marker_id if self.channel is None else self.channel

    @property
    def outer_size_m(self) -> float:
        """Edge of the whole heated face, margin included."""
        return self.size_m + 2.0 * self.margin_m


class PadInfo(_Message):
    """Who a pad is, where it is, and what it looks like (the ``info`` queryable)."""

    pad_id: PadId
    name: Annotated[str, Field(min_length=1, max_length=120)]
    site: Site
    size_x_m: Annotated[float, Field(gt=0.0, le=20.0, allow_inf_nan=False)] = 1.0
    size_y_m: Annotated[float, Field(gt=0.0, le=20.0, allow_inf_nan=False)] = 1.0
    markers: Annotated[list[Marker], Field(min_length=1, max_length=16)]
    contrast_target_k: Annotated[float, Field(gt=0.0, le=40.0, allow_inf_nan=False)] = DEFAULT_CONTRAST_TARGET_K
    power_budget_w: Annotated[float, Field(gt=0.0, le=DEFAULT_POWER_BUDGET_W, allow_inf_nan=False)] = DEFAULT_POWER_BUDGET_W
    notes: Annotated[str, Field(max_length=2000)] = ""
    firmware_version: str | None = None
    dashboard_url: Annotated[str, Field(max_length=500, pattern=r"^https?://")] | None = None
    """Where the pad's operator dashboard is served (the fleet page links to it), if known."""

    @field_validator("pad_id")
    @classmethod
    def _pad_id(cls, v: str) -> str:
        return _check_id(v, "pad id")

    @model_validator(mode="after")
    def _geometry(self) -> PadInfo:
        # Raised as a list so every problem is reported, each with its field path.
        problems: list[str] = []
        ids: dict[int, int] = {}
        channels: dict[int, int] = {}
        hx, hy = self.size_x_m / 2.0, self.size_y_m / 2.0
        for i, m in enumerate(self.markers):
            half = m.outer_size_m / 2.0
            if abs(m.x_m) + half > hx + 1e-9 or abs(m.y_m) + half > hy + 1e-9:
                problems.append(
                    f"markers[{i}]: marker {m.marker_id} at ({m.x_m:g}, {m.y_m:g}) m with size "
                    f"{m.outer_size_m:g} m is off the {self.size_x_m:g} x {self.size_y_m:g} m pad"
                )
            if m.marker_id in ids:
                problems.append(f"markers[{i}].marker_id: duplicate id {m.marker_id} (also markers[{ids[m.marker_id]}])")
            ids.setdefault(m.marker_id, i)
            if m.fw_channel in channels:
                problems.append(f"markers[{i}].channel: channel {m.fw_channel} already drives markers[{channels[m.fw_channel]}]")
            channels.setdefault(m.fw_channel, i)
            for j in range(i):
                o = self.markers[j]
                reach = (m.outer_size_m + o.outer_size_m) / 2.0
                if abs(m.x_m - o.x_m) < reach and abs(m.y_m - o.y_m) < reach:
                    problems.append(f"markers[{i}]: marker {m.marker_id} overlaps markers[{j}] (marker {o.marker_id})")
        if problems:
            raise ValueError("; ".join(problems))
        return self

    def aruco_markers(self) -> list[Marker]:
        return [m for m in self.markers if m.kind is MarkerKind.ARUCO]

    def blob_markers(self) -> list[Marker]:
        return [m for m in self.markers if m.kind is MarkerKind.BLOB]

    def marker(self, marker_id: int) -> Marker:
        for m in self.markers:
            if m.marker_id == marker_id:
                return m
        raise KeyError(marker_id)


def default_pad_info(
    pad_id: str = "pad-01",
    name: str = "tland pad",
    lat_deg: float = 48.0803,
    lon_deg: float = 11.6380,
    alt_m: float = 520.0,
    heading_deg: float = 0.0,
) -> PadInfo:
    """The paper's pad (section 4.2); see the module docstring for the blob layout."""
    return PadInfo(
        pad_id=pad_id,
        name=name,
        site=Site(lat_deg=lat_deg, lon_deg=lon_deg, alt_m=alt_m, heading_deg=heading_deg),
        markers=[
            Marker(marker_id=0, kind=MarkerKind.ARUCO, x_m=0.08, y_m=0.0, size_m=0.10, margin_m=0.01,
                   aruco_dictionary="DICT_4X4_50", aruco_id=0),
            Marker(marker_id=1, kind=MarkerKind.BLOB, x_m=0.42, y_m=-0.40, size_m=0.04),
            Marker(marker_id=2, kind=MarkerKind.BLOB, x_m=0.46, y_m=0.46, size_m=0.04),
            Marker(marker_id=3, kind=MarkerKind.BLOB, x_m=-0.46, y_m=-0.42, size_m=0.04),
        ],
        notes="Paper layout: 10 cm ArUco plate (DICT_4X4_50 id 0) and three 4 cm blobs, 10 W total.",
    )


# --------------------------------------------------------------------------------------------
# Pad status
# --------------------------------------------------------------------------------------------


class PadState(str, enum.Enum):
    OFF = "OFF"            # heating off (operator, standby, or no session and keep-warm off)
    WARMING = "WARMING"    # heating, markers not yet at contrast
    READY = "READY"        # every required marker holds its contrast: a vehicle may land
    DEGRADED = "DEGRADED"  # running but something disagrees (power cross-check, sensor, a marker short of contrast)
    FAULT = "FAULT"        # a latched firmware fault
    STALE = "STALE"        # no fresh data from the firmware: nothing can be claimed


class Intent(str, enum.Enum):
    TAKEOFF = "takeoff"
    LANDING = "landing"


class VehiclePhase(str, enum.Enum):
    IDLE = "idle"
    TAKEOFF = "takeoff"
    ACQUIRE = "acquire"
    APPROACH = "approach"
    REFINE = "refine"
    TOUCHDOWN = "touchdown"
    LANDED = "landed"
    HOLD = "hold"
    CLIMB = "climb"
    FAILSAFE = "failsafe"
    DIVERT = "divert"
    HANDOVER = "handover"


class MarkerStatus(_Part):
    marker_id: Annotated[int, Field(ge=0, le=15)]
    enabled: bool
    polarity: Polarity
    face_temp_c: Finite | None
    sink_temp_c: Finite | None
    contrast_k: Finite | None
    """Signed face minus background: positive for a hot face."""
    target_contrast_k: Finite
    duty_permille: Annotated[int, Field(ge=-1000, le=1000)] = 0
    power_w: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 0.0
    at_contrast: bool = False
    faults: list[str] = []


class SessionSummary(_Part):
    session_id: str
    vehicle_id: str
    intent: Intent
    expires_s: Finite
    phase: VehiclePhase | None = None
    height_m: Finite | None = None


class PadStatus(_Message):
    """The pad's state (published at >= 2 Hz and on change; also a latest-value queryable)."""

    pad_id: PadId
    seq: Annotated[int, Field(ge=0)]
    stamp_s: Finite
    state: PadState
    ready: bool
    markers: list[MarkerStatus] = []
    total_power_w: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 0.0
    budget_w: Annotated[float, Field(ge=0.0, le=DEFAULT_POWER_BUDGET_W, allow_inf_nan=False)] = DEFAULT_POWER_BUDGET_W
    supply_power_w: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] | None = None
    """Total measured independently by the INA226 on the supply, for the cross-check."""
    background_temp_c: Finite | None = None
    reasons: list[str] = []
    """Why the pad is not READY, in plain words (empty when READY)."""
    time_to_ready_s: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] | None = None
    faults: list[str] = []
    session: SessionSummary | None = None
    firmware_version: str | None = None

    @field_validator("pad_id")
    @classmethod
    def _pad_id(cls, v: str) -> str:
        return _check_id(v, "pad id")

    @model_validator(mode="after")
    def _ready_consistent(self) -> PadStatus:
        if self.ready != (self.state is PadState.READY):
            raise ValueError(f"ready={self.ready} contradicts state {self.state.value}")
        if self.ready and (self.faults or self.reasons):
            raise ValueError("a READY status cannot carry faults or not-ready reasons")
        return self


# --------------------------------------------------------------------------------------------
# Sessions: reserve / renew / release, signed by the vehicle (protocol.trust)
# --------------------------------------------------------------------------------------------


class SessionAction(str, enum.Enum):
    RESERVE = "reserve"
    RENEW = "renew"
    RELEASE = "release"


class SessionRequest(_Message):
    """A vehicle asks for (or renews, or releases) exclusive use of a pad.

    Sent as a signed envelope (:mod:`protocol.trust`) by the vehicle's own key; the envelope's
    (epoch, seq) and stamp make it fresh. ``nonce`` binds the pad's (signed) reply to this
    request; ``stamp_s`` is Unix time.
    """

    pad_id: PadId
    vehicle_id: Annotated[str, Field(min_length=1, max_length=64)]
    intent: Intent
    action: SessionAction = SessionAction.RESERVE
    session_id: Annotated[str, Field(min_length=1, max_length=64)] | None = None
    nonce: Annotated[str, Field(min_length=8, max_length=64, pattern=r"^[A-Za-z0-9_-]+$")]
    stamp_s: Finite

    @field_validator("pad_id")
    @classmethod
    def _pad_id(cls, v: str) -> str:
        return _check_id(v, "pad id")

    @field_validator("vehicle_id")
    @classmethod
    def _vehicle_id(cls, v: str) -> str:
        return _check_id(v, "vehicle id")

    @model_validator(mode="after")
    def _session_id_needed(self) -> SessionRequest:
        if self.action is not SessionAction.RESERVE and self.session_id is None:
            raise ValueError(f"{self.action.value} needs session_id")
        return self


class SessionReply(_Message):
    pad_id: PadId
    vehicle_id: str
    nonce: str
    action: SessionAction
    granted: bool
    session_id: str | None = None
    expires_s: Finite | None = None
    lease_s: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] | None = None
    reason: str | None = None

    @model_validator(mode="after")
    def _grant_or_reason(self) -> SessionReply:
        if self.granted and self.action is not SessionAction.RELEASE and (self.session_id is None or self.expires_s is None):
            raise ValueError("a grant needs session_id and expires_s")
        if not self.granted and not self.reason:
            raise ValueError("a refusal needs a reason")
        return self


class PhaseHint(_Message):
    """Put by the vehicle during a session so the pad can shift its power budget."""

    pad_id: PadId
    session_id: Annotated[str, Field(min_length=1, max_length=64)]
    vehicle_id: Annotated[str, Field(min_length=1, max_length=64)]
    phase: VehiclePhase
    height_m: Annotated[float, Field(ge=0.0, le=10000.0, allow_inf_nan=False)] | None = None
    stamp_s: Finite


class SessionRelease(_Message):
    pad_id: PadId
    session_id: Annotated[str, Field(min_length=1, max_length=64)]
    vehicle_id: Annotated[str, Field(min_length=1, max_length=64)]
    stamp_s: Finite


# --------------------------------------------------------------------------------------------
# Vehicle
# --------------------------------------------------------------------------------------------


class VehicleState(_Message):
    """The vehicle's landing phase and estimate in the pad frame, for dashboards and the registry."""

    vehicle_id: Annotated[str, Field(min_length=1, max_length=64)]
    stamp_s: Finite
    phase: VehiclePhase
    pad_id: str | None = None
    session_id: str | None = None
    x_m: Finite | None = None
    y_m: Finite | None = None
    z_m: Finite | None = None
    yaw_rad: Finite | None = None
    height_m: Finite | None = None
    estimate_healthy: bool = False
    blind_s: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 0.0
    reason: str | None = None

    @field_validator("vehicle_id")
    @classmethod
    def _vehicle_id(cls, v: str) -> str:
        return _check_id(v, "vehicle id")


# --------------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------------

REGISTRY_DEFAULT_LIMIT = 50
REGISTRY_MAX_LIMIT = 1000


class RegistryQuery(_Message):
    """Which pads, near where. As Zenoh selector parameters: ``near=LAT,LON;radius_m=R;ready=true;limit=N``."""

    near_lat_deg: Annotated[float, Field(ge=-90.0, le=90.0, allow_inf_nan=False)] | None = None
    near_lon_deg: Annotated[float, Field(ge=-180.0, le=180.0, allow_inf_nan=False)] | None = None
    radius_m: Annotated[float, Field(gt=0.0, le=20_037_509.0, allow_inf_nan=False)] | None = None
    ready_only: bool = False
    online_only: bool = False
    limit: Annotated[int, Field(ge=1, le=REGISTRY_MAX_LIMIT)] = REGISTRY_DEFAULT_LIMIT

    @model_validator(mode="after")
    def _near_pair(self) -> RegistryQuery:
        if (self.near_lat_deg is None) != (self.near_lon_deg is None):
            raise ValueError("near needs both latitude and longitude")
        if self.radius_m is not None and self.near_lat_deg is None:
            raise ValueError("radius_m needs near=LAT,LON")
        return self

    @classmethod
    def from_params(cls, params: dict[str, str]) -> RegistryQuery:
        """Build from selector or HTTP query parameters; raises MessageValidationError."""
        known = {"near", "radius_m", "ready", "online", "limit"}
        errors = [(k, f"unknown parameter (known: {', '.join(sorted(known))})") for k in params if k not in known]
        data: dict[str, Any] = {}
        if "near" in params:
            parts = params["near"].split(",")
            if len(parts) != 2:
                errors.append(("near", f"expected LAT,LON, got {params['near']!r}"))
            else:
                data["near_lat_deg"], data["near_lon_deg"] = parts[0].strip(), parts[1].strip()
        for name, field in (("ready", "ready_only"), ("online", "online_only")):
            if name in params:
                v = params[name].strip().lower()
                if v not in ("true", "false", "1", "0", "yes", "no", ""):
                    errors.append((name, f"expected true or false, got {params[name]!r}"))
                else:
                    data[field] = v in ("true", "1", "yes", "")
        if "radius_m" in params:
            data["radius_m"] = params["radius_m"]
        if "limit" in params:
            data["limit"] = params["limit"]
        if errors:
            raise MessageValidationError("RegistryQuery", errors)
        return parse(cls, data)


class StatusSample(_Part):
    stamp_s: Finite
    state: PadState
    ready: bool
    online: bool = True
    """False for the sample the registry writes when the pad's liveliness token goes away."""


class RegistryPadRecord(_Part):
    pad_id: str
    info: PadInfo
    last_status: PadStatus | None = None
    online: bool
    first_seen_s: Finite
    last_seen_s: Finite
    distance_m: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] | None = None
    info_signed: str | None = None
    """The pad's own signed PadInfo (base64 of the envelope, protocol.trust), so a vehicle verifies
    the pad itself and trusts the registry only for the ranking."""
    status_signed: str | None = None
    """The pad's own signed last PadStatus (base64 of the envelope)."""


class RegistryAnswer(_Message):
    query: RegistryQuery
    pads: list[RegistryPadRecord]


class RegistryPadHistory(_Message):
    record: RegistryPadRecord
    history: list[StatusSample]


class ErrorReply(_Message):
    """Body of a ``reply_err``: what was wrong with the query."""

    error: str
    details: list[str] = []


class PlantState(_Message):
    """SIMULATION ONLY: the true state of padfw-sim's plant model, published by ``tland pad --sim``
    on ``tland/sim/pad/{pad_id}/plant`` (keys.sim_pad_plant) so that the thermal camera renderer
    draws the markers as they really are (not as the pad's own sensors report them).
    Temperatures by marker id (not firmware channel)."""

    pad_id: PadId
    stamp_s: Finite
    sim_time_s: Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
    ambient_c: Finite
    background_c: Finite
    face_temp_c: dict[int, Finite]
    sink_temp_c: dict[int, Finite] = {}
    power_w: dict[int, Annotated[float, Field(ge=0.0, allow_inf_nan=False)]] = {}
    time_scale: Annotated[float, Field(gt=0.0, allow_inf_nan=False)] = 1.0

    @field_validator("pad_id")
    @classmethod
    def _pad_id(cls, v: str) -> str:
        return _check_id(v, "pad id")


# --------------------------------------------------------------------------------------------
# Parsing untrusted input
# --------------------------------------------------------------------------------------------

M = TypeVar("M", bound=BaseModel)

ALL_MESSAGES: dict[str, type[_Message]] = {
    cls.__name__: cls
    for cls in (
        PadInfo, PadStatus, SessionRequest, SessionReply, PhaseHint, SessionRelease,
        VehicleState, RegistryQuery, RegistryAnswer, RegistryPadHistory, ErrorReply,
    )
}


def _loc(loc: tuple[Any, ...]) -> str:
    out = ""
    for part in loc:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += ("." if out else "") + str(part)
    return out


def errors_of(exc: ValidationError) -> list[tuple[str, str]]:
    """``(field_path, reason)`` for each problem pydantic found."""
    result = []
    for err in exc.errors(include_url=False):
        msg = err.get("msg", "invalid")
        if msg.startswith("Value error, "):
            msg = msg[len("Value error, "):]
        result.append((_loc(tuple(err.get("loc", ()))), msg))
    return result


def parse(model: type[M], data: bytes | bytearray | memoryview | str | dict[str, Any] | Any) -> M:
    """Parse JSON text/bytes or a dict into ``model``; only MessageValidationError escapes."""
    try:
        if isinstance(data, (bytes, bytearray, memoryview)):
            raw = bytes(data)
            try:
                raw.decode("utf-8")
            except UnicodeDecodeError as exc:
                raise MessageValidationError(model.__name__, [("", f"payload is not UTF-8: {exc.reason} at byte {exc.start}")]) from None
            return model.model_validate_json(raw)
        if isinstance(data, str):
            return model.model_validate_json(data)
        return model.model_validate(data)
    except ValidationError as exc:
        raise MessageValidationError(model.__name__, errors_of(exc)) from None
    except (RecursionError, ValueError, TypeError) as exc:
        if isinstance(exc, MessageValidationError):
            raise
        raise MessageValidationError(model.__name__, [("", f"{type(exc).__name__}: {exc}")]) from None


def dumps(message: BaseModel) -> bytes:
    return message.model_dump_json().encode()


def json_schemas() -> dict[str, dict[str, Any]]:
    """JSON Schema of every wire message, by model name."""
    return {name: cls.model_json_schema() for name, cls in ALL_MESSAGES.items()}


def sniff_model(data: bytes | str) -> type[_Message]:
    """Guess which message a JSON document is (for ``tland protocol validate``): PadInfo has
    ``markers`` with geometry, PadStatus has ``seq`` and ``state``."""
    try:
        obj = json.loads(data)
    except (ValueError, UnicodeDecodeError) as exc:
        raise MessageValidationError("message", [("", f"not JSON: {exc}")]) from None
    if isinstance(obj, dict):
        if "state" in obj and "seq" in obj:
            return PadStatus
        if "site" in obj or ("markers" in obj and "name" in obj):
            return PadInfo
    raise MessageValidationError("message", [("", "neither a PadInfo nor a PadStatus (give --type)")])
