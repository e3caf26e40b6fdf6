"""200 simulated pads (token + info + status at 1 Hz): the registry finds them all and keeps up.
The figures (latency p50/p99, throughput) come from `tland bench registry`, not from here."""

from __future__ import annotations

import time

from protocol import keys
from protocol.messages import RegistryAnswer

from .conftest import HOME, wait_until

PADS = 200
PERIOD_S = 1.0


def parse(model, raw: bytes):
    """The registry signs everything it sends: the message inside its envelope (the signature is
    checked in tests/security and test_answers_are_signed_and_carry_the_pads_own_records)."""
    from protocol.messages import parse as parse_plain
    from protocol.trust import Role, open_envelope
    env = open_envelope(raw)
    assert env.role is Role.REGISTRY
    return parse_plain(model, env.payload)



def test_registry_keeps_up_with_200_pads(endpoint, registry_factory, fleet_factory, client_factory):
    reg = registry_factory(endpoint)
    fleet = fleet_factory(endpoint, count=PADS, period_s=PERIOD_S, seed=11)
    wait_until(lambda: reg.snapshot_stats().pads == PADS and reg.snapshot_stats().online == PADS,
               timeout_s=30, what=f"{PADS} pads discovered")
    seq0 = {p: reg.record(p).last_status.seq for p in fleet.pad_ids if reg.record(p).last_status}
    time.sleep(3 * PERIOD_S)
    # Every pad's status moved on by about three periods: nothing is queued up or dropped.
    behind = [p for p in fleet.pad_ids if reg.record(p).last_status.seq < seq0.get(p, 0) + 2]
    assert behind == []
    stats = reg.snapshot_stats()
    assert stats.ready == PADS and stats.status_rejected == 0
    # Queries still answer with everything, in distance order.
    client = client_factory(endpoint)
    replies = list(client.get(f"{keys.REGISTRY_PADS}?near={HOME[0]},{HOME[1]};limit=1000", timeout=5.0))
    ans = parse(RegistryAnswer, replies[0].ok.payload.to_bytes())
    assert len(ans.pads) == PADS
    d = [r.distance_m for r in ans.pads]
    assert d == sorted(d)
    # History was written for every pad.
    reg.flush()
    assert all(reg.store.history(p, limit=1) for p in fleet.pad_ids)
