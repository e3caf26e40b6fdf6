"""Attacks on a pad's sessions and on the vehicle's view of the pad (issue 14), each from an
attacker's own Zenoh session against a real ``tland pad --sim`` process."""

from __future__ import annotations

import contextlib
import secrets
import time
import uuid

import httpx
import pytest

from onboard.pad import PadClient, SessionError, open_session
from protocol import keys
from protocol.messages import (
    ErrorReply,
    Intent,
    PadState,
    PadStatus,
    PhaseHint,
    SessionAction,
    SessionRelease,
    SessionReply,
    SessionRequest,
    VehiclePhase,
)
from protocol.trust import DeviceKey, Role, Signer
from sim.testing.fleet import Fleet
from sim.testing.pad import start_sim_pad

from .conftest import attacker, record, wait_for

N = 20  # attempts per attack
LEASE_S = 30.0


@pytest.fixture(scope="module")
def pad(tmp_path_factory):
    with start_sim_pad(tmp_path_factory.mktemp("secpad"), pad_id="pad-sec", time_scale=50.0,
                       extra_args=["--lease-s", str(LEASE_S)]) as p:
        yield p


@pytest.fixture(scope="module")
def foreign(tmp_path_factory) -> Fleet:
    """Another fleet: its keys are well-formed and certified, just not by our root."""
    return Fleet(tmp_path_factory.mktemp("foreign") / "fleet", "foreign")


@pytest.fixture
def z(pad):
    s = attacker(pad.zenoh_endpoint)
    yield s
    s.close()


@pytest.fixture
def holder(pad):
    """Vehicle uav-holder holds the pad for landing (its own key, a real fleet member)."""
    s = open_session(connect=[pad.zenoh_endpoint], listen=["tcp/127.0.0.1:0"])
    c = PadClient(s, pad_id=pad.pad_id, vehicle_id="uav-holder", credentials=pad.vehicle("uav-holder"))
    c.fetch_info()
    c.start()
    c.reserve(Intent.LANDING)
    c.send_phase(VehiclePhase.APPROACH, height_m=9.0)
    wait_for(lambda: (s_ := _session(pad)) and s_["height_m"] == 9.0, 5, "the holder's phase hint")
    yield c
    c.release()
    c.close()
    s.close()


def _session(pad) -> dict | None:
    return httpx.get(pad.http_url + "/api/status", timeout=5).json().get("session")


def _refused(pad) -> int:
    return sum(httpx.get(pad.http_url + "/api/health", timeout=5).json()["trust"]["refused"].values())


def _puts(pad, holder, vehicle: str, signer: Signer | None, *, kind: str) -> list[bytes]:
    """N release or phase puts naming the holder's live session (ids copied from the public status)."""
    sid = holder.grant.session_id
    out = []
    for i in range(N):
        if kind == "release":
            m, k = SessionRelease(pad_id=pad.pad_id, session_id=sid, vehicle_id=vehicle, stamp_s=time.time()), \
                keys.pad_session_release(pad.pad_id, sid)
        else:
            m, k = PhaseHint(pad_id=pad.pad_id, session_id=sid, vehicle_id=vehicle, phase=VehiclePhase.TOUCHDOWN,
                             height_m=0.1 + i / 100, stamp_s=time.time()), keys.pad_session_phase(pad.pad_id, sid)
        out.append((k, m.to_bytes() if signer is None else signer.sign_message(m, k)))
    return out


@pytest.mark.parametrize("how", ["unsigned", "forged", "other-vehicle", "foreign-fleet"])
@pytest.mark.parametrize("kind", ["release", "hint"])
def test_release_and_hint_puts_not_from_the_holders_key_change_nothing(pad, holder, z, foreign, how, kind):
    signer = {"unsigned": None,
              "forged": Signer(DeviceKey.generate(Role.VEHICLE, "uav-holder")),     # right id, uncertified key
              "other-vehicle": pad.vehicle("uav-other").signer,                     # a real fleet vehicle
              "foreign-fleet": foreign.vehicle("uav-holder").signer}[how]
    vehicle = "uav-other" if how == "other-vehicle" else "uav-holder"
    before = _refused(pad)
    for k, payload in _puts(pad, holder, vehicle, signer, kind=kind):
        z.put(k, payload)
    wait_for(lambda: _refused(pad) >= before + N, 5, f"{N} refusals counted")
    s = _session(pad)
    accepted = N if s is None else (N if s["height_m"] != 9.0 else 0)
    record(f"{kind} put: {how}", N, accepted)
    assert s is not None and s["vehicle_id"] == "uav-holder" and s["height_m"] == 9.0


