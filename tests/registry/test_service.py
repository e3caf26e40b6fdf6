"""The registry against simulated pads over real Zenoh sessions on loopback (one process)."""

from __future__ import annotations

import json
import time

import pytest

from protocol import keys
from protocol.messages import ErrorReply, PadState, RegistryAnswer, RegistryPadHistory
from registry.geo import great_circle_m
from registry.service import RegistryConfig
from registry.errors import RegistryConfigError

from .conftest import HOME, wait_until

OFFLINE_BOUND_S = 2.0


def parse(model, raw: bytes):
    """The registry signs everything it sends: the message inside its envelope (the signature is
    checked in tests/security and test_answers_are_signed_and_carry_the_pads_own_records)."""
    from protocol.messages import parse as parse_plain
    from protocol.trust import Role, open_envelope
    env = open_envelope(raw)
    assert env.role is Role.REGISTRY
    return parse_plain(model, env.payload)



def _get(session, selector: str):
    """(ok_payloads, err_payloads) of one Zenoh query."""
    ok, err = [], []
    for r in session.get(selector, timeout=3.0):
        (ok if r.ok is not None else err).append((r.ok or r.err).payload.to_bytes())
    return ok, err


def test_discovers_pads_with_their_geometry(endpoint, registry_factory, fleet_factory):
    reg = registry_factory(endpoint)
    fleet = fleet_factory(endpoint, count=5)
    wait_until(lambda: reg.snapshot_stats().pads == 5, what="5 pads with info")
    for pad_id in fleet.pad_ids:
        rec = reg.record(pad_id)
        assert rec is not None and rec.online
        assert rec.info == fleet.info(pad_id)  # site, markers, everything
    wait_until(lambda: all(reg.is_ready(p) for p in fleet.pad_ids), what="statuses")


def test_pads_already_alive_are_found_on_start(endpoint, registry_factory, fleet_factory, tmp_path, fleet):
    # The fleet listens, the registry starts later and connects: liveliness history replays tokens.
    from registry.service import Registry
    from registry.store import SqliteStore
    from registry.zenoh_config import ZenohSettings
    from registry.simpad import SimPadFleet, fleet_infos

    keys_ = fleet
    fleet = SimPadFleet(fleet_infos(3, seed=4), settings=ZenohSettings(listen=(endpoint,)), signer_for=keys_.signer).start()
    try:
        time.sleep(0.2)
        with SqliteStore(tmp_path / "late.db") as store, Registry(RegistryConfig(zenoh=ZenohSettings(connect=(endpoint,))), store,
                                                                  credentials=keys_.credentials("registry", "registry")) as reg:
            wait_until(lambda: reg.snapshot_stats().online == 3 and reg.snapshot_stats().pads == 3, what="history replay")
    finally:
        fleet.close()


def test_killed_pad_goes_offline_within_two_seconds(endpoint, registry_factory, fleet_factory):
    reg = registry_factory(endpoint)
    fleet = fleet_factory(endpoint, count=3)
    wait_until(lambda: reg.snapshot_stats().online == 3 and reg.snapshot_stats().pads == 3, what="discovery")
    victim = fleet.pad_ids[1]
    fleet.kill(victim)
    took = wait_until(lambda: not reg.record(victim).online, timeout_s=OFFLINE_BOUND_S, what="offline")
    assert took < OFFLINE_BOUND_S
    assert not reg.is_ready(victim)
    assert all(reg.record(p).online for p in fleet.pad_ids if p != victim)
    hist = reg.pad_history(victim)
    assert hist.history[-1].online is False and hist.history[-1].ready is False
    # and back
    fleet.revive(victim)
    wait_until(lambda: reg.record(victim).online and reg.is_ready(victim), what="revival")


