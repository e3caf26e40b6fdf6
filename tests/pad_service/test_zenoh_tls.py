"""Zenoh mTLS + access control on the pad: only fleet certificates get answers.

Certificates are made here with the openssl CLI: a fleet CA signs the pad's certificate and the
clients'; a second, rogue CA signs an impostor's. The pad runs with the documented zenoh config
(see pad_service/node.py and pad_service/examples/zenoh-mtls.json5).
"""

from __future__ import annotations

import json
import shutil
import subprocess

import pytest
import zenoh

from protocol import keys
from protocol.messages import PadInfo, parse
from protocol.trust import open_envelope  # these tests are about reachability, not signatures
from sim.testing.pad import start_sim_pad
from tests.conftest import free_tcp_port

OPENSSL = shutil.which("openssl")


def _run(*args: str, cwd) -> None:
    subprocess.run([OPENSSL, *args], cwd=cwd, check=True, capture_output=True)


def make_ca(d, name: str) -> None:
    _run("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", f"/CN={name}",
         "-keyout", f"{name}-key.pem", "-out", f"{name}.pem", cwd=d)


def make_cert(d, ca: str, cn: str) -> None:
    ext = d / f"{cn}.ext"
    ext.write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n"
                   "keyUsage=digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth,clientAuth\n")
    _run("req", "-newkey", "rsa:2048", "-nodes", "-subj", f"/CN={cn}", "-keyout", f"{cn}-key.pem", "-out", f"{cn}.csr", cwd=d)
    _run("x509", "-req", "-in", f"{cn}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}-key.pem", "-CAcreateserial",
         "-days", "2", "-extfile", ext.name, "-out", f"{cn}-cert.pem", cwd=d)


@pytest.fixture(scope="module")
def tls_pad(tmp_path_factory):
    if OPENSSL is None:
        pytest.fail("the openssl command is needed to make test certificates (Debian package openssl)")
    d = tmp_path_factory.mktemp("tls")
    make_ca(d, "fleet-ca")
    make_ca(d, "rogue-ca")
    for cn in ("pad", "vehicle-01", "stranger"):
        make_cert(d, "fleet-ca", cn)
    make_cert(d, "rogue-ca", "impostor")
    port = free_tcp_port()
    cfg = {
        "transport": {"link": {"tls": {
            "root_ca_certificate": str(d / "fleet-ca.pem"),
            "listen_private_key": str(d / "pad-key.pem"),
            "listen_certificate": str(d / "pad-cert.pem"),
            "enable_mtls": True,
        }}},
        "access_control": {
            "enabled": True,
            "default_permission": "deny",
            "rules": [{"id": "fleet", "permission": "allow", "flows": ["ingress", "egress"],
                       "messages": ["put", "delete", "declare_subscriber", "query", "reply", "declare_queryable",
                                    "liveliness_token", "liveliness_query", "declare_liveliness_subscriber"],
                       "key_exprs": ["tland/**"]}],
            "subjects": [{"id": "fleet-members", "cert_common_names": ["vehicle-01"]}],
            "policies": [{"rules": ["fleet"], "subjects": ["fleet-members"]}],
        },
    }
    (d / "zenoh.json5").write_text(json.dumps(cfg, indent=2))
    # The firmware link plays no part here: the pad runs without one (STALE), which keeps it light.
    pad = start_sim_pad(d, pad_id="pad-tls", time_scale=50.0, zenoh_port=port,
                        extra_args=["--zenoh-listen", f"tls/127.0.0.1:{port}", "--zenoh-config", str(d / "zenoh.json5"), "--firmware-port", "/dev/nonexistent"])
    try:
        yield pad, d, port
    finally:
        pad.stop()


def client(d, port: int, cert: str | None, ca: str = "fleet-ca") -> zenoh.Session:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')  # peer: opening succeeds even when the pad refuses the link
    cfg.insert_json5("connect/endpoints", json.dumps([f"tls/127.0.0.1:{port}"]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    tls = {"root_ca_certificate": str(d / f"{ca}.pem"), "verify_name_on_connect": False}
    if cert is not None:
        tls.update(connect_private_key=str(d / f"{cert}-key.pem"), connect_certificate=str(d / f"{cert}-cert.pem"))
        tls["enable_mtls"] = True
    cfg.insert_json5("transport/link/tls", json.dumps(tls))
    return zenoh.open(cfg)


def infos(session: zenoh.Session) -> list[PadInfo]:
    return [parse(PadInfo, open_envelope(r.ok.payload.to_bytes()).payload) for r in session.get(keys.ALL_PADS_INFO, timeout=3.0) if r.ok is not None]


def test_a_fleet_certificate_gets_the_pad_info(tls_pad):
    pad, d, port = tls_pad
    s = client(d, port, "vehicle-01")
    try:
        got = infos(s)
    finally:
        s.close()
    assert [i.pad_id for i in got] == ["pad-tls"]


@pytest.mark.parametrize("cert,ca,why", [
    (None, "fleet-ca", "no client certificate"),
    ("impostor", "fleet-ca", "certificate from another CA"),
    ("stranger", "fleet-ca", "fleet certificate whose name the access control does not list"),
])
def test_clients_without_the_right_certificate_get_nothing(tls_pad, cert, ca, why):
    pad, d, port = tls_pad
    s = client(d, port, cert, ca)
    try:
        got = infos(s)
    finally:
        s.close()
    assert got == [], why
    assert pad.alive
