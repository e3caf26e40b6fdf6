"""Divert across processes: a pad held by another vehicle, a second ready pad nearby, the fleet
registry knowing both; the onboard client with ``--on-pad-lost divert`` climbs back to the mission
height over the first pad and hands over to the mission with the second one."""

from __future__ import annotations

import time

import httpx

from onboard.pad import PadClient, open_session
from protocol.messages import Intent
from sim.testing.fleet import fleet_at
from sim.testing.pad import start_sim_pad
from sim.testing.registry import start_registry

MISSION_HEIGHT_M = 4.0
SECOND_SITE = (48.0850, 11.6400)  # about 0.5 km from the default site of the first pad


def _wait_ready_in_registry(reg, pad_id: str, near: tuple[float, float], timeout_s: float) -> None:
    t_end = time.monotonic() + timeout_s
    while time.monotonic() < t_end:
        r = httpx.get(f"{reg.http_url}/api/pads/nearest", params={"near": f"{near[0]},{near[1]}", "radius_m": 5000},
                      timeout=5)
        if r.status_code == 200 and any(p["pad_id"] == pad_id for p in r.json()["pads"]):
            return
        time.sleep(0.3)
    raise AssertionError(f"{pad_id} never listed as ready by the registry")


def test_refused_landing_diverts_to_the_nearest_ready_pad(tmp_path, make_world, pad_time_scale):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    with start_sim_pad(tmp_path / "a", pad_id="pad-busy", time_scale=pad_time_scale, fleet=fleet_at(tmp_path / "fleet")) as busy, \
         start_sim_pad(tmp_path / "b", pad_id="pad-free", site=SECOND_SITE, time_scale=pad_time_scale, fleet=fleet_at(tmp_path / "fleet")) as free, \
         start_registry(tmp_path, connect=[busy.zenoh_endpoint, free.zenoh_endpoint]) as reg:
        _wait_ready_in_registry(reg, "pad-free", (48.0803, 11.6380), 60)
        peer = open_session(mode="peer", connect=[busy.zenoh_endpoint], listen=["tcp/127.0.0.1:0"])
        holder = PadClient(peer, pad_id="pad-busy", vehicle_id="uav-holder", credentials=busy.vehicle("uav-holder"))
        holder.fetch_info()
        holder.reserve(Intent.LANDING)  # another vehicle holds the first pad
        world = make_world(busy)
        try:
            fc = world.sim_fc("px4", "--start-height", "3")
            ob = world.onboard(fc, "--mission", "land", "--on-pad-lost", "divert", "--divert-after", "0",
                               "--takeoff-height", str(MISSION_HEIGHT_M), "--zenoh-connect", reg.zenoh_endpoint)
            rc = ob.wait_exit(120)
            res = ob.result()
            assert rc == 3 and res["outcome"] == "divert", (res, ob.stderr_tail())
            assert res["divert"]["pad_id"] == "pad-free"
            assert 300 < res["divert"]["distance_m"] < 800
            refused = [e for e in ob.events if e["event"] == "session" and e.get("granted") is False]
            assert refused and refused[0]["intent"] == "landing"
            divert = [e for e in ob.events if e["event"] == "divert"]
            assert divert and divert[-1]["ok"] and "refused" in divert[-1]["why"]
            # climbed back to the mission height before handing over, never descended towards the busy pad
            fc.stop()  # flushes its truth log
            heights = [-row["z_m"] for row in fc.truth()]
            assert max(heights) > MISSION_HEIGHT_M - 0.6 and min(heights[len(heights) // 2:]) > 2.5
            assert not any(e["event"] == "touchdown" for e in fc.events)
        finally:
            world.stop_all()
            holder.release()
            holder.close()
            peer.close()


def test_without_a_ready_alternative_the_vehicle_keeps_holding(fresh_world):
    w = fresh_world
    peer = open_session(mode="peer", connect=[w.pad.zenoh_endpoint], listen=["tcp/127.0.0.1:0"])
    holder = PadClient(peer, pad_id=w.pad.pad_id, vehicle_id="uav-holder", credentials=w.pad.vehicle("uav-holder"))
    holder.fetch_info()
    holder.reserve(Intent.LANDING)
    try:
        fc = w.sim_fc("px4", "--start-height", "3")
        ob = w.onboard(fc, "--mission", "land", "--on-pad-lost", "divert", "--divert-after", "0")
        # no registry on the network: divert says why and the mission ends refused, not in a descent
        rc = ob.wait_exit(60)
        res = ob.result()
        assert rc == 1 and res["outcome"] == "refused", res
        divert = [e for e in ob.events if e["event"] == "divert"]
        assert divert and not divert[0]["ok"] and "no divert target" in divert[0]["reason"]
        assert not any(e["event"] == "touchdown" for e in fc.events)
    finally:
        holder.release()
        holder.close()
        peer.close()


def test_pad_lost_mid_approach_diverts_after_the_configured_wait(tmp_path, make_world, pad_time_scale):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    with start_sim_pad(tmp_path / "a", pad_id="pad-cooling", time_scale=pad_time_scale, fleet=fleet_at(tmp_path / "fleet")) as first, \
         start_sim_pad(tmp_path / "b", pad_id="pad-other", site=SECOND_SITE, time_scale=pad_time_scale, fleet=fleet_at(tmp_path / "fleet")) as other, \
         start_registry(tmp_path, connect=[first.zenoh_endpoint, other.zenoh_endpoint]) as reg:
        _wait_ready_in_registry(reg, "pad-other", (48.0803, 11.6380), 60)
        world = make_world(first)
        fc = world.sim_fc("px4", "--start-height", "6")
        ob = world.onboard(fc, "--mission", "land", "--on-pad-lost", "divert", "--divert-after", "2",
                           "--takeoff-height", "7", "--zenoh-connect", reg.zenoh_endpoint)
        approach = ob.wait_event(lambda e: e["event"] == "phase" and e["to"] == "approach", 60)
        r = httpx.post(f"{first.http_url}/api/control/heating", json={"on": False},
                       headers={"Authorization": f"Bearer {first.operator_token}"}, timeout=5)
        assert r.status_code == 200, r.text
        closed = ob.wait_event(lambda e: e["event"] == "gate" and not e["ok"] and e["t_s"] > approach["t_s"], 10)
        rc = ob.wait_exit(90)
        res = ob.result()
        assert rc == 3 and res["outcome"] == "divert" and res["divert"]["pad_id"] == "pad-other", res
        divert = next(e for e in ob.events if e["event"] == "divert")
        assert divert["t_s"] - closed["t_s"] >= 2.0 and "mid-approach" in divert["why"]
        fc.stop()
        heights = [-row["z_m"] for row in fc.truth() if row["t_s"] >= closed["t_s"]]
        assert min(heights) > 4.0  # held (hold height 5 m), then climbed: no descent to the cold pad
        assert not any(e["event"] == "touchdown" for e in fc.events)
