"""Sessions: requests signed by each vehicle's own key, replay protection, expiry, exclusivity
under concurrency, and renew/release/hints only from the key that holds the session."""

from __future__ import annotations

import threading
import uuid

import pytest

from pad_service.clock import ManualClock
from pad_service.errors import SessionRefused
from pad_service.sessions import SessionConfig, SessionManager
from protocol import keys
from protocol.messages import Intent, PhaseHint, SessionAction, SessionRelease, SessionRequest, VehiclePhase
from protocol.trust import Certificate, DeviceKey, Role, Signer, TrustStore

PAD = "pad-t"
LEASE_S = 10.0
ROOT = DeviceKey.generate(Role.ROOT, "fleet-t")
TRUST = TrustStore("fleet-t", ROOT.public_key)
_SIGNERS: dict[tuple[int, str, int], Signer] = {}


def signer(clock, vehicle: str, root: DeviceKey = ROOT) -> Signer:
    """One signer per vehicle per clock (one boot epoch), certified by ``root``."""
    s = _SIGNERS.get((id(clock), vehicle, id(root)))
    if s is None:
        k = DeviceKey.generate(Role.VEHICLE, vehicle)
        s = _SIGNERS[(id(clock), vehicle, id(root))] = Signer(k, Certificate.issue(root, root.id, k.identity, now_s=clock.wall_s()),
                                                             wall=clock.wall_s)
    return s


def make(clock=None, **kw):
    clock = clock or ManualClock()
    events = []
    mgr = SessionManager(pad_id=PAD, trust=TRUST, clock=clock, config=SessionConfig(lease_s=LEASE_S, max_skew_s=5.0),
                         on_event=events.append, **kw)
    return clock, mgr, events


def req(clock, vehicle="uav-1", action=SessionAction.RESERVE, session_id=None, stamp_s=None, pad=PAD, by=None) -> bytes:
    r = SessionRequest(pad_id=pad, vehicle_id=vehicle, intent=Intent.LANDING, action=action, session_id=session_id,
                       nonce=uuid.uuid4().hex, stamp_s=clock.wall_s() if stamp_s is None else stamp_s)
    return (by or signer(clock, vehicle)).sign_message(r, keys.pad_session(PAD))


def test_reserve_is_granted_with_a_session_id_and_expiry():
    clock, mgr, _ = make()
    reply = mgr.handle_bytes(req(clock))
    assert reply.granted and reply.session_id
    assert reply.expires_s == pytest.approx(clock.wall_s() + LEASE_S)
    assert mgr.current().vehicle_id == "uav-1"


def test_second_vehicle_is_refused_while_the_first_holds_the_pad():
    clock, mgr, _ = make()
    mgr.handle_bytes(req(clock, "uav-1"))
    reply = mgr.handle_bytes(req(clock, "uav-2"))
    assert not reply.granted and "uav-1" in reply.reason
    assert mgr.current().vehicle_id == "uav-1"


def test_fifty_concurrent_reserves_grant_exactly_one():
    clock, mgr, _ = make()
    requests = [req(clock, f"uav-{i:02d}") for i in range(50)]
    replies, errors = [], []
    barrier = threading.Barrier(50)

    def go(payload):
        barrier.wait()
        try:
            replies.append(mgr.handle_bytes(payload))
        except SessionRefused as exc:
            errors.append(exc)

    threads = [threading.Thread(target=go, args=(p,)) for p in requests]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    granted = [r for r in replies if r.granted]
    assert len(granted) == 1 and len(replies) == 50
    assert mgr.current().vehicle_id == granted[0].vehicle_id


def test_expiry_frees_the_pad_and_renew_keeps_it():
    clock, mgr, events = make()
    g = mgr.handle_bytes(req(clock, "uav-1"))
    clock.advance(LEASE_S * 0.8)
    r = mgr.handle_bytes(req(clock, "uav-1", SessionAction.RENEW, g.session_id))
    assert r.granted
    clock.advance(LEASE_S * 0.8)
    assert mgr.current() is not None  # renewed: still alive past the first lease
    clock.advance(LEASE_S * 0.3)
    assert mgr.current() is None
    assert any(e.kind == "expired" for e in events)
    assert mgr.handle_bytes(req(clock, "uav-2")).granted
    # the expired holder cannot renew any more
    late = mgr.handle_bytes(req(clock, "uav-1", SessionAction.RENEW, g.session_id))
    assert not late.granted


def test_release_frees_the_pad_only_for_the_holder():
    clock, mgr, _ = make()
    g = mgr.handle_bytes(req(clock, "uav-1"))
    assert not mgr.handle_bytes(req(clock, "uav-2", SessionAction.RELEASE, g.session_id)).granted
    assert mgr.current() is not None
    assert mgr.handle_bytes(req(clock, "uav-1", SessionAction.RELEASE, g.session_id)).granted
    assert mgr.current() is None


def test_replayed_request_is_refused_and_changes_nothing():
    clock, mgr, _ = make()
    first = req(clock, "uav-1")
    g = mgr.handle_bytes(first)
    mgr.handle_bytes(req(clock, "uav-1", SessionAction.RELEASE, g.session_id))
    with pytest.raises(SessionRefused, match="duplicate|replay"):
        mgr.handle_bytes(first)
    assert mgr.current() is None


