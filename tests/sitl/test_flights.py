"""``tland onboard`` flying ArduCopter SITL (the real autopilot) and ``tland sim-fc`` (its stand-in)
through the same flights: takeoff and landing in both flying modes, calm from the pad and in 3 m/s
wind from 3.4 m off it, link loss mid-approach, the pad going off mid-approach, Ctrl-C in the climb.

Touchdown error is the simulator's truth (the vehicle's resting position relative to the pad
centre); parameters set for every flight are :data:`sim.sitl.arducopter.COMPANION_PARAMS`.
"""

from __future__ import annotations

import pytest

from sim.sitl.flight import OFF_PAD_START_M, explain, off_pad_search_height_m

BACKENDS = ["arducopter-sitl", "sim-fc-ardupilot"]
TOUCHDOWN_TOL_M = {"arducopter-sitl": 0.05, "sim-fc-ardupilot": 0.08}
"""The real autopilot must land within 5 cm; the stand-in's precision-landing model (its own
estimator, not ArduCopter's) is allowed a little more (it measured 0.8-5.3 cm on a loaded machine)."""
SPEED = {"arducopter-sitl": 1.0, "sim-fc-ardupilot": 2.0, "sim-fc-px4": 2.0}
"""The real autopilot flies in real time; the stand-in, lighter on the machine, at twice it (its
clock and tland's both scaled, as a real autopilot's simulator speed-up)."""
WIND_MPS = 3.0


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", BACKENDS)
@pytest.mark.parametrize("mode", ["own", "autopilot"])
def test_takeoff_and_landing_in_calm_air_from_the_pad(flight, autopilot, mode):
    r = flight(autopilot=autopilot, speed=SPEED[autopilot], mode=mode)
    assert r["exit_code"] == 0 and r["landed"], explain(r)
    assert r["touchdown_error_m"] is not None and r["touchdown_error_m"] <= TOUCHDOWN_TOL_M[autopilot], explain(r)
    assert r["max_height_m"] <= 5.0 + 5.0, explain(r)  # the default ceiling: takeoff height + 5 m
    assert r["pad_session_released"], explain(r)


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", BACKENDS)
@pytest.mark.parametrize("mode", ["own", "autopilot"])
def test_takeoff_and_landing_in_wind_from_off_the_pad(flight, autopilot, mode):
    # from 3.4 m off, the pad comes into the 50 degree lens's view only above ~9 m: the guidance
    # climbs vertically to find it (--search-height), then centres on it as it climbs on
    r = flight(autopilot=autopilot, speed=SPEED[autopilot], mode=mode, wind_mps=WIND_MPS, wind_from_deg=60.0, start_north_east_m=OFF_PAD_START_M,
               takeoff_height_m=12.0, onboard_args=("--search-height", f"{off_pad_search_height_m(autopilot):g}"))
    assert r["exit_code"] == 0 and r["landed"], explain(r)
    assert r["touchdown_error_m"] <= TOUCHDOWN_TOL_M[autopilot], explain(r)


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", BACKENDS)
def test_link_loss_mid_approach_leaves_the_vehicle_holding_not_descending(flight, autopilot):
    # Parameters: GUID_TIMEOUT 1 s on ArduCopter (the set-up onboard/README.md recommends); sim-fc's
    # GUIDED timeout is 3 s. The last setpoint (a descent at <= 1 m/s) flies on until then.
    timeout_s = 1.0 if autopilot == "arducopter-sitl" else 3.0
    cut_m = 6.0
    r = flight(autopilot=autopilot, speed=SPEED[autopilot], takeoff_height_m=8.0, cut_link_below_m=cut_m, cut_link_for_s=60.0,
               observe_after_exit_s=4.0, params={"GUID_TIMEOUT": timeout_s})
    assert r["exit_code"] == 1 and r["outcome"] == "link_lost", explain(r)
    assert any(e["event"] == "link" and e.get("state") == "lost" for e in r["events"]), explain(r)
    after = r["truth_after_exit"]
    # the autopilot's own failsafe for a silent companion stops the descent and holds: no blind descent
    assert after["armed"] and after["max_height_m"] - after["min_height_m"] < 0.3, explain(r)
    assert after["min_height_m"] > cut_m - (timeout_s + 1.0) * 1.1, explain(r)
    assert not r["landed"] and r.get("touchdown_error_m") is None, explain(r)


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", BACKENDS)
def test_pad_going_off_mid_approach_stops_the_descent_and_the_exit_holds(flight, autopilot):
    r = flight(autopilot=autopilot, speed=SPEED[autopilot], takeoff_height_m=8.0, pad_off_in_approach=True, stop_after_pad_off_s=8.0,
               observe_after_exit_s=3.0)
    assert "pad_off" in r["marks"], explain(r)
    holds = [e for e in r["events"] if e["event"] == "phase" and e["to"] == "hold"]
    assert holds and ("not ready" in holds[-1]["reason"] or "session" in holds[-1]["reason"]), explain(r)
    assert r["outcome"] == "stopped" and r["exit_code"] == 130, explain(r)
    assert any(e["event"] == "exit_action" and e.get("action") == "hold" for e in r["events"]), explain(r)
    after = r["truth_after_exit"]
    assert after["armed"] and after["min_height_m"] > 4.5 and after["mode"] == "BRAKE", explain(r)
    assert r["pad_session_released"], explain(r)


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", BACKENDS)
def test_ctrl_c_mid_climb_commands_a_hold_and_releases_the_pad(flight, autopilot):
    r = flight(autopilot=autopilot, speed=SPEED[autopilot], takeoff_height_m=8.0, interrupt_above_m=3.0, observe_after_exit_s=4.0)
    assert r["exit_code"] == 130 and r["outcome"] == "stopped", explain(r)
    acts = [e for e in r["events"] if e["event"] == "exit_action"]
    assert acts and acts[-1]["action"] == "hold" and acts[-1].get("result") != "failed", explain(r)
    after = r["truth_after_exit"]
    # held where it was: no climb on towards 8 m, no descent, still armed in the autopilot's hold
    assert after["armed"] and after["mode"] == "BRAKE", explain(r)
    assert after["max_height_m"] < r["marks"]["interrupt_height_m"] + 1.5, explain(r)
    assert after["min_height_m"] > 2.0, explain(r)
    assert r["pad_session_released"], explain(r)


