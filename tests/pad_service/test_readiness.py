"""Readiness never claims READY on a marker below contrast, a latched fault or stale data."""

from __future__ import annotations

import math
import random

from hypothesis import given, settings
from hypothesis import strategies as st

from pad_service.readiness import (
    ETA_TAU_S,
    MarkerSample,
    ReadinessConfig,
    ReadinessInputs,
    ReadinessMemory,
    ReadinessTracker,
    assess,
    smooth_eta,
)
from protocol.messages import PadState, Polarity

CFG = ReadinessConfig(contrast_target_k=8.0, tolerance_k=1.0, hold_s=3.0, stale_after_s=1.0)
BG_C = 15.0
DT_S = 0.5


def snap(t_s, faces, *, age_s=0.1, bg=BG_C, faults=(), marker_faults=None, heating=True, polarity=Polarity.HOT,
         supply_w=None, fw_w=None):
    marker_faults = marker_faults or {}
    return ReadinessInputs(
        t_s=t_s, data_age_s=age_s, heating_on=heating, background_temp_c=bg, faults=tuple(faults),
        markers=tuple(MarkerSample(marker_id=i, polarity=polarity, face_temp_c=f, faults=tuple(marker_faults.get(i, ())))
                      for i, f in enumerate(faces)),
        supply_power_w=supply_w, firmware_power_w=fw_w)


def run(trace):
    tr = ReadinessTracker(CFG)
    return [tr.update(s) for s in trace]


def test_warm_markers_become_ready_only_after_the_hold_time():
    out = run([snap(i * DT_S, [BG_C + 8.2] * 4) for i in range(10)])
    states = [r.state for r in out]
    first_ready = states.index(PadState.READY)
    assert first_ready * DT_S >= CFG.hold_s
    assert all(s is PadState.WARMING for s in states[:first_ready])
    assert out[0].time_to_ready_s == CFG.hold_s


def test_warming_estimates_time_to_ready_from_the_contrast_rate():
    rate_k_per_s = 0.1
    out = run([snap(i * DT_S, [BG_C + 1.0 + rate_k_per_s * i * DT_S] * 4) for i in range(20)])
    last = out[-1]
    assert last.state is PadState.WARMING
    contrast = 1.0 + rate_k_per_s * 19 * DT_S
    expected = (CFG.contrast_target_k - CFG.tolerance_k + CFG.hysteresis_k - contrast) / rate_k_per_s + CFG.hold_s
    assert abs(last.time_to_ready_s - expected) < 0.5


def test_cold_polarity_counts_contrast_below_the_background():
    out = run([snap(i * DT_S, [BG_C - 8.0] * 4, polarity=Polarity.COLD) for i in range(10)])
    assert out[-1].state is PadState.READY
    out = run([snap(i * DT_S, [BG_C + 8.0] * 4, polarity=Polarity.COLD) for i in range(10)])
    assert out[-1].state is PadState.WARMING


def test_losing_contrast_after_ready_is_degraded():
    warm = [snap(i * DT_S, [BG_C + 8.0] * 4) for i in range(10)]
    out = run(warm + [snap(5.0 + DT_S, [BG_C + 8.0, BG_C + 3.0, BG_C + 8.0, BG_C + 8.0])])
    assert out[-2].state is PadState.READY
    assert out[-1].state is PadState.DEGRADED
    assert any("marker 1" in r for r in out[-1].reasons)


def test_a_polarity_flip_after_ready_stays_degraded_until_the_new_polarity_is_at_contrast():
    tr = ReadinessTracker(CFG)
    out = [tr.update(snap(i * DT_S, [BG_C + 8.0] * 4)) for i in range(10)]
    assert out[-1].state is PadState.READY
    tr.reset(keep_was_ready=True)  # the ground warmed: the service turns the markers cold
    t0 = 5.0 + DT_S
    cooling = [tr.update(snap(t0 + i * DT_S, [BG_C + 2.0 - 1.5 * i] * 4, polarity=Polarity.COLD)) for i in range(8)]
    assert cooling[0].state is PadState.DEGRADED
    assert any(r.startswith("lost contrast") for r in cooling[0].reasons)
    at = [tr.update(snap(t0 + (8 + i) * DT_S, [BG_C - 8.0] * 4, polarity=Polarity.COLD)) for i in range(10)]
    assert at[0].state is PadState.WARMING  # at contrast, holding
    assert at[-1].state is PadState.READY
    tr.reset()  # a plain reset forgets READY: the next shortfall is a warm-up, not a loss
    assert tr.update(snap(20.0, [BG_C + 2.0] * 4)).state is PadState.WARMING


