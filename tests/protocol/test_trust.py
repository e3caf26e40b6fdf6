"""protocol.trust: keys, certificates, trust store, signed envelopes, freshness, refusal counters."""

from __future__ import annotations

import logging
import stat
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol.messages import PadState, PadStatus, PhaseHint, VehiclePhase
from protocol.trust import (
    Certificate,
    Credentials,
    DeviceKey,
    KeyFileError,
    Refusals,
    Role,
    Signer,
    TrustError,
    TrustStore,
    Verified,
    Verifier,
    make_fleet,
)

KEY = "tland/pad/pad-01/status"
NOW_S = float(int(time.time()))


class Clock:
    def __init__(self) -> None:
        self.t = time.time()  # not NOW_S: the fleet's certificates are issued when the test runs

    def __call__(self) -> float:
        return self.t


def status(seq: int = 1, state: PadState = PadState.READY) -> PadStatus:
    return PadStatus(pad_id="pad-01", seq=seq, stamp_s=NOW_S, state=state, ready=state is PadState.READY)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    d = tmp_path_factory.mktemp("fleet")
    return make_fleet(d, fleet="f1", pads=["pad-01", "pad-02"], vehicles=["uav-01"], registries=["reg-01"])


@pytest.fixture
def clock():
    return Clock()


def pad_signer(fleet, clock, id="pad-01") -> Signer:
    s = Signer.load(fleet[id])
    s._wall = clock
    return s


def verifier(fleet, clock) -> Verifier:
    return Verifier(TrustStore.load(fleet["trust"]), wall=clock)


def test_private_key_file_is_0600_and_round_trips(fleet):
    assert stat.S_IMODE(fleet["pad-01"].stat().st_mode) == 0o600
    k = DeviceKey.load(fleet["pad-01"])
    assert (k.role, k.id) == (Role.PAD, "pad-01")


def test_a_key_readable_by_others_is_refused(tmp_path):
    p = DeviceKey.generate("pad", "pad-09").save(tmp_path / "k.key")
    p.chmod(0o644)
    with pytest.raises(KeyFileError, match="chmod 600"):
        DeviceKey.load(p)


def test_missing_key_says_how_to_make_one(tmp_path, fleet):
    with pytest.raises(KeyFileError, match="tland keys new"):
        Credentials.load(None, fleet["trust"], role=Role.PAD)
    with pytest.raises(KeyFileError, match="tland keys"):
        Credentials.load(tmp_path / "nope.key", fleet["trust"], role=Role.PAD)


def test_credentials_check_role_and_id(fleet):
    with pytest.raises(KeyFileError, match="vehicle key"):
        Credentials.load(fleet["pad-01"], fleet["trust"], role=Role.VEHICLE)
    with pytest.raises(KeyFileError, match="pad-02"):
        Credentials.load(fleet["pad-01"], fleet["trust"], role=Role.PAD, id="pad-02")


def test_signed_status_verifies_as_a_verified_type(fleet, clock):
    raw = pad_signer(fleet, clock).sign_message(status(), KEY)
    v = verifier(fleet, clock).verify(raw, PadStatus, key_expr=KEY, role=Role.PAD, id="pad-01")
    assert isinstance(v, Verified) and v.message == status() and v.signer.id == "pad-01"


@pytest.mark.parametrize("case, cause", [
    ("unsigned", "unsigned"), ("other-pad", "wrong-signer"), ("other-key", "wrong-key"), ("kind", "wrong-kind"),
    ("stale", "stale"), ("future", "future"), ("foreign-root", "bad-signature"),
])
def test_refusals(fleet, clock, tmp_path, case, cause):
    s = pad_signer(fleet, clock, "pad-02" if case == "other-pad" else "pad-01")
    raw = s.sign_message(status(), KEY)
    model, key = PadStatus, KEY
    if case == "unsigned":
        raw = status().to_bytes()
    elif case == "other-key":
        key = "tland/pad/pad-01/info"
    elif case == "kind":
        model = PhaseHint
    elif case == "stale":
        clock.t += 31.0
    elif case == "future":
        clock.t -= 31.0
    elif case == "foreign-root":
        other = make_fleet(tmp_path, fleet="f1", pads=["pad-01"])
        raw = Signer.load(other["pad-01"]).sign_message(status(), KEY)
    with pytest.raises(TrustError) as ei:
        verifier(fleet, clock).verify(raw, model, key_expr=key, role=Role.PAD, id="pad-01")
    assert ei.value.cause == cause