def test_nearest_ready_over_zenoh_is_ordered_and_excludes_not_ready(endpoint, registry_factory, fleet_factory, client_factory):
    reg = registry_factory(endpoint)
    fleet = fleet_factory(endpoint, count=8, seed=2)
    wait_until(lambda: reg.snapshot_stats().ready == 8, what="8 ready pads")
    not_ready = fleet.pad_ids[3]
    fleet.set_state(not_ready, PadState.WARMING)
    wait_until(lambda: not reg.is_ready(not_ready), what="warming seen")
    client = client_factory(endpoint)
    ok, err = _get(client, f"{keys.REGISTRY_PADS}?near={HOME[0]},{HOME[1]};ready=true;limit=100")
    assert not err and len(ok) == 1
    ans = parse(RegistryAnswer, ok[0])
    got = [r.pad_id for r in ans.pads]
    want = sorted((p for p in fleet.pad_ids if p != not_ready),
                  key=lambda p: great_circle_m(*HOME, fleet.info(p).site.lat_deg, fleet.info(p).site.lon_deg))
    assert got == want
    assert ans.query.ready_only and ans.query.near_lat_deg == HOME[0]
    # Without ready=true the warming pad is listed, with its state.
    ok, _ = _get(client, f"{keys.REGISTRY_PADS}?near={HOME[0]},{HOME[1]}")
    everything = {r.pad_id: r for r in parse(RegistryAnswer, ok[0]).pads}
    assert everything[not_ready].last_status.state is PadState.WARMING
    # limit and radius
    ok, _ = _get(client, f"{keys.REGISTRY_PADS}?near={HOME[0]},{HOME[1]};ready=true;limit=2")
    assert [r.pad_id for r in parse(RegistryAnswer, ok[0]).pads] == want[:2]
    radius = great_circle_m(*HOME, fleet.info(want[2]).site.lat_deg, fleet.info(want[2]).site.lon_deg) + 1.0
    ok, _ = _get(client, f"{keys.REGISTRY_PADS}?near={HOME[0]},{HOME[1]};ready=true;radius_m={radius}")
    assert [r.pad_id for r in parse(RegistryAnswer, ok[0]).pads] == want[:3]


@pytest.mark.parametrize("params, field", [
    ("near=91,0", "near_lat_deg"),
    ("near=48.1", "near"),
    ("near=a,b", "near_lat_deg"),
    ("radius_m=100", "<root>"),
    ("near=48,11;radius_m=-5", "radius_m"),
    ("ready=maybe", "ready"),
    ("limit=0", "limit"),
    ("limit=many", "limit"),
    ("colour=red", "colour"),
])
def test_bad_parameters_get_reply_err_with_the_field(params, field, endpoint, registry_factory, client_factory):
    registry_factory(endpoint)
    client = client_factory(endpoint)
    ok, err = _get(client, f"{keys.REGISTRY_PADS}?{params}")
    assert ok == [] and len(err) == 1
    reply = parse(ErrorReply, err[0])
    assert reply.error == "bad registry query"
    assert any(d.startswith(field) for d in reply.details), reply.details


def test_one_pad_record_and_history_over_zenoh(endpoint, registry_factory, fleet_factory, client_factory):
    reg = registry_factory(endpoint)
    fleet = fleet_factory(endpoint, count=2)
    pad = fleet.pad_ids[0]
    wait_until(lambda: reg.is_ready(pad), what="ready")
    fleet.set_state(pad, PadState.FAULT)
    wait_until(lambda: reg.record(pad).last_status.state is PadState.FAULT, what="fault seen")
    client = client_factory(endpoint)
    ok, err = _get(client, keys.registry_pad(pad))
    assert not err
    hist = parse(RegistryPadHistory, ok[0])
    assert hist.record.pad_id == pad and hist.record.info == fleet.info(pad)
    states = [s.state for s in hist.history]
    assert states[-1] is PadState.FAULT and PadState.READY in states
    ok, _ = _get(client, keys.registry_pad(pad) + "?limit=1")
    assert len(parse(RegistryPadHistory, ok[0]).history) == 1
    ok, err = _get(client, keys.registry_pad("no-such-pad"))
    assert ok == [] and "unknown pad" in parse(ErrorReply, err[0]).error
    ok, err = _get(client, keys.registry_pad(pad) + "?since=yesterday")
    assert ok == [] and parse(ErrorReply, err[0]).details[0].startswith("since")


def test_malformed_and_mismatched_status_is_ignored_not_fatal(endpoint, registry_factory, fleet_factory, client_factory):
    reg = registry_factory(endpoint)
    fleet = fleet_factory(endpoint, count=1)
    pad = fleet.pad_ids[0]
    wait_until(lambda: reg.is_ready(pad), what="ready")
    client = client_factory(endpoint)
    seq_before = reg.record(pad).last_status.seq
    client.put(keys.pad_status(pad), b"{not json")
    other = json.loads(reg.record(pad).last_status.to_json())
    other.update(pad_id="someone-else", state="FAULT", ready=False, seq=10_000, faults=["x"])
    client.put(keys.pad_status(pad), json.dumps(other).encode())
    wait_until(lambda: reg.snapshot_stats().status_rejected >= 2, what="rejections counted")
    assert reg.record(pad).last_status.state is PadState.READY
    wait_until(lambda: reg.record(pad).last_status.seq > seq_before, what="real statuses still flowing")