def test_power_disagreement_is_degraded_with_the_reason():
    out = run([snap(i * DT_S, [BG_C + 8.0] * 4, supply_w=7.5, fw_w=5.0) for i in range(10)])
    assert out[-1].state is PadState.DEGRADED
    assert any("INA226" in r and "2.50 W" in r for r in out[-1].reasons)


def test_stale_data_and_faults_override_everything():
    warm = [snap(i * DT_S, [BG_C + 8.0] * 4) for i in range(10)]
    assert run(warm + [snap(5.5, [BG_C + 8.0] * 4, age_s=1.5)])[-1].state is PadState.STALE
    assert run(warm + [snap(5.5, [BG_C + 8.0] * 4, faults=("watchdog",))])[-1].state is PadState.FAULT
    assert run(warm + [snap(5.5, [BG_C + 8.0] * 4, marker_faults={2: ("thermistor_open",)})])[-1].state is PadState.FAULT
    assert run(warm + [snap(5.5, [BG_C + 8.0] * 4, bg=None)])[-1].state is PadState.DEGRADED
    assert run(warm + [snap(5.5, [BG_C + 8.0] * 4, heating=False)])[-1].state is PadState.OFF


# ---- property: over arbitrary simulated traces ---------------------------------------------

step = st.fixed_dictionaries({
    "faces": st.lists(st.one_of(st.none(), st.floats(-20, 80, allow_nan=False)), min_size=4, max_size=4),
    "age_s": st.one_of(st.none(), st.floats(0, 3)),
    "bg": st.one_of(st.none(), st.floats(-10, 40)),
    "fault": st.sampled_from([(), (), (), ("watchdog",), ("supply_undervoltage",)]),
    "marker_fault": st.sampled_from([{}, {}, {}, {1: ("thermistor_open",)}, {3: ("peltier_open",)}]),
    "dt_s": st.floats(0.05, 2.0),
    "hold": st.booleans(),
})


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(step, min_size=1, max_size=40))
def test_never_ready_below_contrast_with_a_fault_or_stale(trace):
    memory = ReadinessMemory()
    t = 0.0
    at_since: dict[int, float | None] = {i: None for i in range(4)}
    for s in trace:
        t += s["dt_s"]
        faces = s["faces"]
        if s["hold"] and s["bg"] is not None:  # exercise the READY path too: markers right at contrast
            faces = [s["bg"] + 8.0] * 4
        inputs = snap(t, faces, age_s=s["age_s"], bg=s["bg"], faults=s["fault"], marker_faults=s["marker_fault"])
        r, memory = assess(inputs, memory, CFG)
        fresh = s["age_s"] is not None and s["age_s"] <= CFG.stale_after_s
        for i, f in enumerate(faces):
            ok = fresh and f is not None and s["bg"] is not None and not s["marker_fault"].get(i) and \
                CFG.contrast_target_k - CFG.tolerance_k <= f - s["bg"] <= CFG.contrast_target_k + CFG.max_excess_k
            at_since[i] = (at_since[i] if at_since[i] is not None else t) if ok else None
        if r.state is PadState.READY:
            assert fresh, "READY on stale data"
            assert not s["fault"] and not s["marker_fault"], "READY with a latched fault"
            assert s["bg"] is not None
            for i, f in enumerate(faces):
                assert f is not None and f - s["bg"] >= CFG.contrast_target_k - CFG.tolerance_k, "READY below contrast"
                assert t - at_since[i] >= CFG.hold_s - 1e-9, "READY before the hold time"
            assert not r.reasons
        else:
            assert r.reasons, f"{r.state} without a reason"


def test_hysteresis_keeps_a_marker_at_the_edge_from_flapping():
    low_k = CFG.contrast_target_k - CFG.tolerance_k
    # hovering just above the lower edge never enters the band ...
    out = run([snap(i * DT_S, [BG_C + low_k + 0.1] * 4) for i in range(12)])
    assert all(r.state is PadState.WARMING for r in out)
    # ... but once inside, it stays inside down to the edge itself
    inside = [snap(i * DT_S, [BG_C + low_k + 0.5] * 4) for i in range(2)]
    wobble = [snap((i + 2) * DT_S, [BG_C + low_k + (0.05 if i % 2 else 0.4)] * 4) for i in range(10)]
    out = run(inside + wobble)
    assert out[-1].state is PadState.READY
    assert all(r.state in (PadState.WARMING, PadState.READY) for r in out)


