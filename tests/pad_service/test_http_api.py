"""The HTTP API of a running ``tland pad --sim``: reads, operator controls, WebSocket, restart."""

from __future__ import annotations

import asyncio
import json
import time

import httpx
import pytest
import websockets

from protocol.messages import PadInfo, PadState, PadStatus, parse
from sim.testing.pad import start_sim_pad
from tests.pad_service.conftest import TIME_SCALE, module_pad, wait_for

TOKEN = "http-test-operator-token"


pad = module_pad("pad-http", operator_token=TOKEN)


def get(pad, path, **params):
    r = httpx.get(pad.http_url + path, params=params, timeout=5)
    assert r.status_code == 200, r.text
    return r.json()


def post(pad, path, body, token=TOKEN):
    headers = {"Authorization": f"Bearer {token}"} if token is not None else {}
    return httpx.post(pad.http_url + path, json=body, headers=headers, timeout=5)


def status(pad) -> PadStatus:
    return parse(PadStatus, get(pad, "/api/status"))


def test_info_and_status_are_protocol_messages(pad):
    info = parse(PadInfo, get(pad, "/api/info"))
    assert info.pad_id == "pad-http"
    assert info.dashboard_url == pad.http_url + "/"  # the fleet page links there
    st = status(pad)
    assert st.pad_id == "pad-http" and len(st.markers) == len(info.markers)


@pytest.mark.parametrize("path,body", [
    ("/api/control/heating", {"on": False}), ("/api/control/standby", {"on": False}),
    ("/api/control/contrast", {"contrast_k": 8.0}), ("/api/control/clear-faults", {}),
])
def test_controls_need_the_operator_token(pad, path, body):
    assert post(pad, path, body, token=None).status_code == 401
    r = post(pad, path, body, token="not-the-token")
    assert r.status_code == 403 and r.json()["ok"] is False


def test_auth_check(pad):
    assert httpx.get(pad.http_url + "/api/auth/check", timeout=5).status_code == 401
    assert httpx.get(pad.http_url + "/api/auth/check", headers={"Authorization": "Bearer nope"}, timeout=5).status_code == 403
    r = httpx.get(pad.http_url + "/api/auth/check", headers={"Authorization": f"Bearer {TOKEN}"}, timeout=5)
    assert r.status_code == 200 and r.json()["ok"] is True


def test_bad_control_bodies_are_refused(pad):
    assert post(pad, "/api/control/heating", {"on": "yes"}).status_code == 422
    assert post(pad, "/api/control/contrast", {"contrast_k": 500}).status_code == 422
    assert post(pad, "/api/control/contrast", {"contrast_k": "x"}).status_code == 422


def test_heating_off_turns_the_pad_off_and_on_again(pad):
    r = post(pad, "/api/control/heating", {"on": False})
    assert r.status_code == 200 and r.json()["ok"] is True
    wait_for(lambda: status(pad).state is PadState.OFF, 3, "OFF after heating off")
    st = status(pad)
    assert not st.ready and any("operator" in x for x in st.reasons)
    assert post(pad, "/api/control/heating", {"on": True}).json()["ok"]
    wait_for(lambda: status(pad).state is not PadState.OFF, 3, "heating again")
    kinds = {e["kind"] for e in get(pad, "/api/events", kind="control")}
    assert kinds == {"control"}


def test_controls_endpoint_reports_the_settings_as_they_change(pad):
    before = get(pad, "/api/controls")
    assert before == {"heating_on": True, "standby": False, "contrast_target_k": before["contrast_target_k"],
                      "contrast_target_is_default": True}
    try:
        assert post(pad, "/api/control/heating", {"on": False}).json()["ok"]
        assert get(pad, "/api/controls")["heating_on"] is False
        assert post(pad, "/api/control/standby", {"on": True}).json()["ok"]
        assert get(pad, "/api/controls")["standby"] is True
        assert post(pad, "/api/control/contrast", {"contrast_k": 7.5}).json()["ok"]
        c = get(pad, "/api/controls")
        assert c["contrast_target_k"] == 7.5 and c["contrast_target_is_default"] is False
    finally:
        post(pad, "/api/control/standby", {"on": False})
        post(pad, "/api/control/heating", {"on": True})
        post(pad, "/api/control/contrast", {"contrast_k": before["contrast_target_k"]})
    after = get(pad, "/api/controls")
    assert after["heating_on"] is True and after["standby"] is False


def test_contrast_target_reaches_the_status(pad):
    assert post(pad, "/api/control/contrast", {"contrast_k": 6.5}).json()["ok"]
    wait_for(lambda: all(m.target_contrast_k == 6.5 for m in status(pad).markers), 3, "new contrast target")
    assert post(pad, "/api/control/contrast", {"contrast_k": 8.0}).json()["ok"]


