"""The pad's Zenoh node from another process: info, status, sessions, malformed payloads."""

from __future__ import annotations

import json
import threading
import time

import pytest

from protocol import keys
from protocol.messages import (
    ErrorReply,
    PadInfo,
    PadStatus,
    PhaseHint,
    SessionAction,
    SessionReply,
    SessionRequest,
    VehiclePhase,
    parse,
)
from tests.pad_service.conftest import query, signed_request, wait_for, zenoh_client

LEASE_S = 2.0


@pytest.fixture(scope="module")
def sim_pad(tmp_path_factory):
    from sim.testing.pad import start_sim_pad
    pad = start_sim_pad(tmp_path_factory.mktemp("zpad"), pad_id="pad-zen", time_scale=50.0, extra_args=["--lease-s", str(LEASE_S)])
    _PAD.append(pad)
    try:
        yield pad
    finally:
        pad.stop()


_PAD: list = []


def signed(model, raw: bytes):
    """A payload signed by the module's pad, verified against its fleet."""
    return _PAD[-1].fleet.read(model, raw)


def ok_payloads(replies):
    return [r.ok for r in replies if r.ok is not None]


def err_payloads(replies):
    return [signed(ErrorReply, r.err.payload.to_bytes()) for r in replies if r.err is not None]


def session_call(z, pad, req: bytes):
    replies = query(z, keys.pad_session(pad.pad_id), req)
    assert len(replies) == 1
    r = replies[0]
    if r.ok is not None:
        assert str(r.ok.key_expr) == keys.pad_session(pad.pad_id)
        return signed(SessionReply, r.ok.payload.to_bytes())
    return signed(ErrorReply, r.err.payload.to_bytes())


def test_info_answers_with_the_concrete_key_even_for_a_wildcard_query(sim_pad, zsession):
    replies = query(zsession, keys.ALL_PADS_INFO)
    oks = ok_payloads(replies)
    assert len(oks) == 1
    assert str(oks[0].key_expr) == keys.pad_info(sim_pad.pad_id)
    info = signed(PadInfo, oks[0].payload.to_bytes())
    assert info.pad_id == sim_pad.pad_id and len(info.markers) == 4


def test_status_queryable_and_publisher(sim_pad, zsession):
    oks = ok_payloads(query(zsession, keys.pad_status(sim_pad.pad_id)))
    st = signed(PadStatus, oks[0].payload.to_bytes())
    assert st.pad_id == sim_pad.pad_id
    got: list[PadStatus] = []
    times: list[float] = []

    def on(sample):
        got.append(signed(PadStatus, sample.payload.to_bytes()))
        times.append(time.monotonic())
    sub = zsession.declare_subscriber(keys.pad_status(sim_pad.pad_id), on)
    try:
        time.sleep(3.0)
    finally:
        sub.undeclare()
    assert len(got) >= 4
    rate_hz = (len(times) - 1) / (times[-1] - times[0])
    assert rate_hz >= 2.0, f"{rate_hz:.2f} statuses per second (>= 2 Hz expected)"
    seqs = [s.seq for s in got]
    assert seqs == sorted(seqs)


def test_liveliness_token_is_visible(sim_pad, zsession):
    replies = list(zsession.liveliness().get(keys.ALL_PADS_ALIVE, timeout=3.0))
    assert [str(r.ok.key_expr) for r in replies if r.ok is not None] == [keys.pad_alive(sim_pad.pad_id)]