def test_registry_restart_keeps_records_and_history(endpoint, tmp_path, fleet_factory, fleet):
    from registry.service import Registry
    from registry.store import SqliteStore
    from registry.zenoh_config import ZenohSettings

    settings = ZenohSettings(listen=(endpoint,))
    store = SqliteStore(tmp_path / "keep.db")
    creds = fleet.credentials("registry", "registry")
    reg = Registry(RegistryConfig(zenoh=settings), store, credentials=creds).start()
    fleet = fleet_factory(endpoint, count=3)
    wait_until(lambda: reg.snapshot_stats().ready == 3, what="ready")
    fleet.set_state(fleet.pad_ids[0], PadState.DEGRADED)
    wait_until(lambda: reg.record(fleet.pad_ids[0]).last_status.state is PadState.DEGRADED, what="degraded")
    before = {p: reg.record(p) for p in fleet.pad_ids}
    hist_before = reg.pad_history(fleet.pad_ids[0]).history
    reg.close()
    store.close()
    fleet.close()  # the pads go away while the registry is down

    store = SqliteStore(tmp_path / "keep.db")
    reg = Registry(RegistryConfig(zenoh=settings), store, credentials=creds).start()
    try:
        for p, rec in before.items():
            again = reg.record(p)
            assert again is not None and again.info == rec.info
            assert again.first_seen_s == rec.first_seen_s
            assert not again.online  # nobody has told us they are alive
        assert reg.record(fleet.pad_ids[0]).last_status.state is PadState.DEGRADED
        hist_after = reg.pad_history(fleet.pad_ids[0]).history
        assert hist_after[: len(hist_before)] == hist_before
    finally:
        reg.close()
        store.close()


def test_config_validation_names_the_field():
    with pytest.raises(RegistryConfigError, match="max_status_age_s"):
        RegistryConfig(max_status_age_s=0)
    with pytest.raises(RegistryConfigError, match="dashboard_url_template"):
        RegistryConfig(dashboard_url_template="ftp://x/{pad_id}")


def test_wildcard_queries_get_one_answer_per_pad_and_the_list(endpoint, registry_factory, fleet_factory, client_factory):
    reg = registry_factory(endpoint)
    fleet = fleet_factory(endpoint, count=3)
    wait_until(lambda: reg.snapshot_stats().pads == 3, what="3 pads")
    client = client_factory(endpoint)
    ok, err = _get(client, "tland/registry/pad/*?limit=1")
    assert not err
    assert sorted(parse(RegistryPadHistory, b).record.pad_id for b in ok) == sorted(fleet.pad_ids)
    ok, err = _get(client, f"{keys.REGISTRY_ALL}?limit=5")
    assert not err and len(ok) == 4  # the pads list + three pad records
    assert sum(1 for b in ok if b"\"query\"" in b) == 1


def test_old_history_is_pruned_on_start(endpoint, registry_factory, tmp_path):
    from protocol.messages import StatusSample, default_pad_info
    from registry.store import SqliteStore

    with SqliteStore(tmp_path / "prune.db") as st:
        st.upsert_info(default_pad_info("old"), 1.0)
        st.append_history("old", StatusSample(stamp_s=time.time() - 3 * 86400, state=PadState.READY, ready=True))
        st.append_history("old", StatusSample(stamp_s=time.time() - 60, state=PadState.OFF, ready=False))
    reg = registry_factory(endpoint, db_name="prune.db", history_keep_s=86400.0)
    wait_until(lambda: len(reg.pad_history("old").history) == 1, what="pruned")
    assert reg.pad_history("old").history[0].state is PadState.OFF


def test_answers_are_signed_and_carry_the_pads_own_records(endpoint, registry_factory, fleet_factory, client_factory, fleet):
    import base64

    from protocol.messages import PadInfo, PadStatus
    from protocol.trust import Role, TrustStore, Verifier
    reg = registry_factory(endpoint)
    pads = fleet_factory(endpoint, count=2)
    wait_until(lambda: reg.snapshot_stats().ready == 2, what="2 ready pads")
    ok, _ = _get(client_factory(endpoint), f"{keys.REGISTRY_PADS}?near={HOME[0]},{HOME[1]}")
    v = Verifier(TrustStore.load(fleet.trust))
    ans = v.verify(ok[0], RegistryAnswer, key_expr=keys.REGISTRY_PADS, role=Role.REGISTRY, id="registry")
    for rec in ans.message.pads:
        info = v.verify(base64.b64decode(rec.info_signed), PadInfo, key_expr=keys.pad_info(rec.pad_id), role=Role.PAD,
                        id=rec.pad_id, fresh=False)
        st = v.verify(base64.b64decode(rec.status_signed), PadStatus, key_expr=keys.pad_status(rec.pad_id),
                      role=Role.PAD, id=rec.pad_id, fresh=False)
        assert info.message == pads.info(rec.pad_id) and st.message.ready
