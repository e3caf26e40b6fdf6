"""Safety rules on every setpoint, whatever the estimate says (onboard.mission.safety), and the
guidance taking the radar's height when its filter is unhealthy."""

from __future__ import annotations

import numpy as np
import pytest

from onboard.estimate.ekf import EkfOutput
from onboard.guidance import Guidance, GuidanceConfig, GuidancePhase
from onboard.mission import ExitAction, Mission, OnboardConfig
from onboard.mission.safety import limit_climb

CEILING_M = 20.0


def test_a_climb_without_a_radar_height_is_refused():
    v, why = limit_climb((0.3, -0.2, -1.0), radar_height_m=None, ceiling_m=CEILING_M)
    assert v[2] == 0.0 and v[0] == pytest.approx(0.3) and "radar" in why


def test_no_climb_at_or_above_the_ceiling_and_a_taper_below_it():
    v, why = limit_climb((0.0, 0.0, -1.0), radar_height_m=CEILING_M + 3.0, ceiling_m=CEILING_M)
    assert v[2] == 0.0 and "ceiling" in why
    v, why = limit_climb((0.0, 0.0, -1.0), radar_height_m=CEILING_M - 0.4, ceiling_m=CEILING_M)
    assert v[2] == pytest.approx(-0.4) and "slowed" in why
    v, why = limit_climb((0.0, 0.0, -1.0), radar_height_m=5.0, ceiling_m=CEILING_M)
    assert v[2] == pytest.approx(-1.0) and why == ""


def test_descents_pass_unchanged_even_without_radar():
    v, why = limit_climb((0.1, 0.0, 0.5), radar_height_m=None, ceiling_m=CEILING_M)
    assert np.allclose(v, (0.1, 0.0, 0.5)) and why == ""


def _est(height_m: float, healthy: bool) -> EkfOutput:
    return EkfOutput(t_s=0.0, position_m=np.array([0.0, 0.0, -height_m]), velocity_mps=np.zeros(3), yaw_rad=0.0,
                     cov=np.eye(11) * 1e-4, healthy=healthy, initialised=True, blind_s=80.0, innovations={}, counters={})


def test_an_unhealthy_filter_frozen_low_does_not_drive_a_climb_while_the_radar_reads_high():
    """The runaway seen on ArduCopter: EKF height frozen at 5 m while the radar read 27-38 m."""
    g = Guidance(GuidanceConfig(takeoff_height_m=15.0), 0.0)
    g.hold_at(10.0)
    out = g.step(0.1, _est(5.0, healthy=False), 30.0, pad_ready=True, session_ok=True)
    assert out.phase is GuidancePhase.HOLD
    assert out.velocity_sp_local_ned_mps[2] >= 0.0  # down or still: the radar says 30 m, above the 10 m target


def test_the_default_mission_moves_nothing_and_the_ceiling_follows_the_takeoff_height():
    cfg = OnboardConfig()
    assert cfg.mission is Mission.NONE and cfg.on_exit is ExitAction.HOLD
    assert OnboardConfig(takeoff_height_m=8.0).ceiling_m == pytest.approx(13.0)
    assert OnboardConfig(max_height_m=30.0).ceiling_m == pytest.approx(30.0)
    with pytest.raises(ValueError, match="above the ceiling"):
        OnboardConfig(mission=Mission.TAKEOFF_LAND, fleet_key=b"k", takeoff_height_m=20.0, max_height_m=10.0)
