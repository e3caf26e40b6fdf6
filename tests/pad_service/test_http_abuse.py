"""The HTTP API of a running ``tland pad --sim`` under hostile input: oversized and endless bodies,
deeply nested JSON, numbers JSON cannot hold, unknown fields, out-of-range query parameters, a
foreign Host header (DNS rebinding), and a generated corpus of malformed requests on every route.
Nothing may answer 500; every refusal names what was wrong."""

from __future__ import annotations

import asyncio
import json
import socket
import time
from urllib.parse import urlsplit

import httpx
import pytest
import websockets
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.pad_service.conftest import module_pad

TOKEN = "abuse-test-operator-token"
BODY_LIMIT_BYTES = 4096  # pad_service.api.MAX_BODY_BYTES, the documented limit
RSS_GROWTH_LIMIT_MB = 40.0
CORPUS_EXAMPLES = 400

CONTROL_ROUTES = ("/api/control/heating", "/api/control/standby", "/api/control/contrast", "/api/control/clear-faults")
SIM_ROUTES = ("/api/sim/inject-fault", "/api/sim/world")
GET_ROUTES = ("/api/info", "/api/status", "/api/events", "/api/telemetry", "/api/session", "/api/health",
              "/api/controls", "/api/auth/check", "/", "/index.html", "/api/openapi.json")


pad = module_pad("pad-abuse", operator_token=TOKEN)


def auth() -> dict[str, str]:
    return {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}


def post_raw(pad, path: str, content: bytes | str, headers: dict[str, str] | None = None) -> httpx.Response:
    return httpx.post(pad.http_url + path, content=content, headers=headers or auth(), timeout=10)


def rss_mb(pid: int) -> float:
    for line in open(f"/proc/{pid}/status"):
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    raise AssertionError("no VmRSS")


# ---- body size -----------------------------------------------------------------------------------

@pytest.mark.parametrize("path", CONTROL_ROUTES + SIM_ROUTES)
def test_body_over_the_limit_is_413(pad, path):
    body = json.dumps({"on": True, "pad": "x" * (BODY_LIMIT_BYTES * 4)})
    r = post_raw(pad, path, body)
    assert r.status_code == 413, r.text
    assert str(BODY_LIMIT_BYTES) in r.json()["message"]


def test_endless_chunked_bodies_do_not_grow_the_service(pad):
    """Four 64 MB chunked bodies without a token on the sim endpoint (the attack that took the
    service from 234 MB to 1 GB): refused after the limit, memory flat."""
    before = rss_mb(pad.proc.pid)
    chunk = b"[" * 65536

    def endless():
        for _ in range(1024):  # 64 MB unless the server stops reading
            yield chunk

    for _ in range(4):
        try:
            r = httpx.post(pad.http_url + "/api/sim/world", content=endless(), timeout=10,
                           headers={"Content-Type": "application/json"})
            assert r.status_code == 413
        except (httpx.RemoteProtocolError, httpx.WriteError, httpx.ReadError):
            pass  # the server answered 413 and closed while we were still sending: also right
    grown = rss_mb(pad.proc.pid) - before
    print(f"RSS {before:.0f} MB -> {before + grown:.0f} MB after 4 x 64 MB chunked bodies")
    assert grown < RSS_GROWTH_LIMIT_MB
    assert httpx.get(pad.http_url + "/api/status", timeout=5).status_code == 200


def test_websocket_messages_over_the_limit_close_the_socket(pad):
    async def go() -> None:
        async with websockets.connect(pad.http_url.replace("http", "ws") + "/api/live") as ws:
            await ws.recv()
            await ws.send("x" * (BODY_LIMIT_BYTES * 4))
            with pytest.raises(websockets.ConnectionClosed):
                for _ in range(100):
                    await asyncio.wait_for(ws.recv(), 5)

    asyncio.run(go())


# ---- JSON ----------------------------------------------------------------------------------------

def test_deeply_nested_json_is_400(pad):
    depth = 1800  # fits the body limit, deeper than Python's recursion limit
    body = '{"on": ' + "[" * depth + "]" * depth + "}"
    assert len(body) < BODY_LIMIT_BYTES
    r = post_raw(pad, "/api/control/heating", body)
    assert r.status_code == 400, r.text
    assert "nest" in r.json()["message"]


