"""Failures across processes: link loss mid-approach (the autopilot's failsafe flies, per policy),
the pad handshake (no flight without a session, a second vehicle refused) and the pad turning
not-ready mid-approach (the descent stops)."""

from __future__ import annotations

import time

import httpx
import pytest

from onboard.pad import PadClient, SessionError
from protocol.messages import Intent

TAKEOFF_M = 4.0


def test_px4_link_loss_mid_approach_vehicle_holds(fresh_world):
    world = fresh_world
    fc = world.sim_fc("px4", "--drop-link-below-m", "2.5", "--loss-action", "hold")
    ob = world.onboard(fc, "--takeoff-height", str(TAKEOFF_M), "--hover-s", "1")
    drop = fc.wait_event(lambda e: e["event"] == "link_drop", 90)
    hold = fc.wait_event(lambda e: e["event"] == "mode" and e["mode"] == "AUTO.LOITER" and e["t_s"] >= drop["t_s"], 10)
    # the last setpoint (descending at <= 1 m/s) flies on for COM_OF_LOSS_T = 1 s, then the hold
    assert hold["t_s"] - drop["t_s"] == pytest.approx(1.0, abs=0.2)
    ob.wait_event(lambda e: e["event"] == "link" and e.get("state") == "lost", 10)
    assert ob.wait_exit(30) == 1
    res = ob.result()
    assert res["outcome"] == "link_lost" and "link lost" in res["reason"]
    time.sleep(2.0)  # 4 simulated seconds of the hold
    rows = [r for r in fc.truth() if r["t_s"] >= hold["t_s"] + 0.5]
    heights = [-r["z_m"] for r in rows]
    assert len(heights) > 30
    assert min(heights) > hold["height_m"] - 0.3  # held: did not go on descending blind
    assert rows[-1]["mode"] == "AUTO.LOITER" and rows[-1]["armed"]
    assert not any(e["event"] == "touchdown" for e in fc.events)


def test_ardupilot_link_loss_mid_approach_lands_per_policy(fresh_world):
    world = fresh_world
    fc = world.sim_fc("ardupilot", "--drop-link-below-m", "2.5", "--loss-action", "land")
    ob = world.onboard(fc, "--takeoff-height", str(TAKEOFF_M), "--hover-s", "1")
    drop = fc.wait_event(lambda e: e["event"] == "link_drop", 90)
    # GUIDED keeps the last setpoint for its 3 s timeout, then the policy: LAND
    land = fc.wait_event(lambda e: e["event"] == "mode" and e["mode"] == "LAND", 10)
    assert land["t_s"] - drop["t_s"] == pytest.approx(3.0, abs=0.3)
    fc.wait_event(lambda e: e["event"] == "touchdown", 30)
    fc.wait_event(lambda e: e["event"] == "mode" and not e["armed"], 10)
    ob.wait_event(lambda e: e["event"] == "link" and e.get("state") == "lost", 10)
    assert ob.wait_exit(30) == 1 and ob.result()["outcome"] == "link_lost"


def test_no_flight_without_a_session_and_a_second_vehicle_is_refused(world, zenoh_peer):
    other = PadClient(zenoh_peer, pad_id=world.pad.pad_id, vehicle_id="uav-other", credentials=world.pad.vehicle("uav-other"))
    other.reserve(Intent.LANDING)
    try:
        fc = world.sim_fc("px4")
        ob = world.onboard(fc)
        assert ob.wait_exit(60) == 1
        res = ob.result()
        assert res["outcome"] == "refused", res
        refusal = [e for e in ob.events if e["event"] == "session"][0]
        assert refusal["granted"] is False and refusal["reason"]
        assert not any(e["event"] == "command" and e.get("command") == "arm" for e in ob.events)
        assert not any(e.get("message") == "Armed" for e in fc.events)
    finally:
        other.release()


def test_second_vehicle_refused_while_the_first_holds_the_pad(world, zenoh_peer):
    fc = world.sim_fc("px4")
    ob = world.onboard(fc, "--takeoff-height", "2", "--hover-s", "1")
    ob.wait_event(lambda e: e["event"] == "session" and e.get("granted"), 60)
    other = PadClient(zenoh_peer, pad_id=world.pad.pad_id, vehicle_id="uav-other", credentials=world.pad.vehicle("uav-other"))
    with pytest.raises(SessionError) as ei:
        other.reserve(Intent.LANDING)
    assert ei.value.reason
    assert ob.wait_exit(120) == 0 and ob.result()["outcome"] == "landed"


def test_pad_not_ready_mid_approach_stops_the_descent(fresh_world):
    w, pad = fresh_world, fresh_world.pad
    fc = w.sim_fc("px4")
    ob = w.onboard(fc, "--takeoff-height", "8", "--hover-s", "1")
    ob.wait_event(lambda e: e["event"] == "phase" and e["to"] == "approach", 120)
    off = ob.mark()  # a hold before this (a target lost for a second on a loaded machine) is not the one
    r = httpx.post(f"{pad.http_url}/api/control/heating", json={"on": False},
                   headers={"Authorization": f"Bearer {pad.operator_token}"}, timeout=5)
    assert r.status_code == 200, r.text
    closed = ob.wait_event(lambda e: e["event"] == "gate" and not e["ok"], 10, since=off)
    assert "pad" in closed["reason"] or "session" in closed["reason"]
    hold = ob.wait_event(lambda e: e["event"] == "phase" and e["to"] == "hold", 5, since=off)
    assert "not ready" in hold["reason"] or "session" in hold["reason"]
    n0 = len(fc.truth())
    time.sleep(3.0)  # 6 simulated seconds
    heights = [-row["z_m"] for row in fc.truth()[n0:]]
    assert heights and min(heights) > 4.5  # hold height 5 m: no descent towards a pad that is not ready
    assert not any(e["event"] == "touchdown" for e in fc.events)


def test_pad_not_ready_during_the_autopilots_precision_landing_puts_it_in_hold(fresh_world):
    w, pad = fresh_world, fresh_world.pad
    fc = w.sim_fc("ardupilot")
    ob = w.onboard(fc, "--mode", "autopilot", "--takeoff-height", "8", "--hover-s", "1")
    ob.wait_event(lambda e: e["event"] == "command" and e["command"] == "mode LAND" and e["result"] == "accepted", 120)
    time.sleep(1.0)  # descending under the autopilot's precision landing
    off, fc_off = ob.mark(), fc.mark()
    r = httpx.post(f"{pad.http_url}/api/control/heating", json={"on": False},
                   headers={"Authorization": f"Bearer {pad.operator_token}"}, timeout=5)
    assert r.status_code == 200, r.text
    ob.wait_event(lambda e: e["event"] == "hold", 10, since=off)
    brake = fc.wait_event(lambda e: e["event"] == "mode" and e["mode"] == "BRAKE", 10, since=fc_off)
    n0 = len(fc.truth())
    time.sleep(2.0)  # 4 simulated seconds in BRAKE
    heights = [-row["z_m"] for row in fc.truth()[n0:]]
    assert heights and min(heights) > brake["height_m"] - 0.5  # stopped: no blind descent
    assert not any(e["event"] == "touchdown" for e in fc.events)
