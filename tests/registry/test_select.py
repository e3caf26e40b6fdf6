"""Selection and ordering of pads for a query (pure: no Zenoh)."""

from __future__ import annotations

import pytest

from protocol.messages import PadState, PadStatus, RegistryPadRecord, RegistryQuery, default_pad_info
from registry.geo import great_circle_m, offset_deg
from registry.select import Candidate, is_ready, select_pads

HOME = (48.0803, 11.6380)
MAX_AGE_S = 5.0


def _rec(pad_id: str, north_m: float, east_m: float, state: PadState | None = PadState.READY, online: bool = True) -> RegistryPadRecord:
    lat, lon = offset_deg(*HOME, north_m, east_m)
    status = None
    if state is not None:
        ready = state is PadState.READY
        status = PadStatus(pad_id=pad_id, seq=1, stamp_s=1.0, state=state, ready=ready,
                           reasons=[] if ready else ["warming up"])
    return RegistryPadRecord(pad_id=pad_id, info=default_pad_info(pad_id, lat_deg=lat, lon_deg=lon),
                             last_status=status, online=online, first_seen_s=1.0, last_seen_s=2.0)


@pytest.fixture
def fleet() -> list[Candidate]:
    return [
        Candidate(_rec("far", 9000, 0), 0.5),
        Candidate(_rec("near", 100, 100), 0.5),
        Candidate(_rec("mid", 0, -3000), 0.5),
        Candidate(_rec("warming", 50, 0, PadState.WARMING), 0.5),
        Candidate(_rec("offline", 20, 0, online=False), 0.5),
        Candidate(_rec("stale", 30, 0), MAX_AGE_S + 1.0),
        Candidate(_rec("nostatus", 40, 0, state=None), None),
    ]


def _q(**params: str) -> RegistryQuery:
    return RegistryQuery.from_params(params)


def test_nearest_ready_comes_in_distance_order_with_distances(fleet):
    got = select_pads(fleet, _q(near=f"{HOME[0]},{HOME[1]}", ready="true"), max_status_age_s=MAX_AGE_S)
    assert [r.pad_id for r in got] == ["near", "mid", "far"]
    for r in got:
        want = great_circle_m(*HOME, r.info.site.lat_deg, r.info.site.lon_deg)
        assert r.distance_m == pytest.approx(want)
    assert got[0].distance_m < got[1].distance_m < got[2].distance_m


def test_ready_filter_drops_not_ready_offline_stale_and_silent_pads(fleet):
    got = {r.pad_id for r in select_pads(fleet, _q(ready="true"), max_status_age_s=MAX_AGE_S)}
    assert got == {"far", "near", "mid"}


def test_without_ready_every_pad_is_listed_by_distance(fleet):
    got = select_pads(fleet, _q(near=f"{HOME[0]},{HOME[1]}"), max_status_age_s=MAX_AGE_S)
    assert [r.pad_id for r in got] == ["offline", "stale", "nostatus", "warming", "near", "mid", "far"]


def test_radius_excludes_pads_beyond_it(fleet):
    got = select_pads(fleet, _q(near=f"{HOME[0]},{HOME[1]}", radius_m="5000", ready="1"), max_status_age_s=MAX_AGE_S)
    assert [r.pad_id for r in got] == ["near", "mid"]


def test_online_filter_and_limit(fleet):
    got = select_pads(fleet, _q(near=f"{HOME[0]},{HOME[1]}", online="true", limit="2"), max_status_age_s=MAX_AGE_S)
    assert [r.pad_id for r in got] == ["stale", "nostatus"]


def test_without_near_pads_come_by_id_and_have_no_distance(fleet):
    got = select_pads(fleet, _q(), max_status_age_s=MAX_AGE_S)
    assert [r.pad_id for r in got] == sorted(c.record.pad_id for c in fleet)
    assert all(r.distance_m is None for r in got)


def test_is_ready_needs_a_fresh_ready_status_from_an_online_pad():
    assert is_ready(Candidate(_rec("a", 0, 0), 1.0), MAX_AGE_S)
    assert not is_ready(Candidate(_rec("a", 0, 0), MAX_AGE_S + 0.01), MAX_AGE_S)
    assert not is_ready(Candidate(_rec("a", 0, 0, online=False), 1.0), MAX_AGE_S)
    assert not is_ready(Candidate(_rec("a", 0, 0, PadState.DEGRADED), 1.0), MAX_AGE_S)
    assert not is_ready(Candidate(_rec("a", 0, 0, None), None), MAX_AGE_S)


def test_ties_in_distance_break_by_pad_id():
    same = [Candidate(_rec(i, 100, 0), 0.1) for i in ("c", "a", "b")]
    got = select_pads(same, _q(near=f"{HOME[0]},{HOME[1]}"))
    assert [r.pad_id for r in got] == ["a", "b", "c"]