@pytest.mark.parametrize("literal", ["Infinity", "-Infinity", "NaN", "1e400", "-1e400", "1" + "0" * 400])
def test_numbers_json_cannot_hold_are_refused_naming_the_field(pad, literal):
    for path, field in (("/api/control/contrast", "contrast_k"), ("/api/sim/world", "ambient_c")):
        r = post_raw(pad, path, f'{{"{field}": {literal}}}')
        assert r.status_code in (400, 422), r.text
        reply = r.json()
        assert reply["ok"] is False and reply["field"] == field, reply


@pytest.mark.parametrize("path,body,field", [
    ("/api/control/heating", {"on": True, "by": "mallory"}, "by"),
    ("/api/control/standby", {"on": False, "force": True}, "force"),
    ("/api/control/contrast", {"contrast_k": 8.0, "marker": 3}, "marker"),
    ("/api/control/clear-faults", {"mask": 65535}, "mask"),
    ("/api/sim/world", {"ambient_c": 20.0, "wind_m_s": 3}, "wind_m_s"),
    ("/api/sim/inject-fault", {"marker_id": 0, "faults": [], "channel": 2}, "channel"),
])
def test_unknown_fields_are_refused(pad, path, body, field):
    r = post_raw(pad, path, json.dumps(body))
    assert r.status_code == 422, r.text
    assert r.json()["field"] == field


@pytest.mark.parametrize("path,body,field", [
    ("/api/control/heating", {"on": "yes"}, "on"),
    ("/api/control/heating", {}, "on"),
    ("/api/control/contrast", {"contrast_k": True}, "contrast_k"),
    ("/api/control/contrast", {"contrast_k": 99}, "contrast_k"),
    ("/api/sim/inject-fault", {"marker_id": "0", "faults": []}, "marker_id"),
    ("/api/sim/inject-fault", {"marker_id": 0, "faults": "face_sensor_open"}, "faults"),
])
def test_wrong_types_name_the_field(pad, path, body, field):
    r = post_raw(pad, path, json.dumps(body))
    assert r.status_code == 422, r.text
    assert r.json()["field"] == field


@pytest.mark.parametrize("body", [b"", b"not json", b"\xff\xfe\x00", b"[1, 2]", b'"on"', b"{"])
def test_bodies_that_are_not_a_json_object_are_400(pad, body):
    r = post_raw(pad, "/api/control/heating", body)
    assert r.status_code == 400, r.text
    assert r.json()["ok"] is False


# ---- query parameters ----------------------------------------------------------------------------

@pytest.mark.parametrize("path,query,field", [
    ("/api/events", "since=99999999999999999999999", "since"),
    ("/api/events", "since=-1", "since"),
    ("/api/events", "since_s=1e400", "since_s"),
    ("/api/events", "since_s=nan", "since_s"),
    ("/api/events", "limit=0", "limit"),
    ("/api/events", "limit=99999999999999999999999", "limit"),
    ("/api/telemetry", "since=inf", "since"),
    ("/api/telemetry", "limit=abc", "limit"),
])
def test_out_of_range_query_parameters_are_400(pad, path, query, field):
    r = httpx.get(f"{pad.http_url}{path}?{query}", timeout=5)
    assert r.status_code == 400, r.text
    assert r.json()["field"] == field


# ---- Host header ---------------------------------------------------------------------------------

def test_foreign_host_header_is_refused(pad):
    """DNS rebinding: a page on evil.example resolving to 127.0.0.1 reads the open endpoints."""
    port = urlsplit(pad.http_url).port
    for host in (f"127.0.0.1:{port}", f"localhost:{port}", "localhost"):
        assert httpx.get(pad.http_url + "/api/status", headers={"Host": host}, timeout=5).status_code == 200, host
    for host in (f"evil.example:{port}", "evil.example", f"10.1.2.3:{port}"):
        r = httpx.get(pad.http_url + "/api/status", headers={"Host": host}, timeout=5)
        assert r.status_code == 400, host


def _ws_handshake_status(pad, host: str) -> str:
    u = urlsplit(pad.http_url)
    with socket.create_connection((u.hostname, u.port), timeout=5) as s:
        s.sendall(f"GET /api/live HTTP/1.1\r\nHost: {host}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                  "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n".encode())
        return s.recv(4096).split(b"\r\n", 1)[0].decode()


def test_foreign_host_header_is_refused_on_the_websocket(pad):
    assert " 101 " in _ws_handshake_status(pad, "127.0.0.1")
    status_line = _ws_handshake_status(pad, "evil.example")
    assert " 101 " not in status_line and status_line.startswith("HTTP/1.1 4"), status_line


# ---- corpus --------------------------------------------------------------------------------------

json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20),
    lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=12), kids, max_size=4),
    max_leaves=12)
