"""Named operator accounts: `tland pad operator add`, salted hashes in the config, viewer and
operator roles, and every control action in the event log with the operator's name."""

from __future__ import annotations

import subprocess

import httpx
import pytest

from pad_service.operators import AuthRefused, Operator, OperatorBook, Role, hash_token, verify_token
from sim.testing.pad import start_sim_pad, tland_command
from tests.pad_service.conftest import TIME_SCALE

LEGACY_TOKEN = "legacy-operator-token"


def add_operator(config, name: str, role: str = "operator") -> str:
    out = subprocess.run([*tland_command(), "pad", "operator", "add", name, "--config", str(config), "--role", role],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()[-1]


def test_a_token_hash_is_salted_and_checks_only_its_token():
    a, b = hash_token("same-token"), hash_token("same-token")
    assert a != b and a.startswith("scrypt$")
    assert verify_token("same-token", a) and not verify_token("other-token", a)


def test_the_book_tells_operator_viewer_and_stranger_apart():
    book = OperatorBook((Operator(name="alice", role=Role.OPERATOR, token_hash=hash_token("alice-secret")),
                         Operator(name="bob", role=Role.VIEWER, token_hash=hash_token("bob-secret"))))
    assert book.authenticate("Bearer alice:alice-secret").name == "alice"
    assert book.authenticate("Bearer bob:bob-secret").role is Role.VIEWER
    for header, status in (("Bearer alice:bob-secret", 403), ("Bearer mallory:x", 403), (None, 401), ("Basic abc", 401),
                           ("Bearer alice-secret", 403)):
        with pytest.raises(AuthRefused) as info:
            book.authenticate(header)
        assert info.value.status == status, header


def test_add_refuses_a_name_twice_and_a_bad_name(tmp_path):
    cfg = tmp_path / "pad.toml"
    cfg.write_text("[http]\n")
    add_operator(cfg, "carol")
    again = subprocess.run([*tland_command(), "pad", "operator", "add", "carol", "--config", str(cfg)],
                           capture_output=True, text=True, timeout=30)
    assert again.returncode == 2 and "already" in again.stderr
    bad = subprocess.run([*tland_command(), "pad", "operator", "add", "Bad Name", "--config", str(cfg)],
                         capture_output=True, text=True, timeout=30)
    assert bad.returncode == 2
    assert "token_hash" in cfg.read_text() and "carol" in cfg.read_text()


@pytest.fixture(scope="module")
def pad(tmp_path_factory):
    d = tmp_path_factory.mktemp("operators")
    cfg = d / "pad.toml"
    cfg.write_text('[http]\nbind = "127.0.0.1:0"\n')
    tokens = {"alice": add_operator(cfg, "alice"), "bob": add_operator(cfg, "bob", "viewer")}
    assert tokens["alice"] not in cfg.read_text()  # only its hash is stored
    p = start_sim_pad(d, pad_id="pad-ops", time_scale=TIME_SCALE, operator_token=LEGACY_TOKEN,
                      extra_args=["--config", str(cfg)])
    try:
        yield p, tokens
    finally:
        p.stop()


def test_an_operators_action_is_logged_with_her_name(pad):
    p, tokens = pad
    h = {"Authorization": f"Bearer alice:{tokens['alice']}"}
    check = httpx.get(p.http_url + "/api/auth/check", headers=h, timeout=5).json()
    assert check["name"] == "alice" and check["role"] == "operator"
    r = httpx.post(p.http_url + "/api/control/contrast", json={"contrast_k": 9.0}, headers=h, timeout=5)
    assert r.status_code == 200 and "alice" in r.json()["message"]
    events = httpx.get(p.http_url + "/api/events", params={"kind": "control"}, timeout=5).json()
    assert events[-1]["data"]["operator"] == "alice" and "by alice" in events[-1]["message"]


def test_a_viewer_logs_in_but_may_not_act(pad):
    p, tokens = pad
    h = {"Authorization": f"Bearer bob:{tokens['bob']}"}
    assert httpx.get(p.http_url + "/api/auth/check", headers=h, timeout=5).json()["role"] == "viewer"
    r = httpx.post(p.http_url + "/api/control/heating", json={"on": False}, headers=h, timeout=5)
    assert r.status_code == 403 and "viewer" in r.json()["message"]
    assert httpx.get(p.http_url + "/api/controls", timeout=5).json()["heating_on"] is True


def test_wrong_names_and_tokens_are_refused_and_the_single_token_still_works(pad):
    p, tokens = pad
    for cred in (f"alice:{tokens['bob']}", f"mallory:{tokens['alice']}", tokens["alice"]):
        r = httpx.post(p.http_url + "/api/control/heating", json={"on": True}, headers={"Authorization": f"Bearer {cred}"},
                       timeout=5)
        assert r.status_code == 403, cred
    r = httpx.post(p.http_url + "/api/control/heating", json={"on": True},
                   headers={"Authorization": f"Bearer {LEGACY_TOKEN}"}, timeout=5)
    assert r.status_code == 200
    ev = httpx.get(p.http_url + "/api/events", params={"kind": "control"}, timeout=5).json()[-1]
    assert ev["data"]["operator"] == "operator"
