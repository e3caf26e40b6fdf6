"""What the integrator reads when the pad's info does not come: a mistyped id, a wrong endpoint, no endpoint."""

from __future__ import annotations

import socket

import pytest

from onboard.pad import PadClient, PadLinkError, open_session
from sim.testing.pad import start_sim_pad

QUERY_TIMEOUT_S = 1.0


@pytest.fixture(scope="module")
def pad(tmp_path_factory):
    with start_sim_pad(tmp_path_factory.mktemp("pad-err"), pad_id="pad-01", time_scale=60.0) as p:
        yield p


def _closed_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unknown_pad_id_names_the_endpoint_and_the_pads_that_answered(pad):
    s = open_session(connect=[pad.zenoh_endpoint], listen=["tcp/127.0.0.1:0"])
    try:
        PadClient(s, pad_id="pad-01", vehicle_id="uav-01", credentials=pad.vehicle("uav-01")).fetch_info()  # it is there
        with pytest.raises(PadLinkError) as err:
            PadClient(s, pad_id="pad-02", vehicle_id="uav-01", credentials=pad.vehicle("uav-01"),
                      query_timeout_s=QUERY_TIMEOUT_S).fetch_info()
    finally:
        s.close()
    assert str(err.value) == (f"pad 'pad-02' did not answer on {pad.zenoh_endpoint} within {QUERY_TIMEOUT_S:g} s; "
                              f"pads seen: pad-01")


def _creds(tmp_path):
    from sim.testing.fleet import Fleet
    return Fleet(tmp_path / "fleet").vehicle("uav-01")


def test_unreachable_endpoint_says_no_pad_answered_at_all(tmp_path):
    s = open_session(connect=[f"tcp/127.0.0.1:{_closed_tcp_port()}"], listen=["tcp/127.0.0.1:0"])
    try:
        with pytest.raises(PadLinkError) as err:
            PadClient(s, pad_id="pad-01", vehicle_id="uav-01", credentials=_creds(tmp_path), query_timeout_s=QUERY_TIMEOUT_S).fetch_info()
    finally:
        s.close()
    msg = str(err.value)
    assert msg.startswith("pad 'pad-01' did not answer: no pad answered at all")
    assert "(is --zenoh-connect right?" in msg and "pads seen" not in msg
