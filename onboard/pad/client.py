"""The vehicle's side of the pad contract (Zenoh): info, signed sessions, status, phase hints.

    client = PadClient(session, pad_id="pad-01", vehicle_id="uav-01", credentials=Credentials.load(KEY, TRUST, role=Role.VEHICLE))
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

Trust (protocol.trust): everything the client sends is signed by the vehicle's own key, and
everything it acts on (info, status, session replies, even the pad's error replies) must verify
as signed by pad ``pad_id`` in the fleet trust store, for the key it came on, fresh by the pad's
(boot epoch, seq). What does not verify is dropped and counted (``client.refusals``, logged once
per cause per minute); a query keeps waiting for a verified reply, so a rogue queryable's forged
grant or forged error does not decide anything.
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
from protocol.trust import Credentials, Refusals, Role, TrustError, Verified, Verifier, open_envelope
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


def _get_verified(session: zenoh.Session, selector: str, payload: bytes | None, timeout_s: float, model: type,
                  verifier: Verifier | None, pad_id: str, fresh: bool = True) -> Verified:
    """The first reply that verifies as ``model`` signed by pad ``pad_id`` for ``selector``;
    unverifiable replies (a rogue queryable's) are counted and skipped. A verified ErrorReply
    raises SessionError with the pad's reason. ``verifier=None``: the envelope is opened WITHOUT
    verification (the simulated world's renderer only, never a flying path)."""
    try:
        replies = session.get(selector, payload=payload, timeout=timeout_s, consolidation=zenoh.ConsolidationMode.NONE)
        for reply in replies:
            ok = reply.ok is not None
            raw = reply.ok.payload.to_bytes() if ok else (reply.err.payload.to_bytes() if reply.err is not None else b"")
            try:
                if verifier is None:
                    env = open_envelope(raw)
                    v = Verified(parse(model if ok else ErrorReply, env.payload), None, env.epoch, env.seq, env.stamp_s, raw)  # type: ignore[arg-type]
                else:
                    v = verifier.verify(raw, model if ok else ErrorReply, key_expr=selector, role=Role.PAD, id=pad_id,
                                        fresh=fresh)
            except (TrustError, MessageValidationError):
                continue
            if ok:
                return v
            e = v.message
            detail = e.error + ("".join(f"; {d}" for d in e.details))
            raise SessionError(f"{selector}: {detail}", reason=detail)
    except zenoh.ZError as exc:
        raise PadLinkError(f"query {selector} failed: {exc}") from exc
    raise PadLinkError(f"no verified answer from {selector} within {timeout_s:g} s")


def fetch_pad_info(session: zenoh.Session, pad_id: str, timeout_s: float = DEFAULT_QUERY_TIMEOUT_S,
                   verifier: Verifier | None = None) -> PadInfo:
    """The pad's info, verified with ``verifier`` (the client passes one; ``None`` is for the
    simulated world only, which draws whatever pad it is told to)."""
    deadline = time.monotonic() + timeout_s
    last: Exception | None = None
    while time.monotonic() < deadline:
        try:
            return _get_verified(session, keys.pad_info(pad_id), None, min(2.0, max(0.2, deadline - time.monotonic())),
                                 PadInfo, verifier, pad_id).message
        except PadLinkError as exc:
            last = exc
            time.sleep(0.2)
        except SessionError as exc:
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
    def __init__(self, session: zenoh.Session, *, pad_id: str, vehicle_id: str, credentials: Credentials | None = None,
                 status_max_age_s: float = DEFAULT_STATUS_MAX_AGE_S, query_timeout_s: float = DEFAULT_QUERY_TIMEOUT_S,
                 wall: Callable[[], float] = time.time, monotonic: Callable[[], float] = time.monotonic,
                 fleet_key: Credentials | None = None) -> None:
        """``credentials``: the vehicle's signer and the fleet trust store (``fleet_key`` is its
        old name, kept while callers move over; a bare shared key is refused)."""
        keys.validate_id(pad_id, "pad id")
        keys.validate_id(vehicle_id, "vehicle id")
        creds = credentials if credentials is not None else fleet_key
        if not isinstance(creds, Credentials):
            raise TypeError("PadClient needs the vehicle's credentials (protocol.trust.Credentials: its own key and "
                            "the fleet trust store), not a shared fleet key")
        if creds.identity.role is not Role.VEHICLE or creds.identity.id != vehicle_id:
            raise TypeError(f"the credentials are {creds.identity}, this client is vehicle {vehicle_id}")
        self.session = session
        self.pad_id = pad_id
        self.vehicle_id = vehicle_id
        self.credentials = creds
        self._signer = creds.signer
        self.verifier = creds.verifier(f"vehicle {vehicle_id} <- pad {pad_id}", wall=wall)
        self.status_max_age_s = status_max_age_s
        self.query_timeout_s = query_timeout_s
        self._wall = wall
        self._mono = monotonic
        self.info: PadInfo | None = None
        self.grant: Grant | None = None
        self._status: PadStatus | None = None
        self._status_ver: Verified[PadStatus] | None = None
        self._status_rx_s: float | None = None
        self._lock = threading.Lock()
        self._sub = None
        self.events: list[str] = []
        self.bad_status = 0

    # ------------------------------------------------------------------ info and status
    @property
    def refusals(self) -> Refusals:
        return self.verifier.refusals

    def fetch_info(self) -> PadInfo:
        info = fetch_pad_info(self.session, self.pad_id, self.query_timeout_s, verifier=self.verifier)
        if info.pad_id != self.pad_id:
            raise PadInfoError(f"asked pad {self.pad_id}, info is for {info.pad_id}")
        check_geometry(info)
        self.info = info
        return info

    def start(self) -> PadClient:
        if self._sub is None:
            self._sub = self.session.declare_subscriber(keys.pad_status(self.pad_id), self._on_status)
            try:  # the status is also a latest-value queryable: do not wait for the next publication
                self._take_verified(_get_verified(self.session, keys.pad_status(self.pad_id), None, 1.0, PadStatus,
                                                  self.verifier, self.pad_id))
            except (PadLinkError, SessionError):
                pass
        return self

    def _on_status(self, sample: zenoh.Sample) -> None:
        self._take_status(sample.payload.to_bytes())

    def _take_status(self, raw: bytes) -> None:
        try:
            v = self.verifier.verify(raw, PadStatus, key_expr=keys.pad_status(self.pad_id), role=Role.PAD, id=self.pad_id)
        except TrustError:
            self.bad_status += 1
            return
        self._take_verified(v)

    def _take_verified(self, v: Verified[PadStatus]) -> None:
        if v.message.pad_id != self.pad_id:
            return
        with self._lock:
            cur = self._status_ver
            # order by the signed (epoch, seq), never by the payload's own seq: the verifier let
            # this one through, so a new epoch is newer; within an epoch a late one is older
            if cur is not None and v.epoch == cur.epoch and v.seq < cur.seq:
                return
            self._status_ver = v
            self._status = v.message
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
                             session_id=session_id, nonce=secrets.token_urlsafe(12), stamp_s=self._wall())
        k = keys.pad_session(self.pad_id)
        rep = _get_verified(self.session, k, self._signer.sign_message(req, k), self.query_timeout_s, SessionReply,
                            self.verifier, self.pad_id).message
        if rep.nonce != req.nonce or rep.vehicle_id != self.vehicle_id:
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
            k = keys.pad_session_phase(self.pad_id, g.session_id)
            self.session.put(k, self._signer.sign_message(hint, k))
        except zenoh.ZError as exc:
            self.events.append(f"phase hint failed: {exc}")

    def release(self) -> None:
        g = self.grant
        if g is None:
            return
        rel = SessionRelease(pad_id=self.pad_id, session_id=g.session_id, vehicle_id=self.vehicle_id, stamp_s=self._wall())
        try:
            k = keys.pad_session_release(self.pad_id, g.session_id)
            self.session.put(k, self._signer.sign_message(rel, k))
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
