"""The operator's authentication rules at the API, against a real ``tland pad --sim``:
reading is open, every control needs ``Authorization: Bearer <operator token>``:
401 without one, 403 with a wrong one, and a refused request changes nothing."""

from __future__ import annotations

import httpx
import pytest

from dashkit import OPERATOR_TOKEN, wait_until

CONTROLS = {
    "/api/control/heating": {"on": True},
    "/api/control/standby": {"on": False},
    "/api/control/contrast": {"contrast_k": 8.0},
    "/api/control/clear-faults": {},
}
READS = ["/api/info", "/api/status", "/api/events", "/api/telemetry", "/api/session"]


@pytest.fixture(scope="module")
def http(sim_pad):
    with httpx.Client(base_url=sim_pad.http_url, timeout=5.0) as c:
        yield c


def bearer(token: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {token}"}


@pytest.mark.parametrize("path", list(CONTROLS))
def test_control_without_a_token_is_401(http, path):
    r = http.post(path, json=CONTROLS[path])
    assert r.status_code == 401, r.text


@pytest.mark.parametrize("path", list(CONTROLS))
def test_control_with_a_wrong_token_is_403(http, path):
    r = http.post(path, json=CONTROLS[path], headers=bearer("wrong-" + OPERATOR_TOKEN))
    assert r.status_code == 403, r.text


@pytest.mark.parametrize("header", ["Basic dXNlcjpwYXNz", f"Token {OPERATOR_TOKEN}", "Bearer", f"Bearer{OPERATOR_TOKEN}"])
def test_malformed_authorization_is_refused(http, header):
    r = http.post("/api/control/heating", json={"on": False}, headers={"Authorization": header})
    assert r.status_code in (401, 403), r.text


def test_auth_check_tells_the_login_form(http):
    assert http.get("/api/auth/check").status_code == 401
    assert http.get("/api/auth/check", headers=bearer("nope-nope-nope")).status_code == 403
    assert http.get("/api/auth/check", headers=bearer(OPERATOR_TOKEN)).status_code == 200


def test_token_in_the_query_string_is_not_accepted(http):
    r = http.post(f"/api/control/heating?token={OPERATOR_TOKEN}", json={"on": False})
    assert r.status_code == 401


@pytest.mark.parametrize("path", READS)
def test_reading_needs_no_token(http, path):
    assert http.get(path).status_code == 200


def test_refused_control_changes_nothing_and_the_right_token_works(http):
    before = http.get("/api/status").json()
    assert before["state"] != "OFF"
    assert http.post("/api/control/heating", json={"on": False}, headers=bearer("wrong-token-123")).status_code == 403
    assert http.post("/api/control/heating", json={"on": False}).status_code == 401
    # give the service a few poll cycles: heating must still be on
    wait_until(lambda: http.get("/api/status").json()["seq"] >= before["seq"] + 3, 10, "three more statuses")
    assert http.get("/api/status").json()["state"] != "OFF"

    r = http.post("/api/control/heating", json={"on": False}, headers=bearer(OPERATOR_TOKEN))
    assert r.status_code == 200 and r.json()["ok"] is True, r.text
    wait_until(lambda: http.get("/api/status").json()["state"] == "OFF", 10, "OFF after heating off")
    r = http.post("/api/control/heating", json={"on": True}, headers=bearer(OPERATOR_TOKEN))
    assert r.status_code == 200 and r.json()["ok"] is True
    wait_until(lambda: http.get("/api/status").json()["state"] != "OFF", 10, "heating back on")