def test_events_since_id_and_telemetry_since_time(pad):
    evs = get(pad, "/api/events")
    assert evs and all({"id", "stamp_s", "kind", "severity", "message", "data"} <= set(e) for e in evs)
    newer = get(pad, "/api/events", since=evs[-2]["id"])
    assert [e["id"] for e in newer] == [evs[-1]["id"]] + [e["id"] for e in newer[1:]]
    wait_for(lambda: len(get(pad, "/api/telemetry")) >= 2, 5, "telemetry rows")
    rows = get(pad, "/api/telemetry", since=time.time() - 600)
    row = rows[-1]
    assert {"stamp_s", "total_power_w", "supply_power_w", "background_c", "markers"} <= set(row)
    assert {"marker_id", "face_c", "sink_c", "contrast_k", "duty_permille", "power_w"} <= set(row["markers"][0])
    assert get(pad, "/api/telemetry", since=time.time() + 60) == []


def _physical_numbers(value, key=""):
    """(key, number) for every float under a key with a unit suffix, anywhere in ``value``."""
    from pad_service.resolution import decimals_for

    if isinstance(value, dict):
        for k, v in value.items():
            yield from _physical_numbers(v, k)
    elif isinstance(value, list):
        for v in value:
            yield from _physical_numbers(v, key)
    elif isinstance(value, float) and decimals_for(key) is not None:
        yield key, value


def test_api_numbers_are_at_their_resolution(pad):
    """Temperatures 0.01 K, power 1 mW, positions 1 mm (issue 17 saw 27.990000000000002)."""
    from pad_service.resolution import decimals_for

    wait_for(lambda: get(pad, "/api/telemetry"), 10, "telemetry rows")
    seen: set[str] = set()
    for path in ("/api/status", "/api/info", "/api/telemetry", "/api/health", "/api/session"):
        for key, v in _physical_numbers(get(pad, path)):
            assert round(v, decimals_for(key)) == v, f"{path}: {key} = {v!r}"
            seen.add(key[key.rfind("_"):])
    assert {"_c", "_k", "_w", "_m", "_s"} <= seen, seen


def test_session_endpoint_shape(pad):
    body = get(pad, "/api/session")
    assert set(body) == {"current", "recent"}


def test_websocket_pushes_statuses_and_events(pad):
    url = pad.http_url.replace("http://", "ws://") + "/api/live"

    async def collect():
        got = []
        async with websockets.connect(url) as ws:
            post(pad, "/api/control/contrast", {"contrast_k": 8.0})  # makes an event
            deadline = time.monotonic() + 4
            def enough():
                return sum(m["type"] == "status" for m in got) >= 3 and any(m["type"] == "event" for m in got)
            while time.monotonic() < deadline and not enough():
                got.append(json.loads(await asyncio.wait_for(ws.recv(), 3)))
        return got

    msgs = asyncio.run(collect())
    statuses = [parse(PadStatus, m["status"]) for m in msgs if m["type"] == "status"]
    events = [m for m in msgs if m["type"] == "event"]
    assert len(statuses) >= 3
    assert [s.seq for s in statuses] == sorted(s.seq for s in statuses)
    assert events and events[0]["event"]["kind"] and "message" in events[0]["event"]


def test_dashboard_is_served_at_root(pad):
    r = httpx.get(pad.http_url + "/", timeout=5)
    assert r.status_code == 200 and "<html" in r.text.lower()


def test_events_survive_a_restart(tmp_path):
    first = start_sim_pad(tmp_path, pad_id="pad-restart", time_scale=TIME_SCALE, operator_token=TOKEN)
    try:
        assert post(first, "/api/control/contrast", {"contrast_k": 7.5}).json()["ok"]
        before = get(first, "/api/events")
    finally:
        first.stop()
    second = start_sim_pad(tmp_path, pad_id="pad-restart", time_scale=TIME_SCALE, operator_token=TOKEN)
    try:
        after = get(second, "/api/events", limit=1000)
    finally:
        second.stop()
    ids = {e["id"] for e in after}
    assert {e["id"] for e in before} <= ids
    assert any("7.5 K" in e["message"] for e in after)
    assert any(e["message"] == "pad service stopped" for e in after)


def test_the_api_page_loads_nothing_from_outside_the_pad(pad):
    # the pad network is offline: /api/docs must not point a browser at a CDN
    import re

    r = httpx.get(pad.http_url + "/api/docs", timeout=5)
    assert r.status_code == 200 and "text/html" in r.headers["content-type"]
    refs = re.findall(r"""(?:src|href)=["']([^"']+)["']""", r.text) + re.findall(r"""url: ?["']([^"']+)["']""", r.text)
    assert refs, r.text
    assert not [u for u in refs if re.match(r"^(https?:)?//", u)], refs  # nothing from another host
    for u in refs:
        a = httpx.get(pad.http_url + u, timeout=5)
        assert a.status_code == 200 and len(a.content) > 100, (u, a.status_code)
    assert "swagger-ui-bundle.js" in r.text and get(pad, "/api/openapi.json")["info"]["title"].startswith("tland pad")
