"""The pad follows the state of the vehicle that holds its session (``tland/vehicle/{id}/state``),
over the real Zenoh path of a real ``tland pad --sim``: only states signed by the holder's own key,
for this pad and this session, reach ``/api/session`` and the live WebSocket; everything else is
dropped and counted per cause (``/api/health`` trust)."""

from __future__ import annotations

import asyncio
import json
import time

import httpx
import pytest
import websockets

from protocol import keys
from protocol.messages import SessionAction, SessionReply, VehiclePhase, VehicleState
from tests.pad_service.conftest import module_pad, query, read, signed_request, wait_for, zenoh_client

pad = module_pad("pad-veh")

HOLDER = "uav-holder"
OTHER = "uav-other"
X_M, Y_M, HEIGHT_M = 0.1 + 0.2, -0.05, 0.9  # 0.1 + 0.2: float noise the API must not show
STATE_WAIT_S = 5.0


def get(pad, path):
    r = httpx.get(pad.http_url + path, timeout=5)
    assert r.status_code == 200, r.text
    return r.json()


def shown_vehicle(pad):
    cur = get(pad, "/api/session")["current"]
    return None if cur is None else cur["vehicle"]


def refused(pad) -> dict[str, int]:
    return get(pad, "/api/health")["trust"]["refused"]


def state_msg(pad, vehicle_id: str, session_id: str | None, *, x_m: float = X_M, pad_id: str | None = None) -> VehicleState:
    return VehicleState(vehicle_id=vehicle_id, stamp_s=time.time(), phase=VehiclePhase.REFINE, pad_id=pad_id or pad.pad_id,
                        session_id=session_id, x_m=x_m, y_m=Y_M, z_m=-HEIGHT_M, yaw_rad=0.3, height_m=HEIGHT_M,
                        estimate_healthy=True)


@pytest.fixture(scope="module")
def z(pad):
    s = zenoh_client(pad.zenoh_endpoint)
    try:
        yield s
    finally:
        s.close()


def reserve(pad, z, vehicle_id: str) -> str:
    replies = query(z, keys.pad_session(pad.pad_id), signed_request(pad, vehicle_id))
    rep = read(pad, SessionReply, replies[0].ok.payload.to_bytes())
    assert rep.granted, rep.reason
    return rep.session_id


def release(pad, z, vehicle_id: str, session_id: str) -> None:
    replies = query(z, keys.pad_session(pad.pad_id), signed_request(pad, vehicle_id, SessionAction.RELEASE, session_id))
    assert read(pad, SessionReply, replies[0].ok.payload.to_bytes()).granted


def put_state(pad, z, msg: VehicleState, *, signer_id: str | None = None, key_vehicle: str | None = None, signed: bool = True) -> None:
    k = keys.vehicle_state(key_vehicle or msg.vehicle_id)
    z.put(k, pad.vehicle(signer_id or msg.vehicle_id).signer.sign_message(msg, k) if signed else msg.to_bytes())


def publish_until_shown(pad, z, vehicle_id: str, session_id: str, x_m: float = X_M) -> dict:
    """Puts the holder's state until the pad shows it (the pad subscribes once its status carries
    the session, within one status period)."""
    def shown():
        put_state(pad, z, state_msg(pad, vehicle_id, session_id, x_m=x_m))
        time.sleep(0.1)
        v = shown_vehicle(pad)
        return v if v and v["x_m"] == round(x_m, 3) else None
    return wait_for(shown, STATE_WAIT_S, f"the state of {vehicle_id} in /api/session")


@pytest.fixture
def session(pad, z):
    sid = reserve(pad, z, HOLDER)
    try:
        yield sid
    finally:
        if get(pad, "/api/session")["current"]:
            release(pad, z, HOLDER, sid)


