"""`tland keys`: a fleet provisioned step by step verifies a device's signed message."""

from __future__ import annotations

import stat
import subprocess
import sys

from protocol.messages import PadState, PadStatus
from protocol.trust import Role, Signer, TrustStore, Verifier


def tland(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "tland.cli", "keys", *args], capture_output=True, text=True, timeout=30)


def test_provisioning_by_hand_gives_keys_that_verify(tmp_path):
    d = str(tmp_path)
    assert tland("fleet-init", "--fleet", "f9", "--out", d).returncode == 0
    r = tland("new", "--role", "pad", "--id", "pad-01", "--out", d)
    assert r.returncode == 0 and "pad-01.pub" in r.stdout
    assert stat.S_IMODE((tmp_path / "pad-01.key").stat().st_mode) == 0o600
    assert tland("sign", "--root", f"{d}/fleet-root.key", f"{d}/pad-01.pub").returncode == 0
    assert "pad pad-01" in tland("show", f"{d}/pad-01.cert").stdout
    assert "fleet f9" in tland("show", f"{d}/trust.toml").stdout
    st = PadStatus(pad_id="pad-01", seq=1, stamp_s=0.0, state=PadState.OFF, ready=False, reasons=["off"])
    raw = Signer.load(tmp_path / "pad-01.key").sign_message(st, "k")
    v = Verifier(TrustStore.load(tmp_path / "trust.toml")).verify(raw, PadStatus, key_expr="k", role=Role.PAD)
    assert v.signer.id == "pad-01"
    # revoke it: the same message no longer verifies
    assert tland("revoke", "--trust", f"{d}/trust.toml", f"{d}/pad-01.pub").returncode == 0
    raw = Signer.load(tmp_path / "pad-01.key").sign_message(st, "k")
    try:
        Verifier(TrustStore.load(tmp_path / "trust.toml")).verify(raw, PadStatus, key_expr="k", role=Role.PAD)
        raise AssertionError("a revoked key verified")
    except Exception as exc:  # TrustError
        assert "revoked" in str(exc)


def test_existing_files_are_not_overwritten_and_errors_say_why(tmp_path):
    d = str(tmp_path)
    assert tland("new", "--role", "vehicle", "--id", "uav-01", "--out", d).returncode == 0
    r = tland("new", "--role", "vehicle", "--id", "uav-01", "--out", d)
    assert r.returncode == 2 and "--force" in r.stderr
    r = tland("sign", "--root", f"{d}/uav-01.key", f"{d}/uav-01.pub")
    assert r.returncode == 2 and "not a fleet root" in r.stderr
    assert "default" in tland("new", "--help").stdout
