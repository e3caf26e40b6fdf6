"""Landing sessions: exclusive, leased reservations of the pad, signed with the fleet key.

A vehicle sends a :class:`~protocol.messages.SessionRequest` to ``tland/pad/{pad_id}/session``:

    reserve  granted when the pad is free (or already held by the same vehicle); one vehicle
             at a time; the grant carries a session id and an expiry (Unix time) ``lease_s``
             ahead, which the vehicle must renew
    renew    by the holder, with its session id: moves the expiry ``lease_s`` ahead
    release  by the holder: frees the pad at once

Before a request may change anything it must pass, in this order (a failure raises
:class:`~pad_service.errors.SessionRefused`, which the Zenoh node turns into ``reply_err``):

    1. parse as a SessionRequest (schema, ids, fields)
    2. be addressed to this pad
    3. carry a valid HMAC-SHA256 signature with the fleet key over ``signing_payload()``
       (an unsigned request has the all-zero signature and fails here)
    4. be stamped within ``max_skew_s`` of the pad's wall clock (expired or from the future)
    5. carry a nonce the pad has not seen within the skew window (replay)

A well-formed, authentic request that cannot be granted (pad busy, wrong session id) gets a
normal :class:`~protocol.messages.SessionReply` with ``granted=False`` and a reason. All of it
runs under one lock, so concurrent requests are decided one after another: of N simultaneous
reserves exactly one wins.
"""

from __future__ import annotations

import collections
import dataclasses
import secrets
import threading
from collections.abc import Callable

from pad_service.clock import Clock
from pad_service.errors import SessionRefused
from protocol.errors import MessageValidationError
from protocol.messages import (
    Intent,
    PhaseHint,
    SessionAction,
    SessionReply,
    SessionRequest,
    SessionSummary,
    VehiclePhase,
    parse,
)

DEFAULT_LEASE_S = 15.0
DEFAULT_MAX_SKEW_S = 30.0
NONCE_CACHE_MAX = 65536


@dataclasses.dataclass(frozen=True, kw_only=True)
class SessionConfig:
    lease_s: float = DEFAULT_LEASE_S
    max_skew_s: float = DEFAULT_MAX_SKEW_S

    def __post_init__(self) -> None:
        if not 0 < self.lease_s <= 3600:
            raise ValueError(f"lease_s must be in (0, 3600] s, got {self.lease_s}")
        if not 0 < self.max_skew_s <= 3600:
            raise ValueError(f"max_skew_s must be in (0, 3600] s, got {self.max_skew_s}")


@dataclasses.dataclass
class Session:
    session_id: str
    vehicle_id: str
    intent: Intent
    granted_mono_s: float
    expires_mono_s: float
    expires_wall_s: float
    phase: VehiclePhase | None = None
    height_m: float | None = None
    last_hint_mono_s: float | None = None

    def summary(self) -> SessionSummary:
        return SessionSummary(session_id=self.session_id, vehicle_id=self.vehicle_id, intent=self.intent,
                              expires_s=self.expires_wall_s, phase=self.phase, height_m=self.height_m)


@dataclasses.dataclass(frozen=True, kw_only=True)
class SessionEvent:
    kind: str  # "granted", "renewed", "released", "expired", "refused", "rejected", "phase"
    message: str
    session_id: str | None = None
    vehicle_id: str | None = None


