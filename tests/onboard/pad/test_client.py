"""PadClient against a real ``tland pad --sim`` over Zenoh on loopback."""

from __future__ import annotations

import time

import pytest

from onboard.pad import PadClient, PadInfoError, SessionError, check_geometry, open_session
from protocol.messages import Intent, Marker, MarkerKind, PadState, VehiclePhase, default_pad_info
from protocol.trust import Credentials
from sim.testing.pad import start_sim_pad


@pytest.fixture(scope="module")
def pad(tmp_path_factory):
    with start_sim_pad(tmp_path_factory.mktemp("padc"), pad_id="pad-c", time_scale=60.0) as p:
        yield p


@pytest.fixture
def session(pad):
    s = open_session(connect=[pad.zenoh_endpoint], listen=["tcp/127.0.0.1:0"])
    yield s
    s.close()


def wait_for(pred, timeout_s=20.0):
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        if pred():
            return True
        time.sleep(0.05)
    return False


def test_geometry_check_needs_an_aruco_plate_and_three_blobs():
    check_geometry(default_pad_info())
    blobs_only = default_pad_info().model_copy(update={"markers": [
        Marker(marker_id=1, kind=MarkerKind.BLOB, x_m=0.3, y_m=0.3, size_m=0.04),
        Marker(marker_id=2, kind=MarkerKind.BLOB, x_m=-0.3, y_m=0.3, size_m=0.04)]})
    with pytest.raises(PadInfoError, match="no ArUco.*2 blob"):
        check_geometry(blobs_only)


def test_info_status_gate_and_phase_hints(pad, session):
    c = PadClient(session, pad_id=pad.pad_id, vehicle_id="uav-c1", credentials=pad.vehicle("uav-c1"))
    info = c.fetch_info()
    assert info.pad_id == pad.pad_id and len(info.blob_markers()) == 3
    c.start()
    assert not c.approach_allowed().ok and "no session" in c.approach_allowed().reason
    grant = c.reserve(Intent.LANDING)
    try:
        assert grant.expires_s > time.time() and grant.lease_s > 0
        assert wait_for(lambda: c.ready_fresh().ok, 60.0), c.ready_fresh().reason
        assert c.approach_allowed().ok
        c.send_phase(VehiclePhase.APPROACH, height_m=7.5)
        assert wait_for(lambda: (st := c.status()[0]) is not None and st.session is not None
                        and st.session.phase is VehiclePhase.APPROACH, 5.0)
        assert c.status()[0].session.vehicle_id == "uav-c1"
    finally:
        c.release()
    assert not c.session_ok().ok
    c.close()


def test_stale_status_closes_the_gate(pad, session):
    c = PadClient(session, pad_id=pad.pad_id, vehicle_id="uav-c2", credentials=pad.vehicle("uav-c2"), status_max_age_s=0.0)
    c.start()
    assert wait_for(lambda: c.status()[0] is not None, 5.0)
    gate = c.ready_fresh()
    assert not gate.ok and ("old" in gate.reason or c.status()[0].state is not PadState.READY)
    c.close()


def test_lease_is_renewed_at_half_life_and_release_frees_the_pad(tmp_path):
    with start_sim_pad(tmp_path, pad_id="pad-lease", time_scale=60.0, extra_args=["--lease-s", "2"]) as pad:
        s = open_session(connect=[pad.zenoh_endpoint], listen=["tcp/127.0.0.1:0"])
        try:
            c = PadClient(s, pad_id=pad.pad_id, vehicle_id="uav-c3", credentials=pad.vehicle("uav-c3"))
            g1 = c.reserve(Intent.TAKEOFF)
            assert g1.lease_s == pytest.approx(2.0)
            c.tick()
            assert c.grant.expires_s == g1.expires_s  # not yet half-way: no renewal
            t_end = time.monotonic() + 3.0  # longer than the lease: alive only through renewals
            while time.monotonic() < t_end:
                c.tick()
                time.sleep(0.2)
            assert c.session_ok().ok and c.grant.expires_s > g1.expires_s + 2.0
            other = PadClient(s, pad_id=pad.pad_id, vehicle_id="uav-c4", credentials=pad.vehicle("uav-c4"))
            with pytest.raises(SessionError, match="uav-c3"):
                other.reserve(Intent.LANDING)
            c.release()
            other.reserve(Intent.LANDING)
            time.sleep(2.3)  # no renewals: the lease runs out and the gate closes
            assert not other.session_ok().ok and "expired" in other.session_ok().reason
        finally:
            s.close()


def test_a_key_from_another_fleet_is_refused_with_the_pads_reason(pad, session, tmp_path):
    from sim.testing.fleet import Fleet
    other = Fleet(tmp_path / "other-fleet", "other")
    mixed = Credentials(other.vehicle("uav-c5").signer, pad.vehicle("uav-c5").trust)  # our trust, a foreign key
    c = PadClient(session, pad_id=pad.pad_id, vehicle_id="uav-c5", credentials=mixed)
    with pytest.raises(SessionError) as ei:
        c.reserve(Intent.LANDING)
    assert "bad-signature" in ei.value.reason.lower()


def test_a_shared_fleet_key_is_not_accepted_any_more(session):
    with pytest.raises(TypeError, match="credentials"):
        PadClient(session, pad_id="pad-c", vehicle_id="uav-c6", fleet_key=b"tland-dev-fleet-key-NOT-FOR-FIELD-USE")
