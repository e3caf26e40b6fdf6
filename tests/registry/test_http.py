"""The HTTP API and the fleet page of a real ``tland registry`` process."""

from __future__ import annotations

import httpx
import pytest

from protocol.messages import ErrorReply, PadState, RegistryAnswer, RegistryPadHistory
from registry.geo import great_circle_m
from sim.testing.registry import start_registry

from .conftest import HOME, wait_until

DASH = "http://dash.example/{pad_id}/"


@pytest.fixture(scope="module")
def _shared(tmp_path_factory):
    """One registry process and fleet for the module (process start-up dominates otherwise)."""
    from registry.simpad import SimPadFleet, fleet_infos
    from registry.zenoh_config import ZenohSettings

    tmp = tmp_path_factory.mktemp("http")
    with start_registry(tmp, extra_args=["--dashboard-url", DASH]) as reg:
        fleet = SimPadFleet(fleet_infos(6, center=HOME, seed=3), period_s=0.5, signer_for=reg.fleet.signer,
                            settings=ZenohSettings(connect=(reg.zenoh_endpoint,))).start()
        http = httpx.Client(base_url=reg.http_url, timeout=5.0)
        try:
            yield reg, fleet, http
        finally:
            http.close()
            fleet.close()


@pytest.fixture
def running(_shared):
    """The shared registry with every pad READY again (tests change states)."""
    reg, fleet, http = _shared
    for p in fleet.pad_ids:
        fleet.set_state(p, PadState.READY)
    wait_until(lambda: http.get("/api/health").json()["ready"] == 6, what="6 ready pads over HTTP")
    return reg, fleet, http


def _dist(fleet, pad_id):
    s = fleet.info(pad_id).site
    return great_circle_m(*HOME, s.lat_deg, s.lon_deg)


def test_list_nearest_and_not_ready_exclusion(running):
    _, fleet, http = running
    warming = fleet.pad_ids[0]
    fleet.set_state(warming, PadState.WARMING)
    wait_until(lambda: http.get("/api/health").json()["ready"] == 5, what="warming pad seen")

    listed = RegistryAnswer.model_validate_json(http.get("/api/pads").content)
    assert [r.pad_id for r in listed.pads] == sorted(fleet.pad_ids)

    r = http.get("/api/pads/nearest", params={"near": f"{HOME[0]},{HOME[1]}", "limit": 10})
    assert r.status_code == 200
    nearest = RegistryAnswer.model_validate_json(r.content)
    want = sorted((p for p in fleet.pad_ids if p != warming), key=lambda p: _dist(fleet, p))
    assert [x.pad_id for x in nearest.pads] == want
    assert [x.distance_m for x in nearest.pads] == pytest.approx([_dist(fleet, p) for p in want])

    r = http.get("/api/pads", params={"near": f"{HOME[0]},{HOME[1]}", "ready": "true", "limit": 2})
    assert [x.pad_id for x in RegistryAnswer.model_validate_json(r.content).pads] == want[:2]


@pytest.mark.parametrize("path, params, status, detail", [
    ("/api/pads", {"near": "91,0"}, 400, "near_lat_deg"),
    ("/api/pads", {"limit": "-3"}, 400, "limit"),
    ("/api/pads", {"bogus": "1"}, 400, "bogus"),
    ("/api/pads/nearest", {}, 400, "near"),
    ("/api/pads/nearest", {"near": "48,11", "ready": "false"}, 400, "nearest returns ready pads only"),
    ("/api/pads/sim-000", {"limit": "0"}, 400, "limit"),
    ("/api/pads/no-such-pad", {}, 404, "the registry has never seen this pad"),
])
def test_bad_requests_get_an_error_reply(running, path, params, status, detail):
    _, _, http = running
    r = http.get(path, params=params)
    assert r.status_code == status
    body = ErrorReply.model_validate_json(r.content)
    assert any(detail in d for d in body.details), body


def test_one_pad_with_history(running):
    _, fleet, http = running
    pad = fleet.pad_ids[2]
    fleet.set_state(pad, PadState.DEGRADED)
    wait_until(lambda: http.get(f"/api/pads/{pad}").json()["record"]["last_status"]["state"] == "DEGRADED",
               what="degraded seen")
    h = RegistryPadHistory.model_validate_json(http.get(f"/api/pads/{pad}").content)
    assert h.record.info == fleet.info(pad)
    assert [s.state for s in h.history][-2:] == [PadState.READY, PadState.DEGRADED]


def test_fleet_view_has_dashboard_links_and_readiness(running):
    _, fleet, http = running
    body = http.get("/api/fleet").json()
    assert [p["record"]["pad_id"] for p in body["pads"]] == sorted(fleet.pad_ids)
    assert all(p["ready"] for p in body["pads"])
    assert body["pads"][0]["dashboard_url"] == DASH.format(pad_id=body["pads"][0]["record"]["pad_id"])


def test_the_fleet_page_and_its_assets_are_served_at_root(running):
    _, _, http = running
    page = http.get("/")
    assert page.status_code == 200 and "text/html" in page.headers["content-type"]
    assert "<table id=\"pads\"" in page.text and "fleet.js" in page.text
    for asset in ("fleet.js", "fleet.css", "common.css"):
        r = http.get(f"/{asset}")
        assert r.status_code == 200 and len(r.content) > 100, asset
