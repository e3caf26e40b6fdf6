"""The vehicle's side of the pad contract (Zenoh): info, signed sessions, status, phase hints.

    client = PadClient(session, pad_id="pad-01", vehicle_id="uav-01", fleet_key=KEY)
    info = client.fetch_info()                    # PadInfo, geometry checked usable
    client.start()                                # subscribe to the pad's status
    grant = client.reserve(Intent.LANDING)        # SessionError with the pad's reason if refused
    client.tick()                                 # call often: renews the lease at half its life
    client.approach_allowed()                     # -> Gate(ok, reason): granted session AND fresh READY status
    client.send_phase(VehiclePhase.APPROACH, height_m=12.0)
    client.release()

Time: the pad stamps in Unix time and leases in wall seconds, so the client measures status age
and lease expiry on the wall clock (``wall``), whatever speed the vehicle's simulation runs at.
A status older than ``status_max_age_s`` counts as no status: the approach is not allowed on
stale information (DESIGN.md: "never descend blind").
"""

from __future__ import annotations

import secrets
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import zenoh

from onboard.pad.errors import PadInfoError, PadLinkError, SessionError
from protocol import keys
from protocol.errors import InvalidIdError, MessageValidationError
from protocol.messages import (
    ErrorReply,
    Intent,
    PadInfo,
    PadState,
    PadStatus,
    PhaseHint,
    SessionAction,
    SessionRelease,
    SessionReply,
    SessionRequest,
    VehiclePhase,
    parse,
)

DEFAULT_STATUS_MAX_AGE_S = 2.0
DEFAULT_QUERY_TIMEOUT_S = 3.0


@dataclass(frozen=True)
class Gate:
    ok: bool
    reason: str = ""


@dataclass(frozen=True)
class Grant:
    session_id: str
    intent: Intent
    expires_s: float
    """Unix time."""
    lease_s: float


def check_geometry(info: PadInfo) -> None:
    """Raise :class:`PadInfoError` unless perception can land on this pad: an ArUco plate for the
    last metre and at least three blobs for the association from height (paper section 4.3)."""
    problems = []
    if not info.aruco_markers():
        problems.append("no ArUco marker (needed below 1 m)")
    if len(info.blob_markers()) < 3:
        problems.append(f"{len(info.blob_markers())} blob marker(s), the association needs 3")
    if problems:
        raise PadInfoError(f"pad {info.pad_id} geometry is not usable for landing: " + "; ".join(problems))


def _get_one(session: zenoh.Session, selector: str, payload: bytes | None, timeout_s: float) -> bytes:
    try:
        replies = session.get(selector, payload=payload, timeout=timeout_s)
        for reply in replies:
            if reply.ok is not None:
                return reply.ok.payload.to_bytes()
            err = reply.err.payload.to_bytes() if reply.err is not None else b""
            try:
                e = parse(ErrorReply, err)
                detail = e.error + ("".join(f"; {d}" for d in e.details))
            except MessageValidationError:
                detail = err.decode(errors="replace")
            raise SessionError(f"{selector}: {detail}", reason=detail)
    except zenoh.ZError as exc:
        raise PadLinkError(f"query {selector} failed: {exc}") from exc
    raise PadLinkError(f"no answer from {selector} within {timeout_s:g} s")


def fetch_pad_info(session: zenoh.Session, pad_id: str, timeout_s: float = DEFAULT_QUERY_TIMEOUT_S) -> PadInfo:
    deadline = time.monotonic() + timeout_s
    last: Exception | None = None
    while time.monotonic() < deadline:
        try:
            raw = _get_one(session, keys.pad_info(pad_id), None, min(2.0, max(0.2, deadline - time.monotonic())))
            return parse(PadInfo, raw)
        except PadLinkError as exc:
            last = exc
            time.sleep(0.2)
        except (MessageValidationError, SessionError) as exc:
            raise PadInfoError(f"pad {pad_id} sent unusable info: {exc}") from exc
    raise PadLinkError(_no_info_answer(session, pad_id, timeout_s, last))


def _zenoh_peers(session: zenoh.Session) -> list[str]:
    """The remote endpoints this session is linked to (``tcp/127.0.0.1:7447``)."""
    try:
        return sorted({str(link.dst) for link in session.info.links()})
    except (zenoh.ZError, AttributeError):
        return []