FIELDS = ("on", "contrast_k", "marker_id", "faults", "ambient_c", "background_c", "extra_load_w")
objects = st.dictionaries(st.sampled_from(FIELDS) | st.text(max_size=8), json_values, max_size=4)


def _text(v) -> bytes:
    return json.dumps(v, allow_nan=True).encode()


bodies = (objects.map(_text) | json_values.map(_text) | st.binary(max_size=300)
          | st.integers(1, 3000).map(lambda d: b'{"on": ' + b"[" * d + b"]" * d + b"}")
          | st.sampled_from([b"1e400", b'{"contrast_k": 1e999}', b'{"on": NaN}', b'{"contrast_k": -Infinity}',
                             b'{"marker_id": 1' + b"0" * 5000 + b"}", b"\x00" * 10, b"{" * 4000]))
query_values = st.sampled_from(["99999999999999999999999", "-1", "1e400", "nan", "inf", "", "0", "abc", "%00",
                                "-99999999999999999999999", "1.5", "\u00e9"]) | st.text(max_size=30)
queries = st.dictionaries(st.sampled_from(["since", "since_s", "kind", "limit", "x"]), query_values, max_size=3)
HEADERS = st.sampled_from([auth(), {"Content-Type": "application/json"}, {"Authorization": "Bearer " + TOKEN},
                           {"Authorization": b"Bearer \xff", "Content-Type": "text/plain"},
                           {**auth(), "Content-Type": "application/x-www-form-urlencoded"}])


class Tally:
    tried = 0
    server_errors: list[str] = []


def test_corpus_of_malformed_requests_never_gets_a_500(pad):
    client = httpx.Client(base_url=pad.http_url, timeout=10)

    @settings(max_examples=CORPUS_EXAMPLES, deadline=None, derandomize=True, database=None,
              suppress_health_check=list(HealthCheck))
    @given(method=st.sampled_from(["GET", "POST", "PUT", "DELETE"]),
           path=st.sampled_from(CONTROL_ROUTES + SIM_ROUTES + GET_ROUTES), body=bodies, query=queries, headers=HEADERS)
    def attack(method, path, body, query, headers):
        try:
            r = client.request(method, path, content=body if method != "GET" else None, params=query, headers=headers)
        except httpx.HTTPError as exc:
            Tally.server_errors.append(f"{method} {path}: transport {exc!r}")
            return
        Tally.tried += 1
        if r.status_code >= 500:
            Tally.server_errors.append(f"{method} {path} {query} {body[:80]!r}: {r.status_code} {r.text[:200]}")

    try:
        attack()
        # the fixed worst cases, on every route, on top of the generated ones
        for path in CONTROL_ROUTES + SIM_ROUTES:
            for body in (b'{"x": ' + b"[" * 2000 + b"]" * 2000 + b"}", b'{"contrast_k": 1e400}', b'{"on": Infinity}'):
                r = client.post(path, content=body, headers=auth())
                Tally.tried += 1
                if r.status_code >= 500:
                    Tally.server_errors.append(f"POST {path} {body[:40]!r}: {r.status_code}")
    finally:
        client.close()
    print(f"malformed requests tried: {Tally.tried}, answered 5xx: {len(Tally.server_errors)}")
    assert not Tally.server_errors, "\n".join(Tally.server_errors[:20])
    assert httpx.get(pad.http_url + "/api/status", timeout=5).status_code == 200


def test_a_half_sent_body_does_not_hold_a_worker(pad):
    """A client announcing a body and sending nothing (slowloris) costs one idle socket, not the API."""
    u = urlsplit(pad.http_url)
    s = socket.create_connection((u.hostname, u.port))
    try:
        s.sendall(f"POST /api/control/heating HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Length: 100\r\n"
                  f"Authorization: Bearer {TOKEN}\r\n\r\n".encode())
        t0 = time.monotonic()
        assert httpx.get(pad.http_url + "/api/status", timeout=5).status_code == 200
        assert time.monotonic() - t0 < 2.0
    finally:
        s.close()
