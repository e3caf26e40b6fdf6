"""Divert support: ask the fleet registry which pads are ready near the vehicle.

    nearest_ready_pads(session_or_config, lat_deg, lon_deg, radius_m, limit=5)
        -> list[RegistryPadRecord], nearest first, each with distance_m
    choose_divert_pad(session_or_config, lat_deg, lon_deg, current_pad_id=..., vehicle_id=...,
                      config=DivertConfig(radius_m=...)) -> DivertChoice(pad | None, alternatives, reason)

One Zenoh query to ``tland/registry/pads?near=LAT,LON;radius_m=R;ready=true;online=true;limit=N``
(:data:`protocol.keys.REGISTRY_PADS`). The registry counts a pad as ready only when it is online
and its last READY status is fresh. By default pads held by another vehicle's session are left
out too (``vehicle_id`` = ours is kept: we may already hold the pad we divert to), and
``exclude`` drops pads by id (the pad that just refused us). Guidance calls this when its pad is
not ready or is reserved by someone else; it must never block the control loop, so call it from
the link thread with a short ``timeout_s`` and treat :class:`RegistryUnavailable` as "no divert
target, keep holding".

Trust: the answer must verify as signed by a registry of the fleet (``trust``, the vehicle's
trust store), and each pad in it must carry its own signed info and a signed status that
verifies as that pad's, READY and no older than ``max_status_age_s`` by the pad's own stamp;
the pad's verified records replace the registry's copies. Anything else is dropped, so a rogue
or compromised registry can reorder real pads but never add one, make one ready or move it.
Without a trust store there is no divert target.

Errors::

    DivertError               base (a RuntimeError)
    ├── RegistryUnavailable   no registry answered within timeout_s
    └── RegistryRefused       the registry answered with an ErrorReply (bad parameters)
"""

from __future__ import annotations

import base64
import math
import time
from collections.abc import Iterable
from dataclasses import dataclass

import zenoh

from protocol import keys
from protocol.messages import (
    REGISTRY_MAX_LIMIT,
    ErrorReply,
    PadInfo,
    PadState,
    PadStatus,
    RegistryAnswer,
    RegistryPadRecord,
)
from protocol.trust import Role, TrustError, TrustStore, Verifier
from protocol.zenoh_config import open_error

DEFAULT_LIMIT = 5
DEFAULT_TIMEOUT_S = 2.0
DEFAULT_DIVERT_RADIUS_M = 5_000.0
DEFAULT_MAX_STATUS_AGE_S = 10.0
"""A divert target's signed READY status may be at most this old (by the pad's own stamp)."""


class DivertError(RuntimeError):
    """The divert query failed."""


class RegistryUnavailable(DivertError):
    """No registry answered."""


class RegistryRefused(DivertError):
    """The registry refused the query; ``reply`` is its ErrorReply (or None if unparsable)."""

    def __init__(self, message: str, reply: ErrorReply | None):
        super().__init__(message)
        self.reply = reply


def registry_selector(lat_deg: float, lon_deg: float, radius_m: float, limit: int) -> str:
    """The selector of the query (parameters as RegistryQuery.from_params reads them)."""
    for name, v in (("lat_deg", lat_deg), ("lon_deg", lon_deg), ("radius_m", radius_m)):
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {v!r}")
    if not radius_m > 0:
        raise ValueError(f"radius_m must be > 0, got {radius_m!r}")
    if not 1 <= limit <= REGISTRY_MAX_LIMIT:
        raise ValueError(f"limit must be 1..{REGISTRY_MAX_LIMIT}, got {limit!r}")
    return (f"{keys.REGISTRY_PADS}?near={lat_deg:.7f},{lon_deg:.7f};radius_m={radius_m:.1f};"
            f"ready=true;online=true;limit={limit}")


