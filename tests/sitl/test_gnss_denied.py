"""The paper's case on a real autopilot: the landing with GNSS lost or wrong (ArduCopter 4.5.7 SITL).

Each flight takes off from the pad to 14 m on GNSS; at 13 m (true height, on the climb) the
simulated GNSS is switched off (``SIM_GPS_DISABLE 1``) or made wrong by 20 m north
(``SIM_GPS_GLITCH_X``); then tland lands. Parameters at the top of each flight: the GNSS-denied set-up
of onboard/README.md (:func:`sim.sitl.arducopter.gnss_denied_params`: VISO_TYPE 1, ARMING_CHECK
without the vision bit, EKF3 source set 2 = ExternalNav position, baro height, compass yaw) and
``--vision-position``: tland feeds its pad-relative position (north-east-down around the pad) to the
EKF and selects source set 2 once it sees the pad. Touchdown error and the excursion after the GNSS
fault are the simulator's truth; the control flight without the set-up shows what it prevents.
"""

from __future__ import annotations

import pytest

from sim.sitl.flight import GNSS_FAULT_AT_M, explain, gnss_fault_fields

TOUCHDOWN_TOL_M = 0.10  # the bound for a GNSS-denied landing
EXCURSION_TOL_M = 0.5   # largest distance from the pad centre (truth) after the GNSS fault
SPEED = 1.0  # 2x: under load the first fixes after lift-off were refused (the frame paired with a stale height), and a takeoff with no fix in 10 s is a failsafe (5 of 5 in one fresh-clone run)


def gnss_flight(flight, *, mode: str, gnss: str, external_nav: bool = True) -> dict:
    return flight(mode=mode, speed=SPEED, **gnss_fault_fields("arducopter-sitl", gnss, external_nav=external_nav))


def assert_landed_on_the_pad(r: dict) -> None:
    assert "gnss_fault" in r["marks"] and r["gnss_fault_height_m"] > GNSS_FAULT_AT_M - 0.2, explain(r)
    assert r["exit_code"] == 0 and r["landed"], explain(r)
    assert r["touchdown_error_m"] is not None and r["touchdown_error_m"] <= TOUCHDOWN_TOL_M, explain(r)
    assert r["max_excursion_after_gnss_fault_m"] <= EXCURSION_TOL_M, explain(r)
    # the EKF went over to tland's positions before the fault, and never lost its position
    switch = [e for e in r["events"] if e["event"] == "command" and e["command"].startswith("EKF source set 2")]
    assert switch and switch[0]["result"] == "accepted", explain(r)
    assert not any("EKF Failsafe" in s["text"] for s in r["statustexts"]), explain(r)
    assert r["sent"].get("VISION_POSITION_ESTIMATE", 0) > 100, explain(r)
    assert r["pad_session_released"], explain(r)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["own", "autopilot"])
def test_landing_on_the_pad_with_gnss_switched_off_at_13_m(flight, mode):
    r = gnss_flight(flight, mode=mode, gnss="denied")
    assert_landed_on_the_pad(r)


@pytest.mark.slow
@pytest.mark.parametrize("mode", ["own", "autopilot"])
def test_landing_on_the_pad_with_gnss_20_m_wrong_from_13_m(flight, mode):
    r = gnss_flight(flight, mode=mode, gnss="offset")
    assert_landed_on_the_pad(r)


@pytest.mark.slow
def test_gnss_lost_without_external_navigation_ends_in_the_autopilots_ekf_failsafe(flight):
    # the control: stock EKF3 sources (GNSS only), no --vision-position. GNSS lost at 13 m leaves
    # the EKF without a horizontal position: its failsafe switches GUIDED to LAND (no horizontal
    # control), tland's setpoints no longer fly, and tland does not end the landing itself
    r = gnss_flight(flight, mode="own", gnss="denied", external_nav=False)
    assert "gnss_fault" in r["marks"], explain(r)
    assert any("EKF Failsafe" in s["text"] for s in r["statustexts"]), explain(r)
    assert any(m["mode"] == "LAND" for m in r["modes"]), explain(r)
    assert not r["landed"], explain(r)