def test_more_contrast_than_asked_still_counts():
    # a cold channel over 50 C ground, passively at 35 C air: -15 K against an 8 K target
    out = run([snap(i * DT_S, [50.0 - 15.0] * 4, bg=50.0, polarity=Polarity.COLD) for i in range(10)])
    assert out[-1].state is PadState.READY


def test_a_marker_stuck_short_of_contrast_is_degraded_without_flapping():
    import random
    rng = random.Random(4)
    cfg = ReadinessConfig(converge_timeout_s=20.0)
    tr = ReadinessTracker(cfg)
    states = [tr.update(snap(i * DT_S, [BG_C + 5.0 + rng.gauss(0, 0.05)] * 4)).state for i in range(200)]
    first = states.index(PadState.DEGRADED)
    assert first * DT_S >= cfg.converge_timeout_s
    assert all(s is PadState.DEGRADED for s in states[first:]), "flapped out of DEGRADED on noise"


# ---- time to ready: a countdown, not a jumping extrapolation (issue 17) -------------------------

def test_time_to_ready_follows_a_sudden_drop_of_the_raw_estimate_smoothly():
    """The issue saw 106 s, then 8 s in the next status: the published figure comes down at most
    by the gain of one step per sample and reaches the raw figure within a few time constants."""
    dt_s = 0.1
    shown = [smooth_eta(None, None, 106.0, 0.0)]
    t = 0.0
    while t < 6 * ETA_TAU_S:
        t += dt_s
        shown.append(smooth_eta(shown[-1], t - dt_s, 8.0 - t, t))
    steps = [a - b for a, b in zip(shown, shown[1:])]
    assert shown[0] == 106.0
    assert max(steps) < 106.0 * (1 - math.exp(-dt_s / ETA_TAU_S)) + dt_s + 1e-9, "a jump, not a countdown"
    assert all(s >= 0 for s in steps), "the figure went up"
    assert abs(shown[-1] - max(0.0, 8.0 - t)) < 0.5


def test_time_to_ready_never_goes_up_while_the_raw_estimate_wobbles():
    rng = random.Random(17)
    dt_s = 0.5
    prev, t = None, 0.0
    shown = []
    for i in range(100):
        raw = max(0.0, 60.0 - t) * (1 + rng.uniform(-0.2, 0.2))  # +-20 %: below the setback margin
        prev = smooth_eta(prev, t - dt_s if i else None, raw, t)
        shown.append(prev)
        t += dt_s
    assert all(b <= a + 1e-9 for a, b in zip(shown, shown[1:])), "the time to ready went up"


def test_a_setback_restarts_the_countdown_once():
    assert smooth_eta(20.0, 0.0, 60.0, 1.0) == 60.0  # e.g. the budget was cut: say so
    assert smooth_eta(20.0, 0.0, 25.0, 1.0) == 19.0  # a little slower than thought: keep counting down
    assert smooth_eta(5.0, 0.0, None, 1.0) is None


def test_a_noisy_warm_up_publishes_a_falling_time_to_ready():
    """The drive ramps up first (contrast A (1 - exp(-t / tau))^2), and the face sensors read with
    noise (seeded, 0.03 K): the raw extrapolation wobbles up and down; the published figure only
    falls, and still reaches the end of the warm-up with it."""
    rng = random.Random(17)
    asymptote_k, tau_s, noise_k = 8.6, 4.0, 0.03
    trace = [snap(i * DT_S, [BG_C + asymptote_k * (1 - math.exp(-i * DT_S / tau_s)) ** 2 + rng.gauss(0.0, noise_k)] * 4)
             for i in range(80)]
    out = run(trace)
    etas = [r.time_to_ready_s for r in out if r.time_to_ready_s is not None]
    assert len(etas) > 10
    assert all(b <= a + 1e-9 for a, b in zip(etas, etas[1:])), etas
    assert out[-1].state is PadState.READY and etas[-1] < 1.0


def test_a_face_a_hair_below_the_ground_is_not_minus_zero_in_the_reasons():
    # at the start of a warm-up the faces read a few hundredths below the ground: "-0.0 K" read as a fault
    out = run([snap(0.0, [BG_C - 0.04] * 4)])
    assert out[0].state is PadState.WARMING
    assert out[0].reasons and not any("-0.0" in r for r in out[0].reasons), out[0].reasons
    assert any("contrast 0.0 K below target" in r for r in out[0].reasons), out[0].reasons
