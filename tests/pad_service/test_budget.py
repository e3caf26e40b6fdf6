"""Power budget policy: bands from phase hints, idle modes, polarity choice."""

from __future__ import annotations

import pytest

from pad_service.budget import BudgetConfig, HeightBand, IdleMode, estimate_power_w, plan_budget
from protocol.messages import MarkerKind, Polarity, VehiclePhase, default_pad_info

PAD = default_pad_info()
TARGET_K = 8.0


def weights(plan):
    aruco = next(c.priority for c in plan.channels if PAD.marker(c.marker_id).kind is MarkerKind.ARUCO)
    blobs = [c.priority for c in plan.channels if PAD.marker(c.marker_id).kind is MarkerKind.BLOB]
    return aruco, blobs


@pytest.mark.parametrize("height_m,band", [(12.0, HeightBand.HIGH), (4.0, HeightBand.HIGH), (2.5, HeightBand.MID), (0.6, HeightBand.LOW)])
def test_session_height_picks_the_band_and_weights(height_m, band):
    plan = plan_budget(PAD, BudgetConfig(), heating_on=True, session_active=True, height_m=height_m,
                       contrast_target_k=TARGET_K, background_c=15, ambient_c=15)
    assert plan.band is band
    aruco, blobs = weights(plan)
    if band is HeightBand.HIGH:
        assert all(b > aruco for b in blobs) and aruco > BudgetConfig().normal_weight
    elif band is HeightBand.LOW:
        assert all(aruco > b for b in blobs)
    else:
        assert all(b == aruco for b in blobs)
    assert plan.power_limit_w == 10.0 and all(c.enabled for c in plan.channels)


def test_phase_without_height_still_picks_a_band():
    plan = plan_budget(PAD, BudgetConfig(), heating_on=True, session_active=True, phase=VehiclePhase.TOUCHDOWN,
                       contrast_target_k=TARGET_K)
    assert plan.band is HeightBand.LOW


@pytest.mark.parametrize("idle", list(IdleMode))
def test_idle_modes_without_a_session(idle):
    cfg = BudgetConfig(idle=idle, keep_warm_w=3.0, keep_warm_contrast_k=4.0)
    plan = plan_budget(PAD, cfg, heating_on=True, session_active=False, contrast_target_k=TARGET_K)
    if idle is IdleMode.OFF:
        assert not plan.heating_on and plan.power_limit_w == 0 and not any(c.enabled for c in plan.channels)
    elif idle is IdleMode.KEEP_WARM:
        assert plan.power_limit_w == 3.0 and all(c.contrast_k == 4.0 for c in plan.channels)
    else:
        assert plan.power_limit_w == 10.0 and all(c.contrast_k == TARGET_K for c in plan.channels)


def test_heating_off_switches_every_channel_off():
    plan = plan_budget(PAD, BudgetConfig(), heating_on=False, session_active=True, height_m=2, contrast_target_k=TARGET_K)
    assert not any(c.enabled for c in plan.channels) and plan.power_limit_w == 0


def test_cold_polarity_when_a_warm_background_makes_heating_too_expensive():
    cfg = BudgetConfig()
    hot_on_warm_ground = estimate_power_w(PAD, cfg, polarity=Polarity.HOT, contrast_k=TARGET_K, background_c=50, ambient_c=35)
    assert hot_on_warm_ground > cfg.total_w
    plan = plan_budget(PAD, cfg, heating_on=True, session_active=False, contrast_target_k=TARGET_K,
                       background_c=50, ambient_c=35, current_polarity=Polarity.HOT)
    assert plan.polarity is Polarity.COLD and all(c.polarity is Polarity.COLD for c in plan.channels)
    # mild day: heated contrast is cheap, stays (or returns to) hot
    plan = plan_budget(PAD, cfg, heating_on=True, session_active=False, contrast_target_k=TARGET_K,
                       background_c=20, ambient_c=20, current_polarity=Polarity.COLD)
    assert plan.polarity is Polarity.HOT


def test_polarity_has_hysteresis():
    cfg = BudgetConfig()
    # find a background where hot is between 0.8 and 1.0 of the budget: stays as it is either way
    for bg in [x / 10 for x in range(200, 600)]:
        hot = estimate_power_w(PAD, cfg, polarity=Polarity.HOT, contrast_k=TARGET_K, background_c=bg, ambient_c=20)
        if 0.85 * cfg.total_w < hot < 0.95 * cfg.total_w:
            break
    else:
        pytest.fail("no background in the hysteresis band")
    for current in Polarity:
        plan = plan_budget(PAD, cfg, heating_on=True, session_active=False, contrast_target_k=TARGET_K,
                           background_c=bg, ambient_c=20, current_polarity=current)
        assert plan.polarity is current


def test_config_validation_names_the_field():
    with pytest.raises(ValueError, match="total_w"):
        BudgetConfig(total_w=12)
    with pytest.raises(ValueError, match="low_band_m"):
        BudgetConfig(low_band_m=5, high_band_m=4)