def pads_seen(session: zenoh.Session, timeout_s: float = 1.0) -> list[str]:
    """The ids of the pads on the Zenoh network: their liveliness tokens, else their info queryables."""
    seen: set[str] = set()
    for getter, selector in ((session.liveliness().get, keys.ALL_PADS_ALIVE), (session.get, keys.ALL_PADS_INFO)):
        try:
            for reply in getter(selector, timeout=timeout_s):
                if reply.ok is not None:
                    try:
                        seen.add(keys.pad_id_from_key(str(reply.ok.key_expr)))
                    except InvalidIdError:
                        pass
        except zenoh.ZError:
            continue
        if seen:
            break
    return sorted(seen)


def _no_info_answer(session: zenoh.Session, pad_id: str, timeout_s: float, last: Exception | None) -> str:
    """Why no info came, in the words that tell a mistyped pad id from a wrong or missing endpoint."""
    peers = _zenoh_peers(session)
    where = ", ".join(peers) if peers else "the Zenoh network"
    seen = pads_seen(session)
    if seen:
        return f"pad {pad_id!r} did not answer on {where} within {timeout_s:g} s; pads seen: {', '.join(seen)}"
    if not peers:
        return (f"pad {pad_id!r} did not answer: no pad answered at all and no Zenoh peer is connected "
                f"(is --zenoh-connect right? the pad service listens on tcp/PAD_ADDRESS:7447)")
    return (f"pad {pad_id!r} did not answer on {where} within {timeout_s:g} s: no pad answered at all "
            f"(is --zenoh-connect right? {last})")