@pytest.mark.slow
def test_a_camera_that_dies_mid_approach_ends_in_a_commanded_hold_below_the_ceiling(flight):
    """The runaway seen before: re-acquire climbs on an estimate blind for over 70 s took the vehicle
    from 5 m to 74.5 m. Now the climbs stop at the ceiling and a blind estimate ends the mission in
    the exit action (BRAKE) after max_blind_s (30 s)."""
    takeoff_m = 8.0
    ceiling_m = takeoff_m + 5.0
    r = flight(autopilot="arducopter-sitl", takeoff_height_m=takeoff_m, camera_off_in_approach=True,
               observe_after_exit_s=3.0, timeout_s=240.0)
    assert "camera_off" in r["marks"], explain(r)
    assert r["outcome"] == "failsafe" and "blind" in r["reason"], explain(r)
    assert any(e["event"] == "exit_action" and e.get("mode") == "BRAKE" for e in r["events"]), explain(r)
    assert r["max_height_m"] <= ceiling_m + 0.5, explain(r)
    after = r["truth_after_exit"]
    assert after["armed"] and after["mode"] == "BRAKE" and after["max_height_m"] <= ceiling_m + 0.5, explain(r)
    assert not r["landed"], explain(r)


# PX4 v1.15 SIH's own estimate, measured against its ground truth (tland onboard --log-fixes with
# the PX4 bridge's frames.jsonl): roll and pitch 1-4 deg off, horizontal velocity 0.2-0.3 m/s off
# for seconds at a time. sim-fc models both, so the flight that exposes them runs in every suite.
PX4_SIH_ESTIMATE_ERRORS = ("--attitude-bias-deg=2.5,-1.5", "--velocity-bias=0.25,-0.15")


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["own", "autopilot"])
def test_landing_with_the_autopilots_estimate_off_by_what_px4_sih_showed(flight, mode):
    # own: the centring loop learns the velocity bias (without it the P loop hovers bias/kp ~15 cm
    # off and REFINE times out); autopilot: PX4's precision landing sits bias/gain ~0.35 m off its
    # target and loses the plate low down, unless tland moves the LANDING_TARGET by the velocity
    # error it measures over PX4's position gain. The attitude offset costs h * tan(2.9 deg), ~1.5 cm
    # at 0.3 m.
    r = flight(autopilot="sim-fc-px4", speed=SPEED["sim-fc-px4"], mode=mode, sim_fc_args=PX4_SIH_ESTIMATE_ERRORS)
    assert r["exit_code"] == 0 and r["landed"], explain(r)
    assert r["touchdown_error_m"] is not None and r["touchdown_error_m"] <= 0.08, explain(r)
    assert r["pad_session_released"], explain(r)


@pytest.mark.slow
def test_no_takeoff_until_the_autopilots_estimate_of_the_standing_vehicle_has_settled(flight):
    # PX4 SIH passed its pre-arm checks while its estimate of the vehicle standing on the pad still
    # moved at 0.2-0.5 m/s; a takeoff then drifted 0.4-0.7 m in the first metre. sim-fc's estimate
    # settles over 15 s after boot (pre-arm passes at 3 s): tland waits for it, then lands.
    r = flight(autopilot="sim-fc-px4", speed=SPEED["sim-fc-px4"], sim_fc_args=("--estimate-settle-s=15",))
    still = [e for e in r["events"] if e["event"] == "estimate"]
    assert still and still[0]["still"] is True, explain(r)
    assert still[0]["waited_s"] >= 6.0 and still[0]["max_speed_mps"] > 0.1, explain(r)
    arm = [e for e in r["events"] if e["event"] == "command" and e.get("command") == "arm"]
    assert arm and arm[0]["t_s"] >= still[0]["t_s"], explain(r)
    assert r["exit_code"] == 0 and r["landed"], explain(r)