def test_replayed_holder_hints_and_requests_are_refused(pad, holder, z):
    captured: list[tuple[str, bytes]] = []
    sub = z.declare_subscriber(keys.pad_session_all(pad.pad_id), lambda s: captured.append((str(s.key_expr), s.payload.to_bytes())))
    try:
        # the subscription goes live asynchronously: send until one hint is captured
        t_end = time.monotonic() + 10.0
        while not captured and time.monotonic() < t_end:
            holder.send_phase(VehiclePhase.APPROACH, height_m=5.0)
            time.sleep(0.2)
        wait_for(lambda: captured, 5, "a captured hint")
        holder.send_phase(VehiclePhase.APPROACH, height_m=4.0)
        wait_for(lambda: (_session(pad) or {}).get("height_m") == 4.0, 5, "the newer hint")
    finally:
        sub.undeclare()
    k, old = captured[0]
    before = _refused(pad)
    for _ in range(N):
        z.put(k, old)  # the 5 m hint, replayed
    wait_for(lambda: _refused(pad) >= before + N, 5, "replays counted")
    accepted = int((_session(pad) or {}).get("height_m") != 4.0) * N
    # a renew request signed by the holder, replayed by the attacker
    req = SessionRequest(pad_id=pad.pad_id, vehicle_id="uav-holder", intent=Intent.LANDING, action=SessionAction.RENEW,
                         session_id=holder.grant.session_id, nonce=uuid.uuid4().hex, stamp_s=time.time())
    raw = holder.credentials.signer.sign_message(req, keys.pad_session(pad.pad_id))
    first = list(z.get(keys.pad_session(pad.pad_id), payload=raw, timeout=5))
    assert first[0].ok is not None
    for _ in range(N):
        r = list(z.get(keys.pad_session(pad.pad_id), payload=raw, timeout=5))
        accepted += int(r[0].ok is not None)
    record("replayed hint / renew of the holder", 2 * N, accepted)
    assert accepted == 0


@pytest.mark.parametrize("how", ["unsigned", "forged", "other-vehicle", "old"])
@pytest.mark.parametrize("action", [SessionAction.RENEW, SessionAction.RELEASE])
def test_renew_and_release_requests_not_from_the_holder_are_refused(pad, holder, z, how, action):
    vehicle = "uav-other" if how == "other-vehicle" else "uav-holder"
    signer = {"unsigned": None, "forged": Signer(DeviceKey.generate(Role.VEHICLE, "uav-holder")),
              "other-vehicle": pad.vehicle("uav-other").signer,
              "old": Signer(holder.credentials.signer.key, holder.credentials.signer.cert, wall=lambda: time.time() - 3600)}[how]
    accepted = 0
    for _ in range(N):
        req = SessionRequest(pad_id=pad.pad_id, vehicle_id=vehicle, intent=Intent.LANDING, action=action,
                             session_id=holder.grant.session_id, nonce=uuid.uuid4().hex, stamp_s=time.time())
        k = keys.pad_session(pad.pad_id)
        raw = req.to_bytes() if signer is None else signer.sign_message(req, k)
        for r in z.get(k, payload=raw, timeout=5):
            if r.ok is not None and pad.fleet.read(SessionReply, r.ok.payload.to_bytes()).granted:
                accepted += 1
    s = _session(pad)
    record(f"{action.value} request: {how}", N, accepted)
    assert accepted == 0 and s is not None and s["vehicle_id"] == "uav-holder"


def _rogue_queryable(z, pad, reply) -> object:
    return z.declare_queryable(keys.pad_session(pad.pad_id), reply)


@pytest.mark.parametrize("how", ["unsigned", "vehicle-key", "foreign-pad-key"])
def test_rogue_grants_are_not_taken_while_another_vehicle_holds_the_pad(pad, holder, z, foreign, how):
    signer = {"unsigned": None, "vehicle-key": pad.vehicle("uav-evil").signer,
              "foreign-pad-key": foreign.signer(pad.pad_id)}[how]

    def grant(q):
        rep = SessionReply(pad_id=pad.pad_id, vehicle_id="uav-victim", nonce="x" * 16, action=SessionAction.RESERVE,
                           granted=True, session_id="rogue", expires_s=time.time() + 60, lease_s=60)
        k = keys.pad_session(pad.pad_id)
        q.reply(k, rep.to_bytes() if signer is None else signer.sign_message(rep, k))
    rogue = _rogue_queryable(z, pad, grant)
    s = open_session(connect=[pad.zenoh_endpoint], listen=["tcp/127.0.0.1:0"])
    try:
        victim = PadClient(s, pad_id=pad.pad_id, vehicle_id="uav-victim", credentials=pad.vehicle("uav-victim"))
        accepted = 0
        for _ in range(N):
            try:
                victim.reserve(Intent.LANDING)
                accepted += 1
            except SessionError as exc:
                assert "uav-holder" in str(exc)  # the real pad's signed refusal
        assert victim.refusals.total >= 1  # the rogue reply came and was dropped (some arrive after the real one)
    finally:
        rogue.undeclare()
        s.close()
    record(f"rogue grant: {how}", N, accepted)
    assert accepted == 0


