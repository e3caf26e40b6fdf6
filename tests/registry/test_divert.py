"""onboard.pad.divert.nearest_ready_pads against a registry and simulated pads."""

from __future__ import annotations

import math

import pytest

from onboard.pad.divert import RegistryRefused, RegistryUnavailable, nearest_ready_pads
from protocol.messages import PadState
from registry.geo import great_circle_m
from registry.zenoh_config import ZenohSettings
from sim.testing.registry import free_endpoint

from .conftest import HOME, wait_until

RADIUS_M = 50_000.0


@pytest.fixture
def world(endpoint, registry_factory, fleet_factory, client_factory):
    reg = registry_factory(endpoint)
    fleet = fleet_factory(endpoint, count=6, seed=5)
    wait_until(lambda: reg.snapshot_stats().ready == 6, what="6 ready pads")
    by_distance = sorted(fleet.pad_ids, key=lambda p: great_circle_m(*HOME, fleet.info(p).site.lat_deg,
                                                                      fleet.info(p).site.lon_deg))
    return reg, fleet, client_factory(endpoint), by_distance


@pytest.fixture
def trust(fleet):
    """The vehicle's trust store: the registry's answer and every pad in it must verify against it."""
    from protocol.trust import TrustStore
    return TrustStore.load(fleet.trust)


def test_returns_ready_pads_nearest_first(world, trust):
    reg, fleet, session, order = world
    fleet.set_state(order[0], PadState.DEGRADED)
    wait_until(lambda: not reg.is_ready(order[0]), what="degraded seen")
    got = nearest_ready_pads(session, HOME[0], HOME[1], RADIUS_M, limit=3, trust=trust)
    assert [r.pad_id for r in got] == order[1:4]
    assert all(r.distance_m is not None and r.distance_m <= RADIUS_M for r in got)
    assert got[0].distance_m <= got[1].distance_m <= got[2].distance_m


def test_leaves_out_pads_reserved_by_another_vehicle_but_keeps_ours(world, trust):
    reg, fleet, session, order = world
    fleet.reserve(order[0], "other-vehicle")
    fleet.reserve(order[1], "us")
    wait_until(lambda: reg.record(order[1]).last_status.session is not None, what="reservations seen")
    wait_until(lambda: reg.record(order[0]).last_status.session is not None, what="reservations seen")
    got = [r.pad_id for r in nearest_ready_pads(session, HOME[0], HOME[1], RADIUS_M, limit=10, vehicle_id="us", trust=trust)]
    assert order[0] not in got and got[0] == order[1]
    got = [r.pad_id for r in nearest_ready_pads(session, HOME[0], HOME[1], RADIUS_M, limit=10, include_reserved=True, trust=trust)]
    assert got == order


def test_exclude_drops_named_pads_and_radius_bounds(world, trust):
    _, fleet, session, order = world
    got = nearest_ready_pads(session, HOME[0], HOME[1], RADIUS_M, limit=2, exclude=[order[0]], trust=trust)
    assert [r.pad_id for r in got] == order[1:3]
    d1 = great_circle_m(*HOME, fleet.info(order[1]).site.lat_deg, fleet.info(order[1]).site.lon_deg)
    got = nearest_ready_pads(session, HOME[0], HOME[1], d1 + 1.0, trust=trust)
    assert [r.pad_id for r in got] == order[:2]


def test_works_from_a_config_with_a_short_lived_session(world, endpoint, trust):
    _, _, _, order = world
    cfg = ZenohSettings(connect=(endpoint,)).to_config()
    got = nearest_ready_pads(cfg, HOME[0], HOME[1], RADIUS_M, limit=1, trust=trust)
    assert [r.pad_id for r in got] == order[:1]


def test_no_registry_is_registry_unavailable(client_factory, trust):
    lonely = free_endpoint()
    from registry.zenoh_config import open_session

    s = open_session(ZenohSettings(listen=(lonely,)))
    try:
        with pytest.raises(RegistryUnavailable, match="no registry answered"):
            nearest_ready_pads(s, HOME[0], HOME[1], RADIUS_M, timeout_s=0.3, trust=trust)
    finally:
        s.close()


def test_registry_refusal_carries_its_error_reply(world, trust):
    _, _, session, _ = world
    with pytest.raises(RegistryRefused) as ei:
        nearest_ready_pads(session, 95.0, HOME[1], RADIUS_M, trust=trust)
    assert ei.value.reply is not None and any("near_lat_deg" in d for d in ei.value.reply.details)


@pytest.mark.parametrize("kw", [dict(radius_m=0.0), dict(radius_m=-1.0), dict(limit=0), dict(lat_deg=math.nan)])
def test_bad_arguments_are_value_errors(kw, world, trust):
    _, _, session, _ = world
    args = dict(lat_deg=HOME[0], lon_deg=HOME[1], radius_m=RADIUS_M, limit=5) | kw
    with pytest.raises(ValueError):
        nearest_ready_pads(session, **args, trust=trust)


def test_choose_divert_pad_skips_our_own_pad_and_explains(world, trust):
    from onboard.pad.divert import DivertConfig, choose_divert_pad

    _, fleet, session, order = world
    choice = choose_divert_pad(session, HOME[0], HOME[1], current_pad_id=order[0], vehicle_id="us",
                               config=DivertConfig(radius_m=RADIUS_M, limit=3), trust=trust)
    assert choice.pad is not None and choice.pad.pad_id == order[1]
    assert [p.pad_id for p in choice.alternatives] == order[2:4]
    assert order[1] in choice.reason
    tiny = choose_divert_pad(session, 0.0, 0.0, current_pad_id=None, vehicle_id="us",
                             config=DivertConfig(radius_m=10.0), trust=trust)
    assert tiny.pad is None and "no ready pad within 10 m" in tiny.reason


def test_choose_divert_pad_without_registry_is_none_not_an_exception(trust):
    from onboard.pad.divert import DivertConfig, choose_divert_pad
    from registry.zenoh_config import open_session

    s = open_session(ZenohSettings(listen=(free_endpoint(),)))
    try:
        choice = choose_divert_pad(s, HOME[0], HOME[1], current_pad_id="p", vehicle_id="v",
                                   config=DivertConfig(timeout_s=0.3), trust=trust)
    finally:
        s.close()
    assert choice.pad is None and "no registry answered" in choice.reason


def test_without_a_trust_store_there_is_no_divert_target(world):
    from onboard.pad.divert import choose_divert_pad
    _, _, session, _ = world
    choice = choose_divert_pad(session, HOME[0], HOME[1], current_pad_id=None, vehicle_id="us")
    assert choice.pad is None and "no trust store" in choice.reason


def test_divert_config_validation_names_the_field():
    from onboard.pad.divert import DivertConfig

    with pytest.raises(ValueError, match="divert.radius_m"):
        DivertConfig(radius_m=0)
    with pytest.raises(ValueError, match="failsafe.divert.limit"):
        DivertConfig(limit=0, where="failsafe.divert")
