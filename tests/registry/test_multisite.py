"""Two sites, each with its own Zenoh router (a zenoh session in router mode, run by
``tland registry router``), and the registry reaching both. See registry/README.md."""

from __future__ import annotations

import httpx

from sim.testing.registry import start_registry, start_router

from .conftest import wait_until

SITE_A = (48.0803, 11.6380)   # Munich
SITE_B = (52.3667, 13.5033)   # Berlin (BER)


def _pads(http: httpx.Client, **params: str) -> dict[str, dict]:
    body = http.get("/api/pads", params={"limit": 1000, **params}).json()
    return {p["pad_id"]: p for p in body["pads"]}


def test_registry_connected_to_both_site_routers_lists_both_sites(tmp_path, fleet_factory):
    with start_router(tmp_path, name="router-a") as ra, start_router(tmp_path, name="router-b") as rb:
        # Site A's pads are peers (they may also mesh directly with the registry through gossip);
        # site B's are clients of their router, so they reach the rest only through it.
        fa = fleet_factory(ra.zenoh_endpoint, count=3, prefix="munich", center=SITE_A, spread_m=2000, mode="peer")
        fb = fleet_factory(rb.zenoh_endpoint, count=2, prefix="berlin", center=SITE_B, spread_m=2000, mode="client")
        with start_registry(tmp_path, connect=[ra.zenoh_endpoint, rb.zenoh_endpoint]) as reg, \
                httpx.Client(base_url=reg.http_url, timeout=5.0) as http:
            everyone = set(fa.pad_ids) | set(fb.pad_ids)
            wait_until(lambda: set(_pads(http, ready="true")) == everyone, what="pads of both sites ready")
            # Nearest to Berlin: Berlin's pads first, then Munich's (~500 km away).
            near_b = http.get("/api/pads/nearest", params={"near": f"{SITE_B[0]},{SITE_B[1]}"}).json()["pads"]
            assert [p["pad_id"].split("-")[0] for p in near_b] == ["berlin"] * 2 + ["munich"] * 3
            assert near_b[2]["distance_m"] > 400_000
            # Site B's router goes down: its (client) pads go offline, site A's stay.
            rb.kill()
            wait_until(lambda: not any(_pads(http)[p]["online"] for p in fb.pad_ids), timeout_s=2.5,
                       what="site B offline")
            assert all(_pads(http)[p]["online"] for p in fa.pad_ids)


def test_linked_routers_let_a_registry_at_one_site_see_the_other(tmp_path, fleet_factory):
    with start_router(tmp_path, name="router-a") as ra, \
            start_router(tmp_path, name="router-b", connect=[ra.zenoh_endpoint]) as rb:
        fa = fleet_factory(ra.zenoh_endpoint, count=2, prefix="munich", center=SITE_A, spread_m=2000)
        fb = fleet_factory(rb.zenoh_endpoint, count=2, prefix="berlin", center=SITE_B, spread_m=2000, mode="client")
        with start_registry(tmp_path, connect=[ra.zenoh_endpoint], mode="client") as reg, \
                httpx.Client(base_url=reg.http_url, timeout=5.0) as http:
            wait_until(lambda: set(_pads(http, ready="true")) == set(fa.pad_ids) | set(fb.pad_ids),
                       what="pads of both sites through router A")
            rec = _pads(http)[fb.pad_ids[0]]
            assert abs(rec["info"]["site"]["lat_deg"] - SITE_B[0]) < 0.1