class PadClient:
    def __init__(self, session: zenoh.Session, *, pad_id: str, vehicle_id: str, fleet_key: bytes,
                 status_max_age_s: float = DEFAULT_STATUS_MAX_AGE_S, query_timeout_s: float = DEFAULT_QUERY_TIMEOUT_S,
                 wall: Callable[[], float] = time.time, monotonic: Callable[[], float] = time.monotonic) -> None:
        keys.validate_id(pad_id, "pad id")
        keys.validate_id(vehicle_id, "vehicle id")
        self.session = session
        self.pad_id = pad_id
        self.vehicle_id = vehicle_id
        self._key = fleet_key
        self.status_max_age_s = status_max_age_s
        self.query_timeout_s = query_timeout_s
        self._wall = wall
        self._mono = monotonic
        self.info: PadInfo | None = None
        self.grant: Grant | None = None
        self._status: PadStatus | None = None
        self._status_rx_s: float | None = None
        self._lock = threading.Lock()
        self._sub = None
        self.events: list[str] = []
        self.bad_status = 0

    # ------------------------------------------------------------------ info and status
    def fetch_info(self) -> PadInfo:
        info = fetch_pad_info(self.session, self.pad_id, self.query_timeout_s)
        if info.pad_id != self.pad_id:
            raise PadInfoError(f"asked pad {self.pad_id}, info is for {info.pad_id}")
        check_geometry(info)
        self.info = info
        return info

    def start(self) -> PadClient:
        if self._sub is None:
            self._sub = self.session.declare_subscriber(keys.pad_status(self.pad_id), self._on_status)
            try:  # the status is also a latest-value queryable: do not wait for the next publication
                self._take_status(_get_one(self.session, keys.pad_status(self.pad_id), None, 1.0))
            except (PadLinkError, SessionError):
                pass
        return self

    def _on_status(self, sample: zenoh.Sample) -> None:
        self._take_status(sample.payload.to_bytes())

    def _take_status(self, raw: bytes) -> None:
        try:
            st = parse(PadStatus, raw)
        except MessageValidationError:
            self.bad_status += 1
            return
        if st.pad_id != self.pad_id:
            return
        with self._lock:
            if self._status is not None and st.seq < self._status.seq and st.stamp_s <= self._status.stamp_s:
                return  # out of order
            self._status = st
            self._status_rx_s = self._mono()

    def status(self) -> tuple[PadStatus | None, float | None]:
        """Latest status and its age in seconds (None, None before the first)."""
        with self._lock:
            if self._status is None or self._status_rx_s is None:
                return None, None
            return self._status, self._mono() - self._status_rx_s

    def ready_fresh(self) -> Gate:
        st, age = self.status()
        if st is None or age is None:
            return Gate(False, "no pad status yet")
        if age > self.status_max_age_s:
            return Gate(False, f"pad status is {age:.1f} s old (bound {self.status_max_age_s:g} s)")
        if st.state is not PadState.READY:
            why = "; ".join(st.reasons or st.faults) or st.state.value
            return Gate(False, f"pad {st.state.value}: {why}")
        return Gate(True)

    def session_ok(self) -> Gate:
        g = self.grant
        if g is None:
            return Gate(False, "no session")
        if self._wall() >= g.expires_s:
            return Gate(False, f"session {g.session_id} expired")
        return Gate(True)

    def approach_allowed(self) -> Gate:
        s = self.session_ok()
        if not s.ok:
            return s
        return self.ready_fresh()

    # ------------------------------------------------------------------ sessions
    def _request(self, action: SessionAction, intent: Intent, session_id: str | None = None) -> SessionReply:
        req = SessionRequest(pad_id=self.pad_id, vehicle_id=self.vehicle_id, intent=intent, action=action,
                             session_id=session_id, nonce=secrets.token_urlsafe(12), stamp_s=self._wall()).signed(self._key)
        raw = _get_one(self.session, keys.pad_session(self.pad_id), req.to_bytes(), self.query_timeout_s)
        try:
            rep = parse(SessionReply, raw)
        except MessageValidationError as exc:
            raise SessionError(f"pad {self.pad_id} sent an invalid session reply: {exc}") from exc
        if rep.nonce != req.nonce:
            raise SessionError(f"pad {self.pad_id} answered another request (nonce mismatch)")
        return rep

    def reserve(self, intent: Intent) -> Grant:
        rep = self._request(SessionAction.RESERVE, intent)
        if not rep.granted:
            raise SessionError(f"pad {self.pad_id} refused the {intent.value} session: {rep.reason}", reason=rep.reason or "")
        lease = rep.lease_s or max(1.0, rep.expires_s - self._wall())
        self.grant = Grant(session_id=rep.session_id, intent=intent, expires_s=rep.expires_s, lease_s=lease)
        self.events.append(f"session {rep.session_id} granted for {intent.value}, lease {lease:.0f} s")
        return self.grant

    def renew(self) -> Grant:
        g = self.grant
        if g is None:
            raise SessionError("no session to renew")
        rep = self._request(SessionAction.RENEW, g.intent, g.session_id)
        if not rep.granted:
            self.grant = None
            raise SessionError(f"pad {self.pad_id} refused to renew session {g.session_id}: {rep.reason}", reason=rep.reason or "")
        self.grant = Grant(session_id=g.session_id, intent=g.intent, expires_s=rep.expires_s or g.expires_s,
                           lease_s=rep.lease_s or g.lease_s)
        return self.grant

    def tick(self) -> None:
        """Renew the lease once half of it is gone; a failed renewal drops the grant (and the gate)."""
        g = self.grant
        if g is None:
            return
        if g.expires_s - self._wall() < g.lease_s / 2.0:
            try:
                self.renew()
            except (SessionError, PadLinkError) as exc:
                self.events.append(f"renew failed: {exc}")
                if self._wall() >= g.expires_s:
                    self.grant = None

    def send_phase(self, phase: VehiclePhase, height_m: float | None = None) -> None:
        g = self.grant
        if g is None:
            return
        h = None if height_m is None else min(max(0.0, float(height_m)), 10000.0)
        hint = PhaseHint(pad_id=self.pad_id, session_id=g.session_id, vehicle_id=self.vehicle_id, phase=phase,
                         height_m=h, stamp_s=self._wall())
        try:
            self.session.put(keys.pad_session_phase(self.pad_id, g.session_id), hint.to_bytes())
        except zenoh.ZError as exc:
            self.events.append(f"phase hint failed: {exc}")

    def release(self) -> None:
        g = self.grant
        if g is None:
            return
        rel = SessionRelease(pad_id=self.pad_id, session_id=g.session_id, vehicle_id=self.vehicle_id, stamp_s=self._wall())
        try:
            self.session.put(keys.pad_session_release(self.pad_id, g.session_id), rel.to_bytes())
            self._request(SessionAction.RELEASE, g.intent, g.session_id)
        except (zenoh.ZError, SessionError, PadLinkError) as exc:
            self.events.append(f"release: {exc}")
        self.grant = None
        self.events.append(f"session {g.session_id} released")

    def close(self) -> None:
        if self._sub is not None:
            try:
                self._sub.undeclare()
            except zenoh.ZError:
                pass
            self._sub = None