def test_rogue_error_replies_do_not_stop_reservations(pad, z):
    def refuse(q):
        q.reply_err(ErrorReply(error="pad is in standby (operator)").to_bytes())
    rogue = _rogue_queryable(z, pad, refuse)
    s = open_session(connect=[pad.zenoh_endpoint], listen=["tcp/127.0.0.1:0"])
    stopped = 0
    try:
        c = PadClient(s, pad_id=pad.pad_id, vehicle_id="uav-err", credentials=pad.vehicle("uav-err"))
        for _ in range(N):
            try:
                c.reserve(Intent.LANDING)
                c._request(SessionAction.RELEASE, Intent.LANDING, c.grant.session_id)
            except SessionError:
                stopped += 1
    finally:
        rogue.undeclare()
        s.close()
    record("rogue error reply", N, stopped)
    assert stopped == 0


def test_spoofed_high_seq_status_then_spoofed_ready_opens_no_gate(pad, z, foreign):
    s = open_session(connect=[pad.zenoh_endpoint], listen=["tcp/127.0.0.1:0"])
    c = PadClient(s, pad_id=pad.pad_id, vehicle_id="uav-watch", credentials=pad.vehicle("uav-watch")).start()
    try:
        ctl = {"headers": {"Authorization": f"Bearer {pad.operator_token}"}, "timeout": 5}
        assert httpx.post(pad.http_url + "/api/control/heating", json={"on": False}, **ctl).status_code == 200
        wait_for(lambda: c.status()[0] is not None and c.status()[0].state is not PadState.READY, 20, "the real pad not ready")
        real = c.status()[0]
        k = keys.pad_status(pad.pad_id)
        evil = foreign.signer(pad.pad_id)
        other_pad = pad.fleet.signer("pad-other")  # a real pad of the fleet, signing for this one
        attempts = 0
        for i in range(N):
            for signer in (None, evil, other_pad):
                st = PadStatus(pad_id=pad.pad_id, seq=2**62 + i, stamp_s=time.time() + 5, state=PadState.READY, ready=True)
                z.put(k, st.to_bytes() if signer is None else signer.sign_message(st, k))
                attempts += 1
        time.sleep(1.0)
        # the real pad's statuses still come through (nothing is pinned) and the gate stays shut
        seen = c.status()[0]
        accepted = attempts if (seen.state is PadState.READY or seen.seq >= 2**62) else 0
        assert wait_for(lambda: c.status()[0].seq > real.seq, 5, "newer real statuses")
        assert not c.ready_fresh().ok
        record("spoofed status (high seq, READY)", attempts, accepted)
        assert accepted == 0 and c.refusals.total >= attempts
    finally:
        httpx.post(pad.http_url + "/api/control/heating", json={"on": True}, **ctl)
        c.close()
        s.close()


def test_a_pad_restart_is_accepted_and_its_old_statuses_cannot_come_back(tmp_path):
    # the client and its session are closed whatever happens: a Zenoh session left open kept a
    # pytest run from exiting after this test had failed
    with contextlib.ExitStack() as stack:
        with start_sim_pad(tmp_path, pad_id="pad-rst", time_scale=50.0) as pad:
            s = open_session(connect=[pad.zenoh_endpoint], listen=["tcp/127.0.0.1:0"])
            stack.callback(s.close)
            c = PadClient(s, pad_id=pad.pad_id, vehicle_id="uav-rst", credentials=pad.vehicle("uav-rst")).start()
            stack.callback(c.close)
            captured: list[bytes] = []
            sub = s.declare_subscriber(keys.pad_status(pad.pad_id), lambda x: captured.append(x.payload.to_bytes()))
            wait_for(lambda: len(captured) > 3, 10, "statuses before the restart")
            sub.undeclare()
            port = pad.zenoh_endpoint
            wait_for(lambda: c._status_ver is not None, 10, "a status of the first boot in the client")
            epoch_before = c._status_ver.epoch
            pad.stop()
        with start_sim_pad(tmp_path, pad_id="pad-rst", time_scale=50.0, zenoh_port=int(port.rsplit(":", 1)[1])):
            # a status of the new boot, not the first boot's last one (one under a second old passed
            # for it in a fresh-clone run, and the replays below then met seqs seen, not an old epoch)
            wait_for(lambda: c._status_ver.epoch != epoch_before, 20, "the restarted pad's status")
            epoch_after = c._status_ver.epoch
            accepted = 0
            for raw in captured:  # the old boot's statuses, replayed into the client
                c._take_status(raw)
                accepted += int(c._status_ver.epoch != epoch_after)
            assert c.refusals.counts.get("old-epoch", 0) >= len(captured)
            record("replayed status of a previous boot", len(captured), accepted)


def test_unverifiable_puts_are_counters_and_at_most_one_event_per_cause_a_minute(pad, z):
    before = httpx.get(pad.http_url + "/api/events", params={"kind": "trust"}, timeout=5).json()
    for i in range(500):
        z.put(keys.pad_session_phase(pad.pad_id, "nosuch"), secrets.token_bytes(40))
    wait_for(lambda: httpx.get(pad.http_url + "/api/health", timeout=5).json()["trust"]["refused"].get("unsigned", 0) >= 500,
             5, "500 unsigned puts counted")
    after = httpx.get(pad.http_url + "/api/events", params={"kind": "trust"}, timeout=5).json()
    assert len(after) - len(before) <= 1
    assert pad.alive