def test_replay_and_duplicate_are_refused_reordering_is_not(fleet, clock):
    s, v = pad_signer(fleet, clock), verifier(fleet, clock)
    msgs = [s.sign_message(status(i), KEY) for i in range(1, 5)]
    v.verify(msgs[1], PadStatus, key_expr=KEY, role=Role.PAD)
    v.verify(msgs[0], PadStatus, key_expr=KEY, role=Role.PAD)  # reordered: fine
    with pytest.raises(TrustError, match="duplicate"):
        v.verify(msgs[1], PadStatus, key_expr=KEY, role=Role.PAD)
    for i in range(300):
        v.verify(s.sign_message(status(10 + i), KEY), PadStatus, key_expr=KEY, role=Role.PAD)
    with pytest.raises(TrustError, match="replay"):
        v.verify(msgs[3], PadStatus, key_expr=KEY, role=Role.PAD)


def test_a_restart_is_accepted_and_the_old_epoch_cannot_come_back(fleet, clock):
    v = verifier(fleet, clock)
    old = pad_signer(fleet, clock)
    for _ in range(1000):  # a high seq in the old epoch
        last_old = old.sign_message(status(), KEY)
    v.verify(last_old, PadStatus, key_expr=KEY, role=Role.PAD)
    clock.t += 1.0
    new = pad_signer(fleet, clock)  # restart: new epoch, seq from 1
    v.verify(new.sign_message(status(1, PadState.OFF), KEY), PadStatus, key_expr=KEY, role=Role.PAD)
    with pytest.raises(TrustError) as ei:
        v.verify(old.sign_message(status(), KEY), PadStatus, key_expr=KEY, role=Role.PAD)  # a message captured before
    assert ei.value.cause == "old-epoch"


def test_revoked_key_is_refused(fleet, clock, tmp_path):
    ts = TrustStore.load(fleet["trust"])
    revoked = TrustStore(ts.fleet, ts.root_public_key, revoked=frozenset({DeviceKey.load(fleet["pad-01"]).identity.fingerprint}))
    path = revoked.save(tmp_path / "trust.toml")
    raw = pad_signer(fleet, clock).sign_message(status(), KEY)
    with pytest.raises(TrustError, match="revoked"):
        Verifier(TrustStore.load(path), wall=clock).verify(raw, PadStatus, key_expr=KEY, role=Role.PAD)


def test_pinned_key_without_certificate(tmp_path, clock):
    k = DeviceKey.generate("vehicle", "uav-07")
    ts = TrustStore("f2", pinned=(k.identity,))
    ts = TrustStore.load(ts.save(tmp_path / "t.toml"))
    s = Signer(k, wall=clock)
    hint = PhaseHint(pad_id="pad-01", session_id="s1", vehicle_id="uav-07", phase=VehiclePhase.APPROACH, stamp_s=NOW_S)
    v = Verifier(ts, wall=clock).verify(s.sign_message(hint, "k"), PhaseHint, key_expr="k", role=Role.VEHICLE, id="uav-07")
    assert v.signer == k.identity


def test_certificate_for_another_role_is_refused(fleet, clock):
    root = DeviceKey.load(fleet["root"])
    k = DeviceKey.generate("vehicle", "pad-01")  # a vehicle key certified as a vehicle cannot sign as a pad
    s = Signer(k, Certificate.issue(root, "f1", k.identity), wall=clock)
    raw = s.sign_message(status(), KEY)
    with pytest.raises(TrustError, match="wrong-signer"):
        verifier(fleet, clock).verify(raw, PadStatus, key_expr=KEY, role=Role.PAD)


def test_refusals_are_logged_once_per_cause_per_minute(caplog):
    t = [0.0]
    r = Refusals("test", monotonic=lambda: t[0])
    with caplog.at_level(logging.WARNING, logger="tland.trust"):
        logged = [r.add("bad-signature") for _ in range(1000)] + [r.add("stale")]
        t[0] = 61.0
        logged.append(r.add("bad-signature"))
    assert sum(logged) == 3 and r.counts == {"bad-signature": 1001, "stale": 1}
    assert "refused 1000" in caplog.text


@settings(max_examples=200, deadline=None)
@given(pos=st.integers(min_value=0), bit=st.integers(min_value=0, max_value=7))
def test_any_flipped_bit_is_refused(pos, bit):
    raw = bytearray(_RAW)
    raw[pos % len(raw)] ^= 1 << bit
    with pytest.raises(TrustError):
        Verifier(_TRUST, wall=lambda: NOW_S).verify(bytes(raw), PadStatus, key_expr=KEY, role=Role.PAD, id="pad-01")


@settings(max_examples=100, deadline=None)
@given(junk=st.binary(max_size=400))
def test_garbage_never_verifies_nor_crashes(junk):
    with pytest.raises(TrustError):
        Verifier(_TRUST, wall=lambda: NOW_S).verify(b"tland.sig1\n" + junk, PadStatus, key_expr=KEY, role=Role.PAD)


_ROOT = DeviceKey.generate("root", "f3")
_PAD = DeviceKey.generate("pad", "pad-01")
_TRUST = TrustStore("f3", _ROOT.public_key)
_RAW = Signer(_PAD, Certificate.issue(_ROOT, "f3", _PAD.identity, now_s=NOW_S), wall=lambda: NOW_S).sign_message(status(), KEY)
