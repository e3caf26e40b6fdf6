"""Guidance state machine: every transition and failsafe path, with a kinematic vehicle."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.estimate.ekf import EkfOutput
from onboard.guidance import (
    FailsafeAction,
    Guidance,
    GuidanceConfig,
    GuidanceConfigError,
    GuidanceOutput,
    GuidancePhase,
    HoldCause,
)
from protocol.messages import VehiclePhase

DT_S = 0.05  # 20 Hz guidance
GROUND_M = 0.15


def est(pos, vel=(0.0, 0.0, 0.0), yaw=0.0, healthy=True, blind_s=0.05, initialised=True, t_s=0.0,
        std_m=0.01) -> EkfOutput:
    cov = np.eye(11) * std_m ** 2
    return EkfOutput(t_s=t_s, position_m=np.array(pos, dtype=float), velocity_mps=np.array(vel, dtype=float),
                     yaw_rad=yaw, cov=cov, healthy=healthy, initialised=initialised, blind_s=blind_s,
                     innovations={}, counters={})


class Kinematic:
    """Follows the pad-frame velocity setpoint exactly (perfect autopilot), stands on the ground;
    ``bias_mps``: flies that much on top of every command (an autopilot whose velocity estimate is off)."""

    def __init__(self, pos, bias_mps=(0.0, 0.0, 0.0)) -> None:
        self.p = np.array(pos, dtype=float)
        self.v = np.zeros(3)
        self.bias = np.array(bias_mps, dtype=float)

    def apply(self, out: GuidanceOutput) -> None:
        self.v = out.velocity_sp_pad_mps.copy() + self.bias
        self.p = self.p + self.v * DT_S
        if self.p[2] > -GROUND_M:
            self.p[2] = -GROUND_M
            self.v[:] = 0.0


def fly(g: Guidance, veh: Kinematic, t0: float, duration_s: float, *, pad_ready=True, session_ok=True,
        visible=lambda t, p: True, stop=None, t_last_fix=None) -> tuple[float, list[GuidanceOutput]]:
    outs = []
    t = t0
    last_fix = t0 if t_last_fix is None else t_last_fix
    while t < t0 + duration_s:
        t += DT_S
        if visible(t, veh.p):
            last_fix = t
        blind = t - last_fix
        e = est(veh.p, veh.v, blind_s=blind, healthy=blind < 1.0, t_s=t)
        ready = pad_ready(t) if callable(pad_ready) else pad_ready
        out = g.step(t, e, -veh.p[2], ready, session_ok)
        outs.append(out)
        veh.apply(out)
        if stop is not None and stop(g):
            break
    return t, outs


def phases(g: Guidance) -> list[GuidancePhase]:
    return [tr.to_phase for tr in g.transitions]


def at_touchdown() -> tuple[Guidance, float]:
    """A landing flown from 0.8 m over the centre until the guidance is in TOUCHDOWN: (it, the time)."""
    g = Guidance()
    g.start_landing()
    t, _ = fly(g, Kinematic([0.0, 0.0, -0.8]), 0.0, 10.0, stop=lambda g: g.phase is GuidancePhase.TOUCHDOWN)
    assert g.phase is GuidancePhase.TOUCHDOWN
    return g, t


def test_takeoff_waits_for_an_estimate_climbs_at_most_1_mps_and_hands_over() -> None:
    g = Guidance(GuidanceConfig(takeoff_height_m=5.0))
    g.start_takeoff()
    out = g.step(0.05, est([0, 0, -GROUND_M], initialised=False, healthy=False, blind_s=math.inf), GROUND_M, True, True)
    assert out.phase is GuidancePhase.TAKEOFF and out.velocity_sp_pad_mps[2] == 0.0
    assert "waiting" in out.reason
    veh = Kinematic([0.05, -0.03, -GROUND_M])
    _, outs = fly(g, veh, 0.05, 20.0, stop=lambda g: g.phase is GuidancePhase.HANDOVER)
    assert g.phase is GuidancePhase.HANDOVER
    assert "reached 5.0 m" in g.transitions[-1].reason
    assert max(-o.velocity_sp_pad_mps[2] for o in outs) <= 1.0 + 1e-9
    assert abs(-veh.p[2] - 5.0) < 0.2
    assert np.hypot(*veh.p[:2]) < 0.02  # centred on the way up


def test_landing_goes_through_every_phase_in_order_with_reasons() -> None:
    g = Guidance()
    veh = Kinematic([1.5, -1.0, -15.0])
    g.start_landing()
    _, outs = fly(g, veh, 0.0, 80.0, stop=lambda g: g.phase is GuidancePhase.LANDED)
    assert phases(g) == [GuidancePhase.ACQUIRE, GuidancePhase.APPROACH, GuidancePhase.REFINE,
                         GuidancePhase.TOUCHDOWN, GuidancePhase.LANDED]
    assert all(tr.reason for tr in g.transitions)
    assert "centred" in g.transitions[3].reason
    assert max(o.velocity_sp_pad_mps[2] for o in outs) <= 1.0 + 1e-9
    assert np.hypot(*veh.p[:2]) < 0.05
    assert outs[-1].disarm
    assert g.phase.vehicle_phase is VehiclePhase.LANDED


def test_refine_holds_until_centred_for_the_settle_time() -> None:
    g = Guidance(GuidanceConfig(kp_xy_per_s=1e-6, ki_xy_per_s2=0.0))  # cannot correct: stays 6 cm off
    veh = Kinematic([0.06, 0.0, -0.8])
    g.start_landing()
    fly(g, veh, 0.0, 5.0)
    assert g.phase is GuidancePhase.REFINE
    g2 = Guidance()
    veh2 = Kinematic([0.06, 0.0, -0.8])
    g2.start_landing()
    t, _ = fly(g2, veh2, 0.0, 10.0, stop=lambda g: g.phase is GuidancePhase.TOUCHDOWN)
    assert g2.phase is GuidancePhase.TOUCHDOWN
    t_refine = next(tr.t_s for tr in g2.transitions if tr.to_phase is GuidancePhase.REFINE)
    assert t - t_refine >= g2.config.refine_settle_s - 1e-9


def test_pad_not_ready_holds_and_never_commands_descent_below_the_hold_height() -> None:
    cfg = GuidanceConfig()
    g = Guidance(cfg)
    veh = Kinematic([0.0, 0.0, -3.0])  # already below the hold height
    g.start_landing()
    _, outs = fly(g, veh, 0.0, 20.0, pad_ready=False)
    assert g.phase is GuidancePhase.HOLD and g.reason.startswith("pad not ready")
    assert all(o.velocity_sp_pad_mps[2] <= 0.0 for o in outs)
    assert -veh.p[2] >= cfg.hold_height_m - 0.2  # climbed back to the hold height
    t, _ = fly(g, veh, 20.0, 1.0, pad_ready=True)
    assert GuidancePhase.ACQUIRE in phases(g)[-2:] or g.phase is GuidancePhase.APPROACH


def test_pad_not_ready_above_the_hold_height_stops_the_descent_where_it_is() -> None:
    g = Guidance()
    veh = Kinematic([0.0, 0.0, -10.0])
    g.start_landing()
    fly(g, veh, 0.0, 2.0)
    h_at = -veh.p[2]
    fly(g, veh, 2.0, 10.0, pad_ready=False)
    assert g.phase is GuidancePhase.HOLD
    assert -veh.p[2] >= h_at - 0.1


def test_session_lost_holds_with_its_own_reason() -> None:
    g = Guidance()
    veh = Kinematic([0.0, 0.0, -8.0])
    g.start_landing()
    fly(g, veh, 0.0, 2.0)
    fly(g, veh, 2.0, 1.0, session_ok=False)
    assert g.phase is GuidancePhase.HOLD
    assert g.reason.startswith("session lost")


def test_pad_wait_timeout_ends_in_the_configured_failsafe() -> None:
    g = Guidance(GuidanceConfig(pad_wait_timeout_s=5.0, failsafe_action=FailsafeAction.CLIMB, failsafe_height_m=12.0))
    veh = Kinematic([0.0, 0.0, -8.0])
    g.start_landing()
    fly(g, veh, 0.0, 10.0, pad_ready=False)
    assert g.phase is GuidancePhase.FAILSAFE
    assert "pad not ready" in (g.failsafe_reason or "")
    fly(g, veh, 10.0, 10.0, pad_ready=False)
    assert -veh.p[2] > 11.5  # climbed to the failsafe height


def test_target_lost_holds_then_climbs_with_bounded_retries_then_fails_safe() -> None:
    cfg = GuidanceConfig(max_reacquire_retries=2, hold_before_climb_s=1.0, reacquire_climb_m=1.0)
    g = Guidance(cfg)
    veh = Kinematic([0.0, 0.0, -6.0])
    g.start_landing()
    fly(g, veh, 0.0, 1.0)
    assert g.phase is GuidancePhase.APPROACH
    fly(g, veh, 1.0, 30.0, visible=lambda t, p: False, t_last_fix=1.0)
    seq = phases(g)
    assert seq.count(GuidancePhase.CLIMB) == 2
    assert seq[-1] is GuidancePhase.FAILSAFE
    assert "not re-acquired after 2 climbs" in (g.failsafe_reason or "")
    hold = next(tr for tr in g.transitions if tr.to_phase is GuidancePhase.HOLD)
    assert "target lost" in hold.reason


def test_target_reacquired_during_the_climb_resumes_the_approach() -> None:
    g = Guidance(GuidanceConfig(hold_before_climb_s=1.0))
    veh = Kinematic([0.0, 0.0, -6.0])
    g.start_landing()
    fly(g, veh, 0.0, 1.0)
    # blind while below 6.5 m
    fly(g, veh, 1.0, 8.0, visible=lambda t, p: -p[2] > 6.5, t_last_fix=1.0,
        stop=lambda g: g.phase is GuidancePhase.APPROACH and len(g.transitions) > 3)
    seq = phases(g)
    assert GuidancePhase.CLIMB in seq
    assert seq[-1] is GuidancePhase.APPROACH
    assert any("re-acquired" in tr.reason for tr in g.transitions)


def test_unhealthy_estimate_stops_the_descent() -> None:
    g = Guidance()
    g.start_landing()
    g.step(0.05, est([0, 0, -8.0]), 8.0, True, True)
    assert g.phase is GuidancePhase.APPROACH
    e = est([0, 0, -8.0], healthy=False, blind_s=0.2)
    out = g.step(0.10, e, 8.0, True, True)
    assert out.velocity_sp_pad_mps[2] <= 0.0
    assert "unhealthy" in out.reason


def test_touchdown_aborts_back_to_refine_when_pushed_off_centre() -> None:
    g, _ = at_touchdown()
    t = 20.0
    for _ in range(8):  # pushed 20 cm off centre for 0.4 s
        out = g.step(t, est([0.2, 0.0, -0.6]), 0.6, True, True)
        t += 0.05
    assert out.phase is GuidancePhase.REFINE
    assert "aborted" in g.transitions[-1].reason


def test_one_sample_of_jitter_does_not_abort_the_touchdown_but_a_jump_does() -> None:
    g, t = at_touchdown()
    for k in range(6):  # centred, with one 15 cm excursion among them
        t += 0.05
        g.step(t, est([0.15 if k == 3 else 0.0, 0.0, -0.6]), 0.6, True, True)
        assert g.phase is GuidancePhase.TOUCHDOWN, g.transitions[-1].reason
    t += 0.05
    out = g.step(t, est([0.3, 0.0, -0.6]), 0.6, True, True)  # beyond twice the abort distance at once
    assert out.phase is GuidancePhase.REFINE and "aborted: 30.0 cm" in g.transitions[-1].reason


def test_a_blind_estimate_grown_uncertain_steers_nothing_and_the_touchdown_goes_on() -> None:
    g, t = at_touchdown()
    # blind 1 s with the dead-reckoned position drifted 10 cm and 8 cm uncertain (both axes)
    out = g.step(t + 0.05, est([0.1, 0.0, -0.5], blind_s=1.0, std_m=0.08), 0.5, True, True)
    assert out.phase is GuidancePhase.TOUCHDOWN  # neither aborted nor paused on the drifted estimate
    assert out.velocity_sp_pad_mps[2] > 0.0 and "without steering" in out.reason
    assert abs(out.velocity_sp_pad_mps[0]) < 1e-9  # no steering towards a centre it cannot know
    out = g.step(t + 0.10, est([0.1, 0.0, -0.2], blind_s=1.05, std_m=0.08), 0.2, True, True)
    assert out.velocity_sp_pad_mps[2] > 0.0 and abs(out.velocity_sp_pad_mps[0]) < 1e-9
    # blind beyond touchdown_blind_max_s it is a lost target, whatever the height
    out = g.step(t + 0.12, est([0.1, 0.0, -0.5], blind_s=3.5, std_m=0.3, healthy=False), 0.5, True, True)
    assert out.phase is GuidancePhase.HOLD and "target lost" in out.reason
    # the same offset on a fresh, certain estimate is steered out
    out = g.step(t + 0.15, est([0.05, 0.0, -0.2], blind_s=0.05), 0.2, True, True)
    assert out.velocity_sp_pad_mps[0] < 0.0


def test_touchdown_pauses_while_off_centre() -> None:
    g, _ = at_touchdown()
    out = g.step(20.0, est([0.04, 0.0, -0.6]), 0.6, True, True)
    assert out.phase is GuidancePhase.TOUCHDOWN
    assert out.velocity_sp_pad_mps[2] == 0.0 and "paused" in out.reason


def test_setpoints_are_rotated_into_the_local_frame_by_the_heading_offset() -> None:
    g = Guidance()
    g.start_landing()
    yaw_pad = 0.3
    offset = 1.2  # local yaw = pad yaw + offset
    out = g.step(0.05, est([1.0, 0.0, -10.0], yaw=yaw_pad), 10.0, True, True, yaw_local_rad=yaw_pad + offset)
    v_pad = out.velocity_sp_pad_mps
    assert v_pad[0] < 0.0 and abs(v_pad[1]) < 1e-9  # towards the centre in P
    c, s = math.cos(offset), math.sin(offset)
    expected = np.array([c * v_pad[0] - s * v_pad[1], s * v_pad[0] + c * v_pad[1], v_pad[2]])
    assert np.allclose(out.velocity_sp_local_ned_mps, expected)
    assert out.yaw_sp_rad is not None and abs(out.yaw_sp_rad - (yaw_pad + offset)) < 1e-9


def test_commanded_hold_stays_until_a_new_command() -> None:
    g = Guidance()
    veh = Kinematic([0.0, 0.0, -2.0])
    g.hold_at(1.0)
    fly(g, veh, 0.0, 10.0)
    assert g.phase is GuidancePhase.HOLD and g._hold_cause is HoldCause.COMMANDED
    assert abs(-veh.p[2] - 1.0) < 0.05


def test_every_phase_maps_to_a_protocol_phase() -> None:
    assert {p.vehicle_phase for p in GuidancePhase} <= set(VehiclePhase)


def test_config_rejects_limits_beyond_the_paper_and_names_the_field() -> None:
    with pytest.raises(GuidanceConfigError, match="max_climb_mps"):
        GuidanceConfig(max_climb_mps=2.0)
    with pytest.raises(GuidanceConfigError, match="refine_hover_height_m"):
        GuidanceConfig(refine_hover_height_m=1.5)
    with pytest.raises(GuidanceConfigError, match="hold_height_m"):
        GuidanceConfig(hold_height_m=-1.0)


def test_a_paused_hover_just_above_the_ground_is_not_taken_for_a_landing() -> None:
    g, _ = at_touchdown()
    h = GROUND_M + g.config.touchdown_commit_m + 0.01
    for k in range(40):  # 2 s hovering 3 cm off centre, still
        out = g.step(20.0 + k * DT_S, est([0.03, 0.0, -h]), h, True, True)
        assert out.phase is GuidancePhase.TOUCHDOWN
    with pytest.raises(GuidanceConfigError, match="land_detect_margin_m"):
        GuidanceConfig(land_detect_margin_m=0.2)


def test_blind_liftoff_climbs_vertically_until_a_fix_then_centres() -> None:
    g = Guidance(GuidanceConfig(blind_liftoff_height_m=2.0, takeoff_height_m=6.0))
    g.start_takeoff()
    no_fix = est([0, 0, -GROUND_M], initialised=False, healthy=False, blind_s=math.inf)
    out = g.step(0.05, no_fix, GROUND_M, True, True)
    assert out.velocity_sp_pad_mps[2] < 0.0 and np.allclose(out.velocity_sp_pad_mps[:2], 0.0)
    assert "no fix yet" in out.reason
    out = g.step(0.10, est([0, 0, -2.0], initialised=False, healthy=False, blind_s=math.inf), 2.0, True, True)
    assert abs(out.velocity_sp_pad_mps[2]) < 1e-9  # holds at the blind height
    out = g.step(0.15, est([0.3, 0, -2.0]), 2.0, True, True)
    assert out.velocity_sp_pad_mps[0] < 0.0 and out.velocity_sp_pad_mps[2] < 0.0  # centring, climbing on


def test_blind_liftoff_without_a_fix_ends_in_failsafe() -> None:
    g = Guidance(GuidanceConfig(blind_liftoff_height_m=2.0, acquire_timeout_s=3.0))
    g.start_takeoff()
    search_s = 3.0 + 2.0 / g.config.max_climb_mps  # the climb to the search height, then the acquire timeout
    k = 1
    while k * DT_S < search_s - 0.1:
        g.step(k * DT_S, est([0, 0, -2.0], initialised=False, healthy=False, blind_s=math.inf), 2.0, True, True)
        k += 1
    assert g.phase is GuidancePhase.TAKEOFF  # still searching
    for _ in range(10):
        g.step(k * DT_S, est([0, 0, -2.0], initialised=False, healthy=False, blind_s=math.inf), 2.0, True, True)
        k += 1
    assert g.phase is GuidancePhase.FAILSAFE and "no fix" in (g.failsafe_reason or "")


def test_repeated_touchdown_aborts_end_in_failsafe() -> None:
    g = Guidance(GuidanceConfig(max_touchdown_aborts=2))
    g.start_landing()
    t = 0.0
    for _ in range(3):
        veh = Kinematic([0.0, 0.0, -0.8])
        t, _ = fly(g, veh, t, 10.0, stop=lambda g: g.phase is GuidancePhase.TOUCHDOWN)
        assert g.phase is GuidancePhase.TOUCHDOWN
        for _ in range(8):  # a gust throws it off centre for 0.4 s
            t += 0.05
            g.step(t, est([0.2, 0.0, -0.6]), 0.6, True, True)
            if g.phase is not GuidancePhase.TOUCHDOWN:
                break
    assert g.phase is GuidancePhase.FAILSAFE
    assert "aborted 3 times" in (g.failsafe_reason or "")


def test_a_landing_that_never_completes_ends_in_failsafe_after_the_timeout() -> None:
    g = Guidance(GuidanceConfig(landing_timeout_s=20.0, hold_before_climb_s=100.0))
    veh = Kinematic([0.0, 0.0, -25.0])
    g.start_landing()
    fly(g, veh, 0.0, 1.0)
    # the pad flickers out of view for ever: lost, re-acquired, lost ... never lands
    fly(g, veh, 1.0, 30.0, visible=lambda t, p: int(t) % 3 == 0)
    assert g.phase is GuidancePhase.FAILSAFE
    assert "not completed within 20 s" in (g.failsafe_reason or "")


def test_a_target_lost_on_the_way_up_resumes_the_takeoff_not_a_landing() -> None:
    g = Guidance(GuidanceConfig(takeoff_height_m=8.0, target_lost_after_s=1.0))
    g.start_takeoff()
    t = 0.0
    for _ in range(20):  # climbing with fixes
        t += DT_S
        g.step(t, est([0, 0, -1.5], blind_s=0.05, t_s=t), 1.5, True, True)
    assert g.phase is GuidancePhase.TAKEOFF
    for _ in range(40):  # the fixes stop for 2 s at 1.5 m
        t += DT_S
        g.step(t, est([0, 0, -1.5], blind_s=1.5, t_s=t), 1.5, True, True)
    assert g.phase is GuidancePhase.HOLD
    t += DT_S
    g.step(t, est([0, 0, -1.5], blind_s=0.05, t_s=t), 1.5, True, True)
    assert g.phase is GuidancePhase.TAKEOFF, g.transitions[-1]


@pytest.mark.parametrize("ki", [0.0, GuidanceConfig().ki_xy_per_s2])
def test_the_centring_integral_takes_out_an_autopilots_velocity_bias(ki: float) -> None:
    # An autopilot flying 0.3 m/s off every command (PX4 SIH's velocity estimate was 0.1-0.5 m/s off
    # the truth): the P loop alone holds the vehicle bias/kp = 15 cm off centre, REFINE never
    # settles and times out into the failsafe; with the integral the landing completes within 5 cm.
    g = Guidance(GuidanceConfig(ki_xy_per_s2=ki))
    veh = Kinematic([0.0, 0.0, -4.0], bias_mps=(0.3, 0.0, 0.0))
    g.start_landing()
    _, outs = fly(g, veh, 0.0, 40.0, stop=lambda g: g.phase is GuidancePhase.LANDED)
    if ki == 0.0:
        assert g.phase is GuidancePhase.FAILSAFE and "refine" in g.failsafe_reason
        assert abs(veh.p[0] - 0.3 / g.config.kp_xy_per_s) < 0.01
    else:
        assert g.phase is GuidancePhase.LANDED
        assert np.hypot(*veh.p[:2]) < 0.05
        assert max(np.hypot(*o.velocity_sp_pad_mps[:2]) for o in outs) <= g.config.max_speed_xy_mps + 1e-9


def test_the_centring_integral_does_not_wind_up_on_the_ground() -> None:
    # standing 5 cm off centre before a takeoff: nothing may build up until the vehicle is in free flight
    g = Guidance(GuidanceConfig(takeoff_height_m=5.0))
    g.start_takeoff()
    for k in range(200):  # 10 s on the ground (the estimate healthy, the vehicle cannot move)
        g.step(k * DT_S, est([0.05, 0.0, -GROUND_M]), GROUND_M, True, True)
    assert np.allclose(g._i_xy.value, 0.0)


def test_the_learnt_bias_compensation_is_kept_while_blind() -> None:
    # the same biased autopilot: once the integral has learnt the bias, losing the target (a hold,
    # then a climb) must not let the vehicle drift away at the bias: it keeps being compensated
    g = Guidance()
    veh = Kinematic([0.0, 0.0, -12.0], bias_mps=(0.3, 0.0, 0.0))
    g.start_landing()
    t, _ = fly(g, veh, 0.0, 6.0)
    assert g.phase is GuidancePhase.APPROACH
    p0 = veh.p.copy()
    t, _ = fly(g, veh, t, 6.0, visible=lambda t, p: False, t_last_fix=t)
    assert g.phase in (GuidancePhase.HOLD, GuidancePhase.CLIMB)
    assert np.hypot(*(veh.p[:2] - p0[:2])) < 0.3  # 6 s at 0.3 m/s would be 1.8 m


def test_a_takeoff_handed_over_in_the_air_without_the_target_holds_and_climbs_to_find_it() -> None:
    # PX4's AUTO.TAKEOFF has lifted the vehicle to 1.2 m and the plate went out of view before tland
    # took over: not "waiting on the ground for an estimate" (a hover at 1.2 m until the blind limit),
    # but the target-lost rule of a takeoff: hold, then climb to re-acquire
    g = Guidance(GuidanceConfig(takeoff_height_m=5.0))
    veh = Kinematic([0.6, 0.0, -1.2])
    t, _ = fly(g, veh, 0.0, 1.0, t_last_fix=-3.0, visible=lambda t, p: False)
    g.start_takeoff()
    t, _ = fly(g, veh, t, 8.0, visible=lambda t, p: False, t_last_fix=-3.0)
    assert phases(g)[:3] == [GuidancePhase.TAKEOFF, GuidancePhase.HOLD, GuidancePhase.CLIMB]
    assert "target lost during takeoff" in g.transitions[1].reason
    assert -veh.p[2] > 1.5


def test_a_takeoff_handed_over_in_the_air_with_no_fix_ever_never_descends() -> None:
    g = Guidance(GuidanceConfig(takeoff_height_m=5.0))
    g.start_takeoff()
    outs = [g.step(k * DT_S, est([0, 0, -1.0], initialised=False, healthy=False, blind_s=math.inf), 1.0, True, True)
            for k in range(1, 300)]
    assert all(o.velocity_sp_pad_mps[2] <= 0.0 for o in outs)
    assert g.phase is GuidancePhase.FAILSAFE and "no fix within" in g.failsafe_reason


@pytest.mark.parametrize("ff", [0.0, GuidanceConfig().autopilot_velocity_ff])
def test_the_autopilots_measured_velocity_error_is_fed_forward(ff: float) -> None:
    # PX4 SIH's velocity estimate wandered 0.2-0.7 m/s off the truth for seconds at a time: an
    # autopilot that believes it flies the command (its LOCAL_POSITION_NED velocity = the setpoint)
    # while it flies 0.5 m/s * sin(2 pi t / 6 s) off it. The P loop (2/s) and the integral alone
    # leave the vehicle up to ~0.25 m off centre at the refine height; with the difference between
    # the autopilot's velocity and tland's fed forward it stays within a few centimetres.
    cfg = GuidanceConfig(autopilot_velocity_ff=ff, refine_timeout_s=200.0, landing_timeout_s=300.0)
    g = Guidance(cfg)
    g.hold_at(0.8)
    veh = Kinematic([0.0, 0.0, -0.8])
    worst = 0.0
    t = 0.0
    while t < 30.0:
        t += DT_S
        veh.bias = np.array([0.5 * math.sin(2 * math.pi * t / 6.0), 0.3 * math.cos(2 * math.pi * t / 9.0), 0.0])
        out = g.step(t, est(veh.p, veh.v, t_s=t), -veh.p[2], True, True,
                     yaw_local_rad=0.0, autopilot_velocity_local_mps=veh.v - veh.bias)
        veh.apply(out)
        if t > 5.0:
            worst = max(worst, float(np.hypot(*veh.p[:2])))
    if ff == 0.0:
        assert worst > 0.15
    else:
        assert worst < 0.06
        assert g.phase is GuidancePhase.HOLD  # the compensation moved nothing else


def test_the_velocity_error_is_not_fed_forward_standing_or_from_a_stale_estimate() -> None:
    g = Guidance(GuidanceConfig(takeoff_height_m=5.0))
    g.start_takeoff()
    # on the ground the autopilot's estimate reads 0.5 m/s: nothing may be commanded for it
    for k in range(40):
        out = g.step(k * DT_S, est([0.0, 0.0, -GROUND_M]), GROUND_M, True, True,
                     yaw_local_rad=0.0, autopilot_velocity_local_mps=np.array([0.5, 0.0, 0.0]))
    assert np.allclose(out.velocity_sp_pad_mps[:2], 0.0)
    # airborne with a blind estimate: the error is not measured against it
    g2 = Guidance()
    g2.hold_at(3.0)
    for k in range(40):
        out = g2.step(k * DT_S, est([0.0, 0.0, -3.0], blind_s=2.0, healthy=False), 3.0, True, True,
                      yaw_local_rad=0.0, autopilot_velocity_local_mps=np.array([0.5, 0.0, 0.0]))
    assert np.allclose(g2._ap_err.value(40 * DT_S), 0.0)


def test_refine_settles_on_a_hover_that_jitters_about_the_centre() -> None:
    # PX4 SIH's vehicle jittered a few centimetres about wherever it was held: a settle that any one
    # sample outside 5 cm resets never came (refine timed out after 30 s, measured); on the mean
    # over the settle window it does, and the landing completes
    g = Guidance()
    veh = Kinematic([0.0, 0.0, -0.9])
    g.start_landing()
    t = 0.0
    while t < 40.0 and g.phase is not GuidancePhase.LANDED:
        t += DT_S
        veh.bias = np.array([0.14 * math.sin(2 * math.pi * t / 1.3), 0.12 * math.cos(2 * math.pi * t / 1.7), 0.0])
        veh.apply(g.step(t, est(veh.p, veh.v, t_s=t), -veh.p[2], True, True))
    assert GuidancePhase.TOUCHDOWN in phases(g), g.transitions
    assert "on average" in next(tr.reason for tr in g.transitions if tr.to_phase is GuidancePhase.TOUCHDOWN)
    assert g.phase is GuidancePhase.LANDED, g.transitions[-1]


def test_refine_does_not_settle_while_the_vehicle_swings_wide() -> None:
    # mean near the centre, but swinging 15 cm each way: not centred
    g = Guidance(GuidanceConfig(refine_timeout_s=10.0))
    g.start_landing()
    t = 0.0
    while t < 12.0:
        t += DT_S
        p = [0.15 * math.sin(2 * math.pi * t / 2.0), 0.0, -0.8]
        g.step(t, est(p, (0.0, 0.0, 0.0), t_s=t), 0.8, True, True)
    assert GuidancePhase.TOUCHDOWN not in phases(g)
    assert g.phase is GuidancePhase.FAILSAFE and "refine" in g.failsafe_reason
