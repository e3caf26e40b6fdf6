"""HTTPS for the API, the WebSocket and the dashboard (``[http] tls_cert_file``/``tls_key_file``,
``--tls-cert``/``--tls-key``): the operator token never crosses the network in clear."""

from __future__ import annotations

import asyncio
import json
import shutil
import ssl

import httpx
import pytest
import websockets

from sim.testing.pad import start_sim_pad
from tests.pad_service.conftest import TIME_SCALE
from tests.pad_service.test_zenoh_tls import make_ca, make_cert

TOKEN = "tls-test-operator-token"


@pytest.fixture(scope="module")
def certs(tmp_path_factory):
    if shutil.which("openssl") is None:
        pytest.fail("the openssl command is needed to make test certificates (Debian package openssl)")
    d = tmp_path_factory.mktemp("https")
    make_ca(d, "site-ca")
    make_cert(d, "site-ca", "pad")
    return d


@pytest.fixture(scope="module")
def pad(certs, tmp_path_factory):
    p = start_sim_pad(tmp_path_factory.mktemp("tlspad"), pad_id="pad-tls", time_scale=TIME_SCALE, operator_token=TOKEN,
                      extra_args=["--tls-cert", str(certs / "pad-cert.pem"), "--tls-key", str(certs / "pad-key.pem")])
    try:
        yield p
    finally:
        p.stop()


def test_the_api_answers_over_https_only(pad, certs):
    assert pad.http_url.startswith("https://127.0.0.1:")
    ca = ssl.create_default_context(cafile=str(certs / "site-ca.pem"))
    with httpx.Client(base_url=pad.http_url, verify=ca, timeout=5) as c:
        assert c.get("/api/status").json()["pad_id"] == "pad-tls"
        r = c.post("/api/control/heating", json={"on": True}, headers={"Authorization": f"Bearer {TOKEN}"})
        assert r.status_code == 200 and r.json()["ok"]
        assert "<html" in c.get("/").text.lower()  # the dashboard, which opens wss:// under https
        info = c.get("/api/info").json()
        assert info["dashboard_url"].startswith("https://")
    with pytest.raises(httpx.HTTPError):
        httpx.get(pad.http_url.replace("https://", "http://") + "/api/status", timeout=5)
    with pytest.raises(httpx.ConnectError):  # a certificate nobody vouched for
        httpx.get(pad.http_url + "/api/status", timeout=5)


def test_the_live_feed_runs_over_wss(pad, certs):
    ca = ssl.create_default_context(cafile=str(certs / "site-ca.pem"))

    async def go() -> dict:
        async with websockets.connect(pad.http_url.replace("https://", "wss://") + "/api/live", ssl=ca) as ws:
            return json.loads(await asyncio.wait_for(ws.recv(), 5))

    assert asyncio.run(go())["type"] == "status"


def test_half_a_certificate_is_a_config_error(certs, tmp_path):
    from sim.testing.pad import SimPadError
    with pytest.raises(SimPadError, match="tls"):
        start_sim_pad(tmp_path, pad_id="pad-half", time_scale=TIME_SCALE, start_timeout_s=20,
                      extra_args=["--tls-cert", str(certs / "pad-cert.pem")])
