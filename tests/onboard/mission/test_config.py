"""The onboard runtime's configuration rules and its latency bookkeeping."""

from __future__ import annotations

import pytest

from onboard.cli import build_parser, config_from_args
from onboard.mission import FlyMode, LatencyStats, Mission, OnboardConfig


def test_setpoint_rate_below_10_hz_is_refused():
    with pytest.raises(ValueError, match="setpoint_hz must be >= 10"):
        OnboardConfig(setpoint_hz=5.0, fleet_key=b"k")


def test_a_mission_without_the_fleet_key_is_refused():
    with pytest.raises(ValueError, match="fleet key"):
        OnboardConfig(mission=Mission.LAND)
    OnboardConfig(mission=Mission.NONE)  # estimating only needs no key


def test_horizontal_control_auto_is_acceleration_on_px4_only_and_acceleration_is_refused_for_ardupilot():
    from onboard.link import Autopilot

    auto = OnboardConfig()
    assert auto.accelerates_xy(Autopilot.PX4) and not auto.accelerates_xy(Autopilot.ARDUPILOT)
    assert not OnboardConfig(horizontal_control="velocity").accelerates_xy(Autopilot.PX4)
    with pytest.raises(ValueError, match="acceleration is for PX4 only, the autopilot is ardupilot"):
        OnboardConfig(horizontal_control="acceleration").accelerates_xy(Autopilot.ARDUPILOT)
    with pytest.raises(ValueError, match="horizontal_control must be one of auto, velocity, acceleration"):
        OnboardConfig(horizontal_control="thrust")
    assert build_parser().parse_args(["--horizontal-control", "velocity"]).horizontal_control == "velocity"


def test_cli_maps_onto_the_config(tmp_path):
    from sim.testing.fleet import make_fleet
    keys = make_fleet(tmp_path / "fleet", vehicles=["uav-01"]).args("uav-01", "vehicle")
    a = build_parser().parse_args(["--mavlink", "udpout:127.0.0.1:14600", "--mode", "autopilot", "--pad", "pad-7",
                                   "--radar", "/dev/ttyACM1", *keys, "--speed", "2",
                                   "--zenoh-connect", "tcp/127.0.0.1:7447"])
    cfg = config_from_args(a)
    assert cfg.fly_mode is FlyMode.AUTOPILOT and cfg.pad_id == "pad-7" and cfg.radar == "/dev/ttyACM1"
    assert cfg.speed == 2.0 and cfg.fleet_key and cfg.zenoh_connect == ("tcp/127.0.0.1:7447",)
    assert cfg.zenoh_listen == ("tcp/127.0.0.1:0",)


def test_latency_summary_is_in_wall_milliseconds_and_rate_in_autopilot_hertz():
    st = LatencyStats()
    speed = 2.0
    st.frame_to_setpoint_s = [0.02, 0.04, 0.06]  # simulated seconds: 10, 20, 30 ms of wall time
    st.setpoint_times_s = [i * 0.05 for i in range(40)]  # every 50 ms of the autopilot's clock
    s = st.summary(speed)
    assert s["frame_to_setpoint_p50_ms"] == pytest.approx(20.0)
    assert s["setpoint_rate_sim_hz"] == pytest.approx(20.0)
    assert s["setpoint_rate_wall_hz"] == pytest.approx(40.0)
