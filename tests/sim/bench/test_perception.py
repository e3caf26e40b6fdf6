"""The perception benchmark's landing profile and its bookkeeping (not its timings)."""

from __future__ import annotations

from onboard.guidance.machine import GuidanceConfig
from sim.bench.perception import FRAME_RATE_HZ, bench_landing, landing_heights


def test_a_landing_descends_through_every_mode_as_the_guidance_flies_it():
    g = GuidanceConfig()
    h = landing_heights(g)
    assert h[0] == g.takeoff_height_m
    assert all(b <= a + 1e-9 for a, b in zip(h, h[1:]))  # never climbs
    assert min(h) > g.ground_height_m + g.touchdown_commit_m - g.touchdown_speed_mps / FRAME_RATE_HZ
    descent_frames = sum(1 for x in h if x > g.refine_height_m)
    expected = (g.takeoff_height_m - g.refine_height_m) / g.max_descent_mps * FRAME_RATE_HZ
    assert abs(descent_frames - expected) <= 1
    hover = sum(1 for x in h if x == g.refine_hover_height_m)
    assert hover >= g.refine_settle_s * FRAME_RATE_HZ
    assert sum(1 for x in h if x >= 4.0) and sum(1 for x in h if 1.0 <= x < 4.0) and sum(1 for x in h if x < 1.0)


def test_bench_landing_times_every_frame_and_finds_the_pad():
    g = GuidanceConfig(takeoff_height_m=4.6, refine_settle_s=0.2)
    r = bench_landing(seed=2, guidance=g)
    n = len(landing_heights(g))
    assert r["frames"] == n
    assert sum(r["frames_per_mode"].values()) == n
    assert all(v > 0 for v in r["frames_per_mode"].values())
    assert r["detected"] >= n - 2
    assert r["cpu_total_ms"] > 0 and r["baseline_cpu_total_ms"] > 0
    assert abs(r["speedup"] - r["baseline_cpu_total_ms"] / r["cpu_total_ms"]) < 1e-9
