"""Onboard vs sim-fc over real MAVLink on loopback, with the real sim pad: full takeoff and landing
in PX4-like and ArduPilot-like modes, own guidance and the autopilot's precision landing."""

from __future__ import annotations

import threading

import pytest

from protocol import keys
from protocol.messages import VehicleState
from protocol.trust import Role

TAKEOFF_M = 3.0


def fly(world, autopilot: str, mode: str, radar: str = "mavlink", ffc: bool = False):
    fc = world.sim_fc(autopilot, *(["--radar-pty"] if radar == "ti" else []), *(["--ffc-every-s", "6"] if ffc else []))
    ob = world.onboard(fc, "--mode", mode, "--takeoff-height", str(TAKEOFF_M), "--hover-s", "1",
                       "--radar", fc.radar_pty if radar == "ti" else "mavlink")
    rc = ob.wait_exit(150)
    fc.stop()
    return fc, ob, rc


@pytest.mark.parametrize("autopilot, radar", [("px4", "mavlink"), ("ardupilot", "ti")],
                         ids=["px4-distance-sensor", "ardupilot-ti-radar-pty"])
def test_own_guidance_full_takeoff_and_landing(world, zenoh_peer, autopilot, radar):
    """PX4-like with the autopilot's DISTANCE_SENSOR; ArduPilot-like with the TI radar's data port (pty)."""
    phases: set[str] = set()
    lock = threading.Lock()
    # what the pad does with it: only the vehicle's own signature on its own key counts
    verifier = world.pad.fleet.credentials(Role.PAD, world.pad.pad_id).verifier("test <- uav-01 state")

    def on_state(sample):
        st = verifier.verify(sample.payload.to_bytes(), VehicleState, key_expr=keys.vehicle_state("uav-01"),
                             role=Role.VEHICLE, id="uav-01").message
        with lock:
            phases.add(st.phase.value)

    sub = zenoh_peer.declare_subscriber(keys.vehicle_state("uav-01"), on_state)
    fc, ob, rc = fly(world, autopilot, "own", radar, ffc=True)
    sub.undeclare()
    res = ob.result()
    assert rc == 0 and res["outcome"] == "landed", res
    ev = [e["event"] for e in ob.events]
    # the handshake happened in order: takeoff session, READY, flight, landing session, release
    sess = [e for e in ob.events if e["event"] == "session"]
    assert [s.get("intent") for s in sess] == ["takeoff", "takeoff", "landing", "landing"]
    assert ev.index("pad_ready") < ev.index("takeoff_done") < ev.index("landing_start")
    to = [e for e in ob.events if e["event"] == "takeoff_done"][0]
    assert to["height_m"] == pytest.approx(TAKEOFF_M, abs=0.4)
    td = [e for e in fc.events if e["event"] == "touchdown"]
    assert len(td) == 1 and td[0]["error_m"] < 0.10, td
    assert any(e["event"] == "mode" and not e["armed"] for e in fc.events[-5:])  # disarmed at the end
    # setpoints streamed at >= 10 Hz of the autopilot's clock, and vision fixes fed the loop
    lat = res["latency"]
    assert lat["setpoint_rate_sim_hz"] >= 10.0 and lat["fused_fixes"] > 20
    with lock:
        assert {"takeoff", "approach", "refine", "touchdown"} <= phases
    # the camera froze for flat-field corrections: those frames gave no fix, and the flight went on
    exit_ev = [e for e in fc.events if e["event"] == "exit"][0]
    assert exit_ev["ffc_frames"] >= 3
    assert sum(n for reason, n in res["vision_reasons"].items() if "repeated" in reason) >= 2, res["vision_reasons"]
    rows = fc.truth()
    assert max(-r["z_m"] for r in rows) == pytest.approx(TAKEOFF_M + 0.15, abs=0.5)


@pytest.mark.parametrize("autopilot, land_mode", [("ardupilot", "mode LAND"), ("px4", "mode AUTO.PRECLAND")])
def test_autopilot_precision_landing_with_landing_target(world, autopilot, land_mode):
    """LANDING_TARGET in each autopilot's form: ArduPilot BODY_FRD relative, PX4 LOCAL_NED absolute."""
    fc, ob, rc = fly(world, autopilot, "autopilot")
    res = ob.result()
    assert rc == 0 and res["outcome"] == "landed", res
    assert res["sent"].get("LANDING_TARGET", 0) > 10
    exit_ev = [e for e in fc.events if e["event"] == "exit"][0]
    assert exit_ev["landing_targets"] > 10  # the simulated autopilot accepted them (right frame, position_valid)
    assert any(e["event"] == "command" and e["command"] == land_mode and e["result"] == "accepted" for e in ob.events)
    td = [e for e in fc.events if e["event"] == "touchdown"]
    assert len(td) == 1 and td[0]["error_m"] < 0.10, td


def test_arriving_vehicle_is_taken_over_in_flight_and_landed(world):
    fc = world.sim_fc("px4", "--start-height", "6", "--start", "0.8,-0.6")
    ob = world.onboard(fc, "--mission", "land")
    rc = ob.wait_exit(120)
    fc.stop()
    res = ob.result()
    assert rc == 0 and res["outcome"] == "landed", res
    assert [s.get("intent") for s in ob.events if s["event"] == "session"] == ["landing", "landing"]
    assert any(e["event"] == "takeover" for e in ob.events)
    assert not any(e["event"] == "command" and e["command"].startswith("takeoff") for e in ob.events)
    td = [e for e in fc.events if e["event"] == "touchdown"]
    assert len(td) == 1 and td[0]["error_m"] < 0.10, td  # from a 1 m offset at 6 m to the landing point
