"""The registry joins a fleet that runs Zenoh over mutual TLS (``--zenoh-config FILE``):
with a certificate from the fleet CA it sees the pads, with a rogue one it sees nothing."""

from __future__ import annotations

import json
import shutil
import socket
import subprocess
import time

import httpx
import pytest

from registry.simpad import SimPadFleet, fleet_infos
from registry.zenoh_config import ZenohSettings
from sim.testing.registry import TLAND, RegistryProcess

from .conftest import wait_until

OPENSSL = shutil.which("openssl")


def _openssl(*args: str, cwd) -> None:
    subprocess.run([OPENSSL, *args], cwd=cwd, check=True, capture_output=True)


def _ca(d, name):
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "2", "-subj", f"/CN={name}",
             "-keyout", f"{name}-key.pem", "-out", f"{name}.pem", cwd=d)


def _cert(d, ca, cn):
    (d / f"{cn}.ext").write_text("subjectAltName=DNS:localhost,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n"
                                 "keyUsage=digitalSignature,keyEncipherment\nextendedKeyUsage=serverAuth,clientAuth\n")
    _openssl("req", "-newkey", "rsa:2048", "-nodes", "-subj", f"/CN={cn}", "-keyout", f"{cn}-key.pem",
             "-out", f"{cn}.csr", cwd=d)
    _openssl("x509", "-req", "-in", f"{cn}.csr", "-CA", f"{ca}.pem", "-CAkey", f"{ca}-key.pem", "-CAcreateserial",
             "-days", "2", "-extfile", f"{cn}.ext", "-out", f"{cn}-cert.pem", cwd=d)


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def tls_fleet(tmp_path):
    if OPENSSL is None:
        pytest.fail("the openssl command is needed to make test certificates (Debian package openssl)")
    _ca(tmp_path, "fleet-ca")
    _ca(tmp_path, "rogue-ca")
    _cert(tmp_path, "fleet-ca", "pads")
    _cert(tmp_path, "fleet-ca", "registry")
    _cert(tmp_path, "rogue-ca", "impostor")
    ep = f"tls/127.0.0.1:{_port()}"
    pads_cfg = tmp_path / "pads.json5"
    pads_cfg.write_text(json.dumps({"transport": {"link": {"tls": {
        "root_ca_certificate": str(tmp_path / "fleet-ca.pem"),
        "listen_private_key": str(tmp_path / "pads-key.pem"),
        "listen_certificate": str(tmp_path / "pads-cert.pem"),
        "enable_mtls": True,
    }}}}))
    from sim.testing.fleet import fleet_at
    fleet = SimPadFleet(fleet_infos(3, seed=9), period_s=0.5, signer_for=fleet_at(tmp_path / "fleet").signer,
                        settings=ZenohSettings(listen=(ep,), config_file=str(pads_cfg))).start()
    try:
        yield tmp_path, ep, fleet
    finally:
        fleet.close()


def _registry_cfg(d, who: str, ca: str):
    cfg = d / f"{who}.json5"
    cfg.write_text(json.dumps({"transport": {"link": {"tls": {
        "root_ca_certificate": str(d / f"{ca}.pem"),
        "connect_private_key": str(d / f"{who}-key.pem"),
        "connect_certificate": str(d / f"{who}-cert.pem"),
        "enable_mtls": True,
    }}}}))
    return cfg


def _start(d, name, cfg, ep) -> RegistryProcess:
    db = d / f"{name}.db"
    from sim.testing.fleet import fleet_at
    argv = [TLAND, "registry", "--db", str(db), "--http", "127.0.0.1:0", "--zenoh-config", str(cfg),
            "--zenoh-connect", ep, *fleet_at(d / "fleet").args("registry", "registry")]
    return RegistryProcess(argv, d / f"{name}.log", db, ep)


def test_registry_with_a_fleet_certificate_sees_the_pads(tls_fleet):
    d, ep, fleet = tls_fleet
    with _start(d, "registry", _registry_cfg(d, "registry", "fleet-ca"), ep) as reg:
        wait_until(lambda: httpx.get(f"{reg.http_url}/api/health", timeout=5).json()["ready"] == 3,
                   timeout_s=15, what="pads over mTLS")
        ids = [p["pad_id"] for p in httpx.get(f"{reg.http_url}/api/pads", timeout=5).json()["pads"]]
        assert ids == sorted(fleet.pad_ids)


def test_registry_with_a_rogue_certificate_sees_nothing(tls_fleet):
    d, ep, _ = tls_fleet
    # It trusts the fleet CA (so it would accept the pads), but its own certificate is not the fleet's.
    cfg = d / "impostor.json5"
    cfg.write_text(json.dumps({"transport": {"link": {"tls": {
        "root_ca_certificate": str(d / "fleet-ca.pem"),
        "connect_private_key": str(d / "impostor-key.pem"),
        "connect_certificate": str(d / "impostor-cert.pem"),
        "enable_mtls": True,
    }}}}))
    with _start(d, "impostor", cfg, ep) as reg:
        time.sleep(3.0)
        h = httpx.get(f"{reg.http_url}/api/health", timeout=5).json()
        assert h["pads"] == 0 and h["online"] == 0