def _query(session: zenoh.Session, selector: str, timeout_s: float, verifier: Verifier) -> RegistryAnswer:
    refusal: RegistryRefused | None = None
    try:
        replies = session.get(selector, timeout=timeout_s, consolidation=zenoh.ConsolidationMode.NONE)
        for reply in replies:
            ok = reply.ok is not None
            raw = reply.ok.payload.to_bytes() if ok else reply.err.payload.to_bytes()
            try:
                v = verifier.verify(raw, RegistryAnswer if ok else ErrorReply, key_expr=keys.REGISTRY_PADS, role=Role.REGISTRY)
            except TrustError as exc:
                refusal = refusal or RegistryRefused(f"registry answer does not verify: {exc}", None)
                continue
            if ok:
                return v.message
            err = v.message
            refusal = RegistryRefused(f"registry refused {selector!r}: {err.error}: {'; '.join(err.details)}", err)
    except zenoh.ZError as exc:
        raise RegistryUnavailable(f"query {selector!r} failed: {exc}") from exc
    if refusal is not None:
        raise refusal
    raise RegistryUnavailable(f"no registry answered {keys.REGISTRY_PADS} within {timeout_s:g} s")


def _verified_record(rec: RegistryPadRecord, verifier: Verifier, max_status_age_s: float) -> RegistryPadRecord | None:
    """``rec`` with the pad's own verified info and status, or None if they do not verify, or the
    status is not a fresh READY."""
    if not rec.info_signed or not rec.status_signed:
        verifier.refusals.add("unsigned", f"registry record of {rec.pad_id} without the pad's signed records")
        return None
    try:
        info = verifier.verify(base64.b64decode(rec.info_signed), PadInfo, key_expr=keys.pad_info(rec.pad_id),
                               role=Role.PAD, id=rec.pad_id, fresh=False)
        st = verifier.verify(base64.b64decode(rec.status_signed), PadStatus, key_expr=keys.pad_status(rec.pad_id),
                             role=Role.PAD, id=rec.pad_id, fresh=False)
    except (TrustError, ValueError):
        return None
    if info.message.pad_id != rec.pad_id or st.message.pad_id != rec.pad_id:
        return None
    age = time.time() - st.stamp_s
    if st.message.state is not PadState.READY or not -5.0 <= age <= max_status_age_s:
        return None
    return rec.model_copy(update={"info": info.message, "last_status": st.message})


def nearest_ready_pads(
    session_or_config: zenoh.Session | zenoh.Config,
    lat_deg: float,
    lon_deg: float,
    radius_m: float,
    limit: int = DEFAULT_LIMIT,
    *,
    vehicle_id: str | None = None,
    exclude: Iterable[str] = (),
    include_reserved: bool = False,
    timeout_s: float = DEFAULT_TIMEOUT_S,
    trust: TrustStore | Verifier | None = None,
    max_status_age_s: float = DEFAULT_MAX_STATUS_AGE_S,
) -> list[RegistryPadRecord]:
    """Ready pads within ``radius_m`` of (lat, lon), nearest first, at most ``limit``.

    ``session_or_config``: an open Zenoh session (the onboard link's), or a Config to open a
    short-lived session for this one query. Pads reserved by a vehicle other than
    ``vehicle_id`` are dropped unless ``include_reserved``; pads in ``exclude`` are dropped.
    ``trust``: the fleet trust store (or a Verifier on it) the answer and every pad in it must
    verify against (see the module docstring); without it: DivertError.
    Raises ValueError for bad arguments, RegistryUnavailable, RegistryRefused, DivertError.
    """
    if trust is None:
        raise DivertError("no trust store to verify the registry's answer and its pads against")
    verifier = trust if isinstance(trust, Verifier) else Verifier(trust, name="divert")
    if not 1 <= limit <= REGISTRY_MAX_LIMIT:
        raise ValueError(f"limit must be 1..{REGISTRY_MAX_LIMIT}, got {limit!r}")
    skip = set(exclude)
    # Ask for more than needed, since reserved / excluded pads are dropped here.
    ask = limit if include_reserved and not skip else min(REGISTRY_MAX_LIMIT, max(4 * limit, limit + len(skip) + 16))
    selector = registry_selector(lat_deg, lon_deg, radius_m, ask)
    if isinstance(session_or_config, zenoh.Config):
        try:
            session = zenoh.open(session_or_config)
        except zenoh.ZError as exc:
            raise RegistryUnavailable(open_error(exc)) from exc
        try:
            answer = _query(session, selector, timeout_s, verifier)
        finally:
            session.close()
    else:
        answer = _query(session_or_config, selector, timeout_s, verifier)
    out: list[RegistryPadRecord] = []
    for rec_ in answer.pads:
        if rec_.pad_id in skip:
            continue
        rec = _verified_record(rec_, verifier, max_status_age_s)
        if rec is None:
            continue
        st = rec.last_status
        if not include_reserved and st is not None and st.session is not None and st.session.vehicle_id != vehicle_id:
            continue
        out.append(rec)
        if len(out) == limit:
            break
    return out


