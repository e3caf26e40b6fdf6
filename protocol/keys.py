"""Every Zenoh key expression tland uses, and nothing else builds them.

The table (DESIGN.md, "The pad contract"):

    tland/pad/{pad_id}/info                        queryable: PadInfo
    tland/pad/{pad_id}/status                      publisher + queryable: PadStatus
    tland/pad/{pad_id}/session                     queryable: SessionRequest -> SessionReply
    tland/pad/{pad_id}/session/{session_id}/phase  put: PhaseHint
    tland/pad/{pad_id}/session/{session_id}/release put: SessionRelease
    tland/pad/{pad_id}/alive                       liveliness token
    tland/vehicle/{vehicle_id}/state               publisher: VehicleState
    tland/registry/pads                            queryable: RegistryQuery (selector params) -> RegistryAnswer
    tland/registry/pad/{pad_id}                    queryable: one pad's record and history
    tland/sim/pad/{pad_id}/plant                   SIMULATION ONLY publisher: PlantState
    tland/sim/vehicle/{vehicle_id}/camera          SIMULATION ONLY publisher: thermal frames (onboard.camera.sources codec)

Ids become key chunks, so anything that would split a chunk (``/``), widen it into a wildcard
(``*``, ``$``), or confuse selectors and verbatim chunks (``#``, ``?``, ``@``) is refused, as is
whitespace, the empty id and ids over 64 characters.
"""

from __future__ import annotations

import re

from protocol.errors import InvalidIdError

ROOT = "tland"
MAX_ID_LEN = 64
_FORBIDDEN = set("/*$#?@")


_VALID_IDS: set[str] = set()  # ids already checked: a registry checks each pad's id in every status
_VALID_IDS_MAX = 16384


def validate_id(value: str, what: str = "id") -> str:
    """Return ``value`` if it can be one key chunk, else raise :class:`InvalidIdError`."""
    if value.__class__ is str and value in _VALID_IDS:
        return value
    if not isinstance(value, str):
        raise InvalidIdError(f"{what} must be a string, got {type(value).__name__}")
    if not value:
        raise InvalidIdError(f"{what} must not be empty")
    if len(value) > MAX_ID_LEN:
        raise InvalidIdError(f"{what} must be at most {MAX_ID_LEN} characters, got {len(value)}")
    bad = sorted({c for c in value if c in _FORBIDDEN})
    if bad:
        raise InvalidIdError(f"{what} {value!r} contains forbidden character(s) {' '.join(bad)}")
    if re.search(r"\s", value):
        raise InvalidIdError(f"{what} {value!r} contains whitespace")
    if not value.isprintable():
        raise InvalidIdError(f"{what} {value!r} contains non-printable characters")
    if len(_VALID_IDS) >= _VALID_IDS_MAX:
        _VALID_IDS.clear()
    _VALID_IDS.add(value)
    return value


def pad_prefix(pad_id: str) -> str:
    return f"{ROOT}/pad/{validate_id(pad_id, 'pad id')}"


def pad_info(pad_id: str) -> str:
    return f"{pad_prefix(pad_id)}/info"


def pad_status(pad_id: str) -> str:
    return f"{pad_prefix(pad_id)}/status"


def pad_session(pad_id: str) -> str:
    return f"{pad_prefix(pad_id)}/session"


def pad_session_all(pad_id: str, session_id: str = "*") -> str:
    """``.../session/{session_id}/**``: everything a vehicle puts for a session (``*`` = any)."""
    sid = session_id if session_id == "*" else validate_id(session_id, "session id")
    return f"{pad_session(pad_id)}/{sid}/**"


def pad_session_phase(pad_id: str, session_id: str) -> str:
    return f"{pad_session(pad_id)}/{validate_id(session_id, 'session id')}/phase"


def pad_session_release(pad_id: str, session_id: str) -> str:
    return f"{pad_session(pad_id)}/{validate_id(session_id, 'session id')}/release"


def pad_alive(pad_id: str) -> str:
    return f"{pad_prefix(pad_id)}/alive"


def vehicle_state(vehicle_id: str) -> str:
    return f"{ROOT}/vehicle/{validate_id(vehicle_id, 'vehicle id')}/state"


# Wildcards for discovery (registry, dashboards).
ALL_PADS_ALIVE = f"{ROOT}/pad/*/alive"
ALL_PADS_STATUS = f"{ROOT}/pad/*/status"
ALL_PADS_INFO = f"{ROOT}/pad/*/info"
ALL_VEHICLES_STATE = f"{ROOT}/vehicle/*/state"
REGISTRY_ALL = f"{ROOT}/registry/**"
REGISTRY_PADS = f"{ROOT}/registry/pads"
REGISTRY_PAD_ANY = f"{ROOT}/registry/pad/*"
"""Wildcard over every ``tland/registry/pad/{pad_id}`` (what the registry's queryable declares)."""


def sim_pad_plant(pad_id: str) -> str:
    """SIMULATION ONLY: ``tland/sim/pad/{pad_id}/plant``, where ``tland pad --sim`` publishes the
    true plant temperatures of padfw-sim (PlantState) for the thermal camera renderer."""
    return f"{ROOT}/sim/pad/{validate_id(pad_id, 'pad id')}/plant"


def sim_vehicle_camera(vehicle_id: str) -> str:
    """SIMULATION ONLY: ``tland/sim/vehicle/{vehicle_id}/camera``, where ``tland sim-fc`` publishes
    the rendered thermal frames (binary, see onboard.camera.sources) for ``tland onboard``."""
    return f"{ROOT}/sim/vehicle/{validate_id(vehicle_id, 'vehicle id')}/camera"


def registry_pad(pad_id: str) -> str:
    return f"{ROOT}/registry/pad/{validate_id(pad_id, 'pad id')}"


_PAD_KEY = re.compile(rf"^{ROOT}/pad/([^/]+)/(info|status|session|alive)(/.*)?$")


def pad_id_from_key(key: str) -> str:
    """The pad id in a concrete ``tland/pad/{pad_id}/...`` key (e.g. a liveliness token's)."""
    m = _PAD_KEY.match(str(key))
    if not m:
        raise InvalidIdError(f"{key!r} is not a tland pad key")
    return validate_id(m.group(1), "pad id")
