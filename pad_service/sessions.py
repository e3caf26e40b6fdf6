"""Landing sessions: exclusive, leased reservations of the pad, signed by the vehicle's own key.

A vehicle sends a :class:`~protocol.messages.SessionRequest` to ``tland/pad/{pad_id}/session``:

    reserve  granted when the pad is free (or already held by the same vehicle); one vehicle
             at a time; the grant carries a session id and an expiry (Unix time) ``lease_s``
             ahead, which the vehicle must renew
    renew    by the holder, with its session id: moves the expiry ``lease_s`` ahead
    release  by the holder: frees the pad at once

Before a request may change anything it must pass, in this order (a failure raises
:class:`~pad_service.errors.SessionRefused`, which the Zenoh node turns into ``reply_err``):

    1. verify as a SessionRequest signed by a vehicle of the fleet (protocol.trust: signature over
       the exact bytes, the signer's key pinned or certified by the fleet root, not revoked, for
       this pad's session key, stamped within ``max_skew_s`` of the pad's clock, its (epoch, seq)
       not seen before): unsigned, forged, replayed and expired requests fail here
    2. name the signer as its vehicle_id and be addressed to this pad

Renew and release (requests or puts), phase hints and the vehicle's own state
(``tland/vehicle/{id}/state``, :meth:`SessionManager.apply_vehicle_state`) are accepted only when
signed by the key that holds the session (the key that reserved it), not merely by a vehicle
naming the right ids.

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
from protocol import keys
from protocol.messages import (
    Intent,
    PhaseHint,
    SessionAction,
    SessionRelease,
    SessionReply,
    SessionRequest,
    SessionSummary,
    VehiclePhase,
    VehicleState,
)
from protocol.trust import Identity, Role, TrustError, TrustStore, Verified, Verifier

DEFAULT_LEASE_S = 15.0
DEFAULT_MAX_SKEW_S = 30.0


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
    holder: Identity | None = None
    """The key that reserved the session: only it may renew, release or send hints."""
    phase: VehiclePhase | None = None
    height_m: float | None = None
    last_hint_mono_s: float | None = None
    vehicle_state: VehicleState | None = None
    """The holder's latest verified state (position and height in the pad frame), for dashboards."""
    vehicle_state_wall_s: float | None = None
    """When it arrived, on the pad's clock (the vehicle's own stamp may be skewed)."""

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

    def __init__(self, *, pad_id: str, trust: TrustStore, clock: Clock, config: SessionConfig = SessionConfig(),
                 on_event: Callable[[SessionEvent], None] | None = None):
        self.pad_id = pad_id
        self.verifier = Verifier(trust, name=f"pad {pad_id} sessions", window_s=config.max_skew_s, wall=clock.wall_s,
                                 monotonic=clock.monotonic_s)
        self._clock = clock
        self.config = config
        self._on_event = on_event
        self._lock = threading.Lock()
        self._current: Session | None = None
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
    def verify_request(self, payload: bytes | None) -> Verified[SessionRequest]:
        """Verify a signed SessionRequest; SessionRefused (counted, logged once per cause) if not."""
        if not payload:
            self.verifier.refusals.add("unsigned", "empty session request")
            raise self._reject("empty payload: a signed SessionRequest is required", quiet=True)
        try:
            v = self.verifier.verify(payload, SessionRequest, key_expr=keys.pad_session(self.pad_id), role=Role.VEHICLE)
        except TrustError as exc:
            raise self._reject(f"request not accepted: {exc}", quiet=True) from None
        req = v.message
        if req.vehicle_id != v.signer.id:
            why = f"request names vehicle {req.vehicle_id!r} but is signed by {v.signer}"
            self.verifier.refusals.add("wrong-signer", why)
            raise self._reject(why, req, quiet=True)
        if req.pad_id != self.pad_id:
            raise self._reject(f"request is for pad {req.pad_id!r}, this is {self.pad_id!r}", req)
        return v

    def handle_bytes(self, payload: bytes | None) -> SessionReply:
        """Verify and decide. Raises SessionRefused for anything that must get reply_err."""
        return self.handle(self.verify_request(payload))

    def handle(self, v: Verified[SessionRequest]) -> SessionReply:
        req = v.message
        with self._lock:
            self._expire_locked()
            if req.action is SessionAction.RESERVE:
                reply = self._reserve_locked(req, v.signer)
            elif req.action is SessionAction.RENEW:
                reply = self._renew_locked(req, v.signer)
            else:
                reply = self._release_locked(req, req.session_id, v.signer)
        return reply

    def verify_put(self, payload: bytes, model: type, key_expr: str) -> Verified | None:
        """A signed PhaseHint / SessionRelease put, or None (counted) if it does not verify."""
        try:
            v = self.verifier.verify(payload, model, key_expr=key_expr, role=Role.VEHICLE)
        except TrustError:
            return None
        if v.message.vehicle_id != v.signer.id or v.message.pad_id != self.pad_id:
            self.verifier.refusals.add("wrong-signer", f"{model.__name__} names {v.message.vehicle_id}, signed by {v.signer}")
            return None
        return v

    def _holds(self, s: Session | None, session_id: str | None, signer: Identity) -> bool:
        return (s is not None and s.session_id == session_id and s.vehicle_id == signer.id
                and s.holder is not None and s.holder.public_key == signer.public_key)

    def apply_phase(self, v: Verified[PhaseHint]) -> bool:
        """A verified phase hint: applied only if its signer holds the live session it names."""
        hint = v.message
        with self._lock:
            self._expire_locked()
            s = self._current
            if not self._holds(s, hint.session_id, v.signer):
                self.verifier.refusals.add("not-holder", f"phase hint for {hint.session_id} from {v.signer}")
                return False
            assert s is not None
            s.phase, s.height_m, s.last_hint_mono_s = hint.phase, hint.height_m, self._clock.monotonic_s()
        return True

    def verify_vehicle_state(self, payload: bytes, key_expr: str) -> Verified[VehicleState] | None:
        """A signed VehicleState for this pad from the vehicle its key names, or None (counted)."""
        try:
            v = self.verifier.verify(payload, VehicleState, key_expr=key_expr, role=Role.VEHICLE)
        except TrustError:
            return None
        st = v.message
        if st.vehicle_id != v.signer.id:
            self.verifier.refusals.add("wrong-signer", f"VehicleState names {st.vehicle_id}, signed by {v.signer}")
            return None
        if st.pad_id != self.pad_id:
            self.verifier.refusals.add("other-pad", f"VehicleState of {st.vehicle_id} is for pad {st.pad_id}")
            return None
        return v

    def apply_vehicle_state(self, v: Verified[VehicleState]) -> bool:
        """A verified vehicle state: kept only if its signer holds the live session it names."""
        st = v.message
        with self._lock:
            self._expire_locked()
            s = self._current
            if not self._holds(s, st.session_id, v.signer):
                self.verifier.refusals.add("not-holder", f"vehicle state for session {st.session_id} from {v.signer}")
                return False
            assert s is not None
            s.vehicle_state, s.vehicle_state_wall_s = st, self._clock.wall_s()
        return True

    def release_put(self, v: Verified[SessionRelease]) -> bool:
        """A verified SessionRelease put (``.../session/{id}/release``) from the holder."""
        rel = v.message
        with self._lock:
            if not self._holds(self._current, rel.session_id, v.signer):
                self.verifier.refusals.add("not-holder", f"release of {rel.session_id} from {v.signer}")
                return False
            self._end_locked("released", f"vehicle {rel.vehicle_id} released session {rel.session_id}")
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

    def _reserve_locked(self, req: SessionRequest, signer: Identity) -> SessionReply:
        cur = self._current
        if cur is not None and (cur.vehicle_id != req.vehicle_id or cur.holder is None
                                or cur.holder.public_key != signer.public_key):
            left = cur.expires_mono_s - self._clock.monotonic_s()
            return self._refuse(req, f"pad is reserved by vehicle {cur.vehicle_id} for {cur.intent.value} (lease ends in {left:.1f} s)")
        if cur is not None:  # the holder asks again (e.g. it lost the reply): extend, same id
            self._extend_locked(cur)
            self._emit(SessionEvent(kind="renewed", message=f"vehicle {req.vehicle_id} reserved again: session {cur.session_id} extended",
                                    vehicle_id=req.vehicle_id, session_id=cur.session_id))
            return self._reply(req, granted=True, session=cur)
        now = self._clock.monotonic_s()
        s = Session(session_id=secrets.token_hex(8), vehicle_id=req.vehicle_id, intent=req.intent,
                    granted_mono_s=now, expires_mono_s=0.0, expires_wall_s=0.0, holder=signer)
        self._extend_locked(s)
        self._current = s
        self._history.appendleft({"session_id": s.session_id, "vehicle_id": s.vehicle_id, "intent": s.intent.value,
                                  "granted_s": self._clock.wall_s(), "ended_s": None, "end": None})
        self._emit(SessionEvent(kind="granted", message=f"session {s.session_id} granted to vehicle {req.vehicle_id} for {req.intent.value}",
                                vehicle_id=req.vehicle_id, session_id=s.session_id))
        return self._reply(req, granted=True, session=s)

    def _renew_locked(self, req: SessionRequest, signer: Identity) -> SessionReply:
        cur = self._current
        if not self._holds(cur, req.session_id, signer):
            return self._refuse(req, f"no live session {req.session_id} held by vehicle {req.vehicle_id} (expired or released?)")
        assert cur is not None
        self._extend_locked(cur)
        self._emit(SessionEvent(kind="renewed", message=f"session {cur.session_id} renewed by {req.vehicle_id}",
                                vehicle_id=req.vehicle_id, session_id=cur.session_id))
        return self._reply(req, granted=True, session=cur)

    def _release_locked(self, req: SessionRequest, session_id: str | None, signer: Identity) -> SessionReply:
        cur = self._current
        if not self._holds(cur, session_id, signer):
            return self._refuse(req, f"no live session {session_id} held by vehicle {req.vehicle_id}")
        assert cur is not None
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

    def _reject(self, reason: str, req: SessionRequest | None = None, *, quiet: bool = False) -> SessionRefused:
        # An unverifiable request is counted by the verifier (and logged once per cause); only the
        # requests of real fleet vehicles become events, so a flood cannot fill the event log.
        if not quiet:
            self._emit(SessionEvent(kind="rejected", message=f"session request rejected: {reason}",
                                    vehicle_id=req.vehicle_id if req else None))
        return SessionRefused(reason)

    def _emit(self, event: SessionEvent) -> None:
        if self._on_event is not None:
            try:
                self._on_event(event)
            except Exception:  # an observer must not break the decision
                pass