@dataclass(frozen=True, kw_only=True)
class DivertConfig:
    """The divert policy's tunables (e.g. ``[failsafe.divert]`` in the onboard config)."""

    radius_m: float = DEFAULT_DIVERT_RADIUS_M
    """Only pads within this great-circle distance (the vehicle's remaining range, with margin)."""
    timeout_s: float = DEFAULT_TIMEOUT_S
    limit: int = DEFAULT_LIMIT
    where: str = "divert"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.radius_m) and self.radius_m > 0):
            raise ValueError(f"{self.where}.radius_m must be > 0, got {self.radius_m!r}")
        if not (math.isfinite(self.timeout_s) and self.timeout_s > 0):
            raise ValueError(f"{self.where}.timeout_s must be > 0, got {self.timeout_s!r}")
        if not 1 <= self.limit <= REGISTRY_MAX_LIMIT:
            raise ValueError(f"{self.where}.limit must be 1..{REGISTRY_MAX_LIMIT}, got {self.limit!r}")


@dataclass(frozen=True)
class DivertChoice:
    """The pad to divert to (None: none), the alternatives after it, and why, for the log."""

    pad: RegistryPadRecord | None
    alternatives: tuple[RegistryPadRecord, ...]
    reason: str


def choose_divert_pad(
    session_or_config: zenoh.Session | zenoh.Config,
    lat_deg: float,
    lon_deg: float,
    *,
    current_pad_id: str | None,
    vehicle_id: str | None,
    config: DivertConfig = DivertConfig(),
    trust: TrustStore | Verifier | None = None,
) -> DivertChoice:
    """The nearest ready pad other than ``current_pad_id`` that nobody else holds.

    Never raises for registry trouble: a missing or refusing registry is a choice of None with
    the reason, so the failsafe falls back to its next policy (hold / climb / land in place).
    """
    try:
        pads = nearest_ready_pads(
            session_or_config, lat_deg, lon_deg, config.radius_m, config.limit,
            vehicle_id=vehicle_id, exclude=[current_pad_id] if current_pad_id else [], timeout_s=config.timeout_s,
            trust=trust,
        )
    except DivertError as exc:
        return DivertChoice(None, (), f"no divert target: {exc}")
    if not pads:
        return DivertChoice(None, (), f"no ready pad within {config.radius_m:.0f} m")
    best = pads[0]
    return DivertChoice(best, tuple(pads[1:]),
                        f"divert to {best.pad_id} ({best.info.name}) at {best.distance_m or 0.0:.0f} m")


__all__ = [
    "DivertChoice",
    "DivertConfig",
    "choose_divert_pad",
    "DivertError",
    "RegistryRefused",
    "RegistryUnavailable",
    "nearest_ready_pads",
    "registry_selector",
]
