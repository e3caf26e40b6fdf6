"""Sessions: HMAC verification, replay protection, expiry, exclusivity under concurrency."""

from __future__ import annotations

import threading
import uuid

import pytest

from pad_service.clock import ManualClock
from pad_service.errors import SessionRefused
from pad_service.sessions import SessionConfig, SessionManager
from protocol.messages import Intent, PhaseHint, SessionAction, SessionRequest, VehiclePhase

KEY = b"test-fleet-key-0123456789abcdef"
PAD = "pad-t"
LEASE_S = 10.0


def make(clock=None, **kw):
    clock = clock or ManualClock()
    events = []
    mgr = SessionManager(pad_id=PAD, fleet_key=KEY, clock=clock, config=SessionConfig(lease_s=LEASE_S, max_skew_s=5.0),
                         on_event=events.append, **kw)
    return clock, mgr, events


def req(clock, vehicle="uav-1", action=SessionAction.RESERVE, session_id=None, key=KEY, stamp_s=None, nonce=None, pad=PAD):
    r = SessionRequest(pad_id=pad, vehicle_id=vehicle, intent=Intent.LANDING, action=action, session_id=session_id,
                       nonce=nonce or uuid.uuid4().hex, stamp_s=clock.wall_s() if stamp_s is None else stamp_s)
    return r.signed(key)


def test_reserve_is_granted_with_a_session_id_and_expiry():
    clock, mgr, _ = make()
    reply = mgr.handle(req(clock))
    assert reply.granted and reply.session_id
    assert reply.expires_s == pytest.approx(clock.wall_s() + LEASE_S)
    assert mgr.current().vehicle_id == "uav-1"


def test_second_vehicle_is_refused_while_the_first_holds_the_pad():
    clock, mgr, _ = make()
    mgr.handle(req(clock, "uav-1"))
    reply = mgr.handle(req(clock, "uav-2"))
    assert not reply.granted and "uav-1" in reply.reason
    assert mgr.current().vehicle_id == "uav-1"


def test_fifty_concurrent_reserves_grant_exactly_one():
    clock, mgr, _ = make()
    requests = [req(clock, f"uav-{i:02d}").to_bytes() for i in range(50)]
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
    g = mgr.handle(req(clock, "uav-1"))
    clock.advance(LEASE_S * 0.8)
    r = mgr.handle(req(clock, "uav-1", SessionAction.RENEW, g.session_id))
    assert r.granted
    clock.advance(LEASE_S * 0.8)
    assert mgr.current() is not None  # renewed: still alive past the first lease
    clock.advance(LEASE_S * 0.3)
    assert mgr.current() is None
    assert any(e.kind == "expired" for e in events)
    assert mgr.handle(req(clock, "uav-2")).granted
    # the expired holder cannot renew any more
    late = mgr.handle(req(clock, "uav-1", SessionAction.RENEW, g.session_id))
    assert not late.granted


def test_release_frees_the_pad_only_for_the_holder():
    clock, mgr, _ = make()
    g = mgr.handle(req(clock, "uav-1"))
    assert not mgr.handle(req(clock, "uav-2", SessionAction.RELEASE, g.session_id)).granted
    assert mgr.current() is not None
    assert mgr.handle(req(clock, "uav-1", SessionAction.RELEASE, g.session_id)).granted
    assert mgr.current() is None


def test_replayed_request_is_refused_and_changes_nothing():
    clock, mgr, _ = make()
    first = req(clock, "uav-1")
    g = mgr.handle(first)
    mgr.handle(req(clock, "uav-1", SessionAction.RELEASE, g.session_id))
    with pytest.raises(SessionRefused, match="replayed"):
        mgr.handle(first)
    assert mgr.current() is None


@pytest.mark.parametrize("tamper", ["unsigned", "wrong_key", "modified"])
def test_badly_signed_requests_are_refused(tamper):
    clock, mgr, _ = make()
    good = req(clock, "uav-1")
    bad = {
        "unsigned": good.model_copy(update={"signature": "0" * 64}),
        "wrong_key": req(clock, "uav-1", key=b"another-fleet-key-0123456789"),
        "modified": good.model_copy(update={"vehicle_id": "uav-evil"}),
    }[tamper]
    with pytest.raises(SessionRefused, match="signature"):
        mgr.handle(bad)
    assert mgr.current() is None


@pytest.mark.parametrize("skew_s", [-60.0, 60.0])
def test_requests_outside_the_clock_window_are_refused(skew_s):
    clock, mgr, _ = make()
    with pytest.raises(SessionRefused, match="expired|future"):
        mgr.handle(req(clock, stamp_s=clock.wall_s() + skew_s))
    assert mgr.current() is None


@pytest.mark.parametrize("payload", [b"", b"{", b"\xff\xfe", b"[]", b'{"schema_version": 1}', b"null"])
def test_malformed_payloads_are_refused(payload):
    clock, mgr, _ = make()
    with pytest.raises(SessionRefused):
        mgr.handle_bytes(payload)


def test_request_for_another_pad_is_refused():
    clock, mgr, _ = make()
    with pytest.raises(SessionRefused, match="pad"):
        mgr.handle(req(clock, pad="pad-other"))


def test_phase_hints_only_from_the_holder():
    clock, mgr, _ = make()
    g = mgr.handle(req(clock, "uav-1"))
    ok = PhaseHint(pad_id=PAD, session_id=g.session_id, vehicle_id="uav-1", phase=VehiclePhase.APPROACH, height_m=6.0, stamp_s=0)
    wrong = ok.model_copy(update={"vehicle_id": "uav-2"})
    assert mgr.apply_phase(ok)
    assert not mgr.apply_phase(wrong)
    assert mgr.current().height_m == 6.0