def test_fifty_concurrent_reserves_from_another_process_grant_exactly_one(sim_pad):
    sessions = [zenoh_client(sim_pad.zenoh_endpoint) for _ in range(5)]
    try:
        results: list[object] = []
        lock = threading.Lock()
        barrier = threading.Barrier(50)

        def go(i):
            req = signed_request(sim_pad, f"uav-{i:02d}")
            barrier.wait()
            r = session_call(sessions[i % 5], sim_pad, req)
            with lock:
                results.append(r)

        threads = [threading.Thread(target=go, args=(i,)) for i in range(50)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(30)
        replies = [r for r in results if isinstance(r, SessionReply)]
        assert len(replies) == 50, results
        granted = [r for r in replies if r.granted]
        assert len(granted) == 1
        refused = [r for r in replies if not r.granted]
        assert all(granted[0].vehicle_id in r.reason for r in refused)
        # expiry frees the pad for somebody else
        time.sleep(LEASE_S + 0.5)
        r = session_call(sessions[0], sim_pad, signed_request(sim_pad, "uav-late"))
        assert isinstance(r, SessionReply) and r.granted
        rel = session_call(sessions[0], sim_pad, signed_request(sim_pad, "uav-late", SessionAction.RELEASE, r.session_id))
        assert rel.granted
    finally:
        for s in sessions:
            s.close()


def test_replayed_and_badly_signed_requests_get_reply_err(sim_pad, zsession):
    req = signed_request(sim_pad, "uav-r")
    first = session_call(zsession, sim_pad, req)
    assert isinstance(first, SessionReply) and first.granted
    again = session_call(zsession, sim_pad, req)
    assert isinstance(again, ErrorReply) and "duplicate" in again.error
    from protocol.trust import DeviceKey, Role, Signer
    forged = signed_request(sim_pad, "uav-x", signer=Signer(DeviceKey.generate(Role.VEHICLE, "uav-x")))  # no certificate
    bad = session_call(zsession, sim_pad, forged)
    assert isinstance(bad, ErrorReply) and "unknown-signer" in bad.error
    old_signer = Signer(sim_pad.vehicle("uav-x").signer.key, sim_pad.vehicle("uav-x").signer.cert, wall=lambda: time.time() - 3600)
    assert "stale" in session_call(zsession, sim_pad, signed_request(sim_pad, "uav-x", signer=old_signer)).error
    # none of that changed the holder
    st = signed(PadStatus, ok_payloads(query(zsession, keys.pad_status(sim_pad.pad_id)))[0].payload.to_bytes())
    assert st.session is not None and st.session.vehicle_id == "uav-r"
    # a phase hint from the holder shows up in the status
    hint = PhaseHint(pad_id=sim_pad.pad_id, session_id=first.session_id, vehicle_id="uav-r", phase=VehiclePhase.APPROACH,
                     height_m=7.5, stamp_s=time.time())
    k = keys.pad_session_phase(sim_pad.pad_id, first.session_id)
    zsession.put(k, sim_pad.vehicle("uav-r").signer.sign_message(hint, k))

    def phase_seen():
        st = signed(PadStatus, ok_payloads(query(zsession, keys.pad_status(sim_pad.pad_id)))[0].payload.to_bytes())
        return st.session is not None and st.session.height_m == 7.5 and st.session.phase is VehiclePhase.APPROACH
    wait_for(phase_seen, 3.0, "the phase hint in the status")
    rel = session_call(zsession, sim_pad, signed_request(sim_pad, "uav-r", SessionAction.RELEASE, first.session_id))
    assert rel.granted


MALFORMED = [b"", b"{", b"\xff\xfe\x00", b"[]", b"null", b"42", b'{"schema_version": 2}',
             json.dumps({"schema_version": 1, "pad_id": "pad-zen"}).encode(), b"A" * 100_000,
             json.dumps({"schema_version": 1, "pad_id": "a/b", "vehicle_id": "v", "intent": "landing",
                         "nonce": "abcdefgh", "stamp_s": 1.0}).encode()]


def _other_messages() -> list[bytes]:
    """Valid messages of every other type: none of them is a SessionRequest."""
    from protocol.messages import (
        Intent, PadState, RegistryQuery, SessionRelease, SessionSummary, VehicleState, default_pad_info)
    now = time.time()
    return [m.to_bytes() for m in (
        default_pad_info("pad-zen"),
        PadStatus(pad_id="pad-zen", seq=1, stamp_s=now, state=PadState.OFF, ready=False, reasons=["x"]),
        SessionReply(pad_id="pad-zen", vehicle_id="v", nonce="abcdefgh", action=SessionAction.RESERVE, granted=False, reason="r"),
        PhaseHint(pad_id="pad-zen", session_id="s", vehicle_id="v", phase=VehiclePhase.APPROACH, stamp_s=now),
        SessionRelease(pad_id="pad-zen", session_id="s", vehicle_id="v", stamp_s=now),
        VehicleState(vehicle_id="v", stamp_s=now, phase=VehiclePhase.HOLD),
        RegistryQuery(), ErrorReply(error="e"),
    )] + [json.dumps(SessionSummary(session_id="s", vehicle_id="v", intent=Intent.LANDING, expires_s=now).model_dump(mode="json")).encode()]


OTHER = _other_messages()


@pytest.mark.parametrize("payload", MALFORMED + OTHER, ids=range(len(MALFORMED) + len(OTHER)))
def test_malformed_session_requests_get_reply_err(sim_pad, zsession, payload):
    replies = query(zsession, keys.pad_session(sim_pad.pad_id), payload)
    errs = err_payloads(replies)
    assert len(errs) == 1 and not ok_payloads(replies)
    assert errs[0].error


@pytest.mark.parametrize("key_fn", [keys.pad_info, keys.pad_status])
def test_info_and_status_queries_with_a_payload_get_reply_err(sim_pad, zsession, key_fn):
    errs = err_payloads(query(zsession, key_fn(sim_pad.pad_id), b'{"x": 1}'))
    assert len(errs) == 1 and "no payload" in errs[0].error


def test_malformed_puts_are_ignored_and_the_node_keeps_serving(sim_pad, zsession):
    for payload in MALFORMED[:6]:
        zsession.put(keys.pad_session_phase(sim_pad.pad_id, "nosuch"), payload)
        zsession.put(keys.pad_session_release(sim_pad.pad_id, "nosuch"), payload)
    time.sleep(0.3)
    assert sim_pad.alive
    assert ok_payloads(query(zsession, keys.pad_info(sim_pad.pad_id)))
    r = session_call(zsession, sim_pad, signed_request(sim_pad, "uav-after"))
    assert isinstance(r, SessionReply) and r.granted
    session_call(zsession, sim_pad, signed_request(sim_pad, "uav-after", SessionAction.RELEASE, r.session_id))