class SessionManager:
    """Decides session requests for one pad. Thread-safe (Zenoh calls it from its own threads)."""

    def __init__(self, *, pad_id: str, fleet_key: bytes, clock: Clock, config: SessionConfig = SessionConfig(),
                 on_event: Callable[[SessionEvent], None] | None = None):
        if len(fleet_key) < 16:
            raise ValueError("the fleet key must be at least 16 bytes")
        self.pad_id = pad_id
        self._key = fleet_key
        self._clock = clock
        self.config = config
        self._on_event = on_event
        self._lock = threading.Lock()
        self._current: Session | None = None
        self._nonces: collections.OrderedDict[str, float] = collections.OrderedDict()
        self._history: collections.deque[dict] = collections.deque(maxlen=50)

    # ---- queries ------------------------------------------------------------------------------
    def current(self) -> Session | None:
        with self._lock:
            self._expire_locked()
            return dataclasses.replace(self._current) if self._current else None

    def history(self) -> list[dict]:
        with self._lock:
            return list(self._history)

    def expire(self) -> None:
        """Drop the session if its lease ran out (the service calls this every cycle)."""
        with self._lock:
            self._expire_locked()

    # ---- the request path -----------------------------------------------------------------------
    def handle_bytes(self, payload: bytes | None) -> SessionReply:
        """Parse, verify and decide. Raises SessionRefused for anything that must get reply_err."""
        if not payload:
            raise self._reject("empty payload: a SessionRequest is required")
        try:
            req = parse(SessionRequest, payload)
        except MessageValidationError as exc:
            raise self._reject(f"malformed request: {exc}") from None
        return self.handle(req)

    def handle(self, req: SessionRequest) -> SessionReply:
        if req.pad_id != self.pad_id:
            raise self._reject(f"request is for pad {req.pad_id!r}, this is {self.pad_id!r}", req)
        if not req.signature_valid(self._key):
            raise self._reject("bad or missing signature (HMAC-SHA256 with the fleet key)", req)
        now_wall = self._clock.wall_s()
        skew = req.stamp_s - now_wall
        if abs(skew) > self.config.max_skew_s:
            what = "expired" if skew < 0 else "from the future"
            raise self._reject(f"request {what}: stamped {skew:+.1f} s from the pad clock (limit {self.config.max_skew_s:g} s)", req)
        with self._lock:
            self._forget_old_nonces_locked(now_wall)
            if req.nonce in self._nonces:
                raise self._reject(f"replayed nonce {req.nonce!r}", req)
            self._nonces[req.nonce] = req.stamp_s
            while len(self._nonces) > NONCE_CACHE_MAX:
                self._nonces.popitem(last=False)
            self._expire_locked()
            if req.action is SessionAction.RESERVE:
                reply = self._reserve_locked(req)
            elif req.action is SessionAction.RENEW:
                reply = self._renew_locked(req)
            else:
                reply = self._release_locked(req, req.session_id)
        return reply

    def apply_phase(self, hint: PhaseHint) -> bool:
        """A phase hint from the holder (unsigned put: it must name the live session and vehicle)."""
        with self._lock:
            self._expire_locked()
            s = self._current
            if s is None or hint.session_id != s.session_id or hint.vehicle_id != s.vehicle_id or hint.pad_id != self.pad_id:
                return False
            s.phase, s.height_m, s.last_hint_mono_s = hint.phase, hint.height_m, self._clock.monotonic_s()
        return True

    def release_put(self, *, session_id: str, vehicle_id: str) -> bool:
        """A SessionRelease put (``.../session/{id}/release``)."""
        with self._lock:
            s = self._current
            if s is None or s.session_id != session_id or s.vehicle_id != vehicle_id:
                return False
            self._end_locked("released", f"vehicle {vehicle_id} released session {session_id}")
        return True

    def force_release(self, reason: str) -> None:
        with self._lock:
            if self._current is not None:
                self._end_locked("released", reason)

    # ---- internals ----------------------------------------------------------------------------
    def _reply(self, req: SessionRequest, *, granted: bool, session: Session | None = None, reason: str | None = None) -> SessionReply:
        return SessionReply(pad_id=self.pad_id, vehicle_id=req.vehicle_id, nonce=req.nonce, action=req.action, granted=granted,
                            session_id=session.session_id if session else req.session_id,
                            expires_s=session.expires_wall_s if session else None,
                            lease_s=self.config.lease_s if session else None, reason=reason)

    def _refuse(self, req: SessionRequest, reason: str) -> SessionReply:
        self._emit(SessionEvent(kind="refused", message=f"{req.action.value} by {req.vehicle_id} refused: {reason}",
                                vehicle_id=req.vehicle_id, session_id=req.session_id))
        return self._reply(req, granted=False, reason=reason)

    def _reserve_locked(self, req: SessionRequest) -> SessionReply:
        cur = self._current
        if cur is not None and cur.vehicle_id != req.vehicle_id:
            left = cur.expires_mono_s - self._clock.monotonic_s()
            return self._refuse(req, f"pad is reserved by vehicle {cur.vehicle_id} for {cur.intent.value} (lease ends in {left:.1f} s)")
        if cur is not None:  # the holder asks again (e.g. it lost the reply): extend, same id
            self._extend_locked(cur)
            self._emit(SessionEvent(kind="renewed", message=f"vehicle {req.vehicle_id} reserved again: session {cur.session_id} extended",
                                    vehicle_id=req.vehicle_id, session_id=cur.session_id))
            return self._reply(req, granted=True, session=cur)
        now = self._clock.monotonic_s()
        s = Session(session_id=secrets.token_hex(8), vehicle_id=req.vehicle_id, intent=req.intent,
                    granted_mono_s=now, expires_mono_s=0.0, expires_wall_s=0.0)
        self._extend_locked(s)
        self._current = s
        self._history.appendleft({"session_id": s.session_id, "vehicle_id": s.vehicle_id, "intent": s.intent.value,
                                  "granted_s": self._clock.wall_s(), "ended_s": None, "end": None})
        self._emit(SessionEvent(kind="granted", message=f"session {s.session_id} granted to vehicle {req.vehicle_id} for {req.intent.value}",
                                vehicle_id=req.vehicle_id, session_id=s.session_id))
        return self._reply(req, granted=True, session=s)

    def _renew_locked(self, req: SessionRequest) -> SessionReply:
        cur = self._current
        if cur is None or cur.session_id != req.session_id or cur.vehicle_id != req.vehicle_id:
            return self._refuse(req, f"no live session {req.session_id} held by vehicle {req.vehicle_id} (expired or released?)")
        self._extend_locked(cur)
        self._emit(SessionEvent(kind="renewed", message=f"session {cur.session_id} renewed by {req.vehicle_id}",
                                vehicle_id=req.vehicle_id, session_id=cur.session_id))
        return self._reply(req, granted=True, session=cur)

    def _release_locked(self, req: SessionRequest, session_id: str | None) -> SessionReply:
        cur = self._current
        if cur is None or cur.session_id != session_id or cur.vehicle_id != req.vehicle_id:
            return self._refuse(req, f"no live session {session_id} held by vehicle {req.vehicle_id}")
        self._end_locked("released", f"vehicle {req.vehicle_id} released session {cur.session_id}")
        return self._reply(req, granted=True)

    def _extend_locked(self, s: Session) -> None:
        s.expires_mono_s = self._clock.monotonic_s() + self.config.lease_s
        s.expires_wall_s = self._clock.wall_s() + self.config.lease_s

    def _expire_locked(self) -> None:
        s = self._current
        if s is not None and self._clock.monotonic_s() >= s.expires_mono_s:
            self._end_locked("expired", f"session {s.session_id} of vehicle {s.vehicle_id} expired (not renewed)")

    def _end_locked(self, how: str, message: str) -> None:
        s = self._current
        assert s is not None
        self._current = None
        for h in self._history:
            if h["session_id"] == s.session_id:
                h["ended_s"], h["end"] = self._clock.wall_s(), how
                break
        self._emit(SessionEvent(kind=how, message=message, vehicle_id=s.vehicle_id, session_id=s.session_id))

    def _forget_old_nonces_locked(self, now_wall: float) -> None:
        # A nonce older than the skew window cannot come back: its stamp would be refused.
        horizon = now_wall - 2 * self.config.max_skew_s
        while self._nonces:
            nonce, stamp = next(iter(self._nonces.items()))
            if stamp >= horizon:
                break
            self._nonces.popitem(last=False)

    def _reject(self, reason: str, req: SessionRequest | None = None) -> SessionRefused:
        self._emit(SessionEvent(kind="rejected", message=f"session request rejected: {reason}",
                                vehicle_id=req.vehicle_id if req else None))
        return SessionRefused(reason)

    def _emit(self, event: SessionEvent) -> None:
        if self._on_event is not None:
            try:
                self._on_event(event)
            except Exception:  # an observer must not break the decision
                pass