@pytest.mark.parametrize("tamper", ["unsigned", "foreign_root", "modified", "other_vehicles_key"])
def test_badly_signed_requests_are_refused(tamper):
    clock, mgr, _ = make()
    good = req(clock, "uav-1")
    other_root = DeviceKey.generate(Role.ROOT, "fleet-t")
    plain = SessionRequest(pad_id=PAD, vehicle_id="uav-1", intent=Intent.LANDING, nonce=uuid.uuid4().hex, stamp_s=clock.wall_s())
    bad = {
        "unsigned": plain.to_bytes(),
        "foreign_root": req(clock, "uav-1", by=signer(clock, "uav-1", other_root)),
        "modified": good.replace(b'"uav-1"', b'"uav-9"'),
        "other_vehicles_key": req(clock, "uav-1", by=signer(clock, "uav-2")),  # uav-2 signs as uav-1
    }[tamper]
    with pytest.raises(SessionRefused, match="unsigned|signature|wrong-signer|names vehicle"):
        mgr.handle_bytes(bad)
    assert mgr.current() is None
    assert mgr.verifier.refusals.total == 1


@pytest.mark.parametrize("skew_s", [-60.0, 60.0])
def test_requests_outside_the_clock_window_are_refused(skew_s):
    clock, mgr, _ = make()
    with pytest.raises(SessionRefused, match="stale|future"):
        k = DeviceKey.generate(Role.VEHICLE, "uav-1")
        skewed = Signer(k, Certificate.issue(ROOT, "fleet-t", k.identity, now_s=clock.wall_s()), wall=lambda: clock.wall_s() + skew_s)
        mgr.handle_bytes(req(clock, by=skewed))
    assert mgr.current() is None


@pytest.mark.parametrize("payload", [b"", b"{", b"\xff\xfe", b"[]", b'{"schema_version": 1}', b"null"])
def test_malformed_payloads_are_refused(payload):
    clock, mgr, _ = make()
    with pytest.raises(SessionRefused):
        mgr.handle_bytes(payload)


def test_request_for_another_pad_is_refused():
    clock, mgr, _ = make()
    with pytest.raises(SessionRefused, match="pad"):
        mgr.handle_bytes(req(clock, pad="pad-other"))


def _put(clock, model, key, by):
    return by.sign_message(model, key)


def test_phase_hints_and_releases_only_from_the_holders_key():
    clock, mgr, _ = make()
    g = mgr.handle_bytes(req(clock, "uav-1"))
    k = keys.pad_session_phase(PAD, g.session_id)
    hint = PhaseHint(pad_id=PAD, session_id=g.session_id, vehicle_id="uav-1", phase=VehiclePhase.APPROACH, height_m=6.0, stamp_s=0)
    other = hint.model_copy(update={"vehicle_id": "uav-2", "height_m": 1.0})
    assert mgr.verify_put(hint.to_bytes(), PhaseHint, k) is None  # unsigned
    assert mgr.verify_put(_put(clock, hint, k, signer(clock, "uav-2")), PhaseHint, k) is None  # uav-2 signing as uav-1
    v2 = mgr.verify_put(_put(clock, other, k, signer(clock, "uav-2")), PhaseHint, k)
    assert v2 is not None and not mgr.apply_phase(v2)  # a real vehicle, but not the holder
    v1 = mgr.verify_put(_put(clock, hint, k, signer(clock, "uav-1")), PhaseHint, k)
    assert mgr.apply_phase(v1) and mgr.current().height_m == 6.0
    rk = keys.pad_session_release(PAD, g.session_id)
    rel = SessionRelease(pad_id=PAD, session_id=g.session_id, vehicle_id="uav-2", stamp_s=clock.wall_s())
    assert not mgr.release_put(mgr.verify_put(_put(clock, rel, rk, signer(clock, "uav-2")), SessionRelease, rk))
    assert mgr.current() is not None
    # a release signed by the holder for the phase key (a key swap) does not verify
    own = rel.model_copy(update={"vehicle_id": "uav-1"})
    assert mgr.verify_put(_put(clock, own, k, signer(clock, "uav-1")), SessionRelease, rk) is None
    assert mgr.release_put(mgr.verify_put(_put(clock, own, rk, signer(clock, "uav-1")), SessionRelease, rk))
    assert mgr.current() is None


def test_the_same_vehicle_id_with_another_key_cannot_take_over():
    clock, mgr, _ = make()
    g = mgr.handle_bytes(req(clock, "uav-1"))
    k2 = DeviceKey.generate(Role.VEHICLE, "uav-1")  # a second, properly certified key for the same id
    s2 = Signer(k2, Certificate.issue(ROOT, "fleet-t", k2.identity, now_s=clock.wall_s()), wall=clock.wall_s)
    assert not mgr.handle_bytes(req(clock, "uav-1", SessionAction.RELEASE, g.session_id, by=s2)).granted
    assert not mgr.handle_bytes(req(clock, "uav-1", SessionAction.RENEW, g.session_id, by=s2)).granted
    assert not mgr.handle_bytes(req(clock, "uav-1", by=s2)).granted
    assert mgr.current().session_id == g.session_id