def test_the_holders_signed_state_reaches_the_session_api_rounded(pad, z, session):
    v = publish_until_shown(pad, z, HOLDER, session)
    assert v["vehicle_id"] == HOLDER and v["session_id"] == session and v["phase"] == "refine"
    assert v["x_m"] == 0.3 and v["y_m"] == Y_M and v["height_m"] == HEIGHT_M  # 1 mm, not 0.30000000000000004
    assert 0 <= v["age_s"] < STATE_WAIT_S and abs(v["received_s"] - time.time()) < STATE_WAIT_S
    assert get(pad, "/api/session")["current"]["session_id"] == session


def test_the_live_feed_pushes_the_holders_state(pad, z, session):
    publish_until_shown(pad, z, HOLDER, session)
    url = pad.http_url.replace("http://", "ws://") + "/api/live"

    async def first_vehicle_message():
        async with websockets.connect(url) as ws:
            deadline = time.monotonic() + STATE_WAIT_S
            while time.monotonic() < deadline:
                put_state(pad, z, state_msg(pad, HOLDER, session, x_m=0.25))
                msg = json.loads(await asyncio.wait_for(ws.recv(), 3))
                if msg["type"] == "vehicle" and msg["vehicle"] and msg["vehicle"]["x_m"] == 0.25:
                    return msg
        return None

    msg = asyncio.run(first_vehicle_message())
    assert msg is not None, "no vehicle message on /api/live"
    assert msg["vehicle"]["vehicle_id"] == HOLDER and msg["vehicle"]["height_m"] == HEIGHT_M


@pytest.mark.parametrize("case, cause", [
    ("unsigned", "unsigned"),
    ("another vehicle's key naming the holder", "wrong-signer"),
    ("another vehicle naming itself on the holder's key", "not-holder"),
    ("the holder, for another session", "not-holder"),
    ("the holder, for another pad", "other-pad"),
])
def test_states_not_from_the_holder_for_this_session_are_dropped_and_counted(pad, z, session, case, cause):
    publish_until_shown(pad, z, HOLDER, session)  # the pad follows the holder: the subscription is live
    before = refused(pad).get(cause, 0)
    bad = {
        "unsigned": lambda: put_state(pad, z, state_msg(pad, HOLDER, session, x_m=5.0), signed=False),
        "another vehicle's key naming the holder": lambda: put_state(pad, z, state_msg(pad, HOLDER, session, x_m=5.0), signer_id=OTHER),
        "another vehicle naming itself on the holder's key":
            lambda: put_state(pad, z, state_msg(pad, OTHER, session, x_m=5.0), key_vehicle=HOLDER),
        "the holder, for another session": lambda: put_state(pad, z, state_msg(pad, HOLDER, "not-the-session", x_m=5.0)),
        "the holder, for another pad": lambda: put_state(pad, z, state_msg(pad, HOLDER, session, x_m=5.0, pad_id="pad-elsewhere")),
    }[case]
    bad()
    wait_for(lambda: refused(pad).get(cause, 0) > before, STATE_WAIT_S, f"a {cause} refusal counted ({case})")
    assert shown_vehicle(pad)["x_m"] == 0.3, f"{case}: the pad took a state it must not trust"


def test_the_pad_follows_only_the_current_holder(pad, z):
    sid = reserve(pad, z, HOLDER)
    publish_until_shown(pad, z, HOLDER, sid)
    release(pad, z, HOLDER, sid)
    assert get(pad, "/api/session")["current"] is None
    sid2 = reserve(pad, z, OTHER)
    try:
        publish_until_shown(pad, z, OTHER, sid2, x_m=-0.2)
        # the former holder is not listened to any more: its states are neither shown nor counted
        before = sum(refused(pad).values())
        for _ in range(5):
            put_state(pad, z, state_msg(pad, HOLDER, sid))
        time.sleep(0.5)
        assert shown_vehicle(pad)["vehicle_id"] == OTHER and shown_vehicle(pad)["x_m"] == -0.2
        assert sum(refused(pad).values()) == before
    finally:
        release(pad, z, OTHER, sid2)
    assert get(pad, "/api/session")["current"] is None
