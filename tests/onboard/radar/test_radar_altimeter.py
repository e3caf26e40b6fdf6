"""The altimeter on a downward-looking sensor: range scale from the .cfg, one fused height,
3-D clusters, normalised profile threshold. Streams built from the documented layout."""

from __future__ import annotations

import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from onboard.radar import (
    AltimeterConfig,
    EncodePoint,
    FrameSpec,
    FrameStream,
    HeightSource,
    RadarAltimeter,
    RadarConfigError,
    ReadingStatus,
    SdkFormat,
    altimeter_config_from_cfg,
    encode_frame,
    estimate_from_profile,
    parse_frame,
    parse_profile,
    point_candidates,
    range_scale_m,
)

SEED = 21
C_MPS = 299_792_458.0
DATA = Path(__file__).resolve().parents[2] / "data" / "radar"
CFG_1443 = DATA / "iwr1443_altimeter.cfg"
BIN_1443_M = 0.0235  # the issue's IWR1443 recording: range / rangeIdx of its points
FRAME_DT_S = 0.1


def profile_line(slope=70, samples=240, rate=4884, adc_start=7, ramp=57.14, start=77):
    return f"profileCfg 0 {start} 429 {adc_start} {ramp} 0 0 {slope} 1 {samples} {rate} 0 0 30"


def log_profile(n_bins: int, bin_m: float, returns: list[tuple[float, float]], rng: np.random.Generator,
                floor: float = 3000.0, noise: float = 40.0, width_bins: float = 1.2, scale: float = 1.0,
                bias_m: float = 0.0) -> np.ndarray:
    """A range profile in log counts: noisy floor plus a log-parabola (Gaussian in power) per (range, strength);
    the peaks sit bias_m beyond the true range (the rangeBias the demo removes from the points only)."""
    k = np.arange(n_bins, dtype=np.float64)
    p = floor + noise * rng.standard_normal(n_bins)
    for r_m, strength in returns:
        p = np.maximum(p, floor + strength - strength * ((k - (r_m + bias_m) / bin_m) / (2 * width_bins)) ** 2)
    return np.clip(p * scale, 0, 65535).astype(np.uint16)


# ---------------------------------------------------------------- range scale from the configuration
def test_range_scale_from_the_demo_cfg_file():
    prof = parse_profile(CFG_1443)
    assert prof.adc_samples == 240 and prof.range_fft_len == 256  # next power of two, as the demo's FFT
    assert prof.range_resolution_m == pytest.approx(C_MPS * 4884e3 / (2 * 70e12 * 240))
    assert prof.range_bin_m == pytest.approx(C_MPS * 4884e3 / (2 * 70e12 * 256))
    assert prof.range_bin_m == pytest.approx(0.04086, abs=1e-5)
    assert prof.frame_period_ms == 100.0
    assert prof.range_bias_m == 0.05
    cfg = altimeter_config_from_cfg(CFG_1443)
    assert cfg.range_bin_m == prof.range_bin_m and cfg.profile_bias_m == 0.05
    assert cfg.max_height_m == pytest.approx(0.95 * 256 * prof.range_bin_m)


def test_a_power_of_two_sample_count_is_its_own_fft_length():
    prof = parse_profile(["frameCfg 0 0 32 0 33.333 1 0", profile_line(slope=29.982, samples=256, rate=10000, ramp=60)])
    assert prof.range_fft_len == 256
    assert prof.range_bin_m == pytest.approx(prof.range_resolution_m)
    assert prof.range_bin_m == pytest.approx(C_MPS * 10e6 / (2 * 29.982e12 * 256))


@pytest.mark.parametrize("lines, expected", [
    (["sensorStop", "profileCfg 0 77 429 7 57.14 0 0 fast 1 240 4884 0 0 30"],
     "line 2 (profileCfg): freqSlopeConst must be a number, got 'fast'"),
    (["profileCfg 0 77 429 7 57.14 0 0 70 1 240.5 4884 0 0 30"], "numAdcSamples must be an integer"),
    (["profileCfg 0 77 429 7 57.14 0 0 70 1 240"], "line 1 (profileCfg): needs 14 fields"),
    (["% no profile", "frameCfg 0 2 16 0 100 1 0"], "no profileCfg line"),
    ([profile_line(), "compRangeBiasAndRxChanPhase 5 1 0"], "line 2 (compRangeBiasAndRxChanPhase): rangeBias must be"),
    ([profile_line(slope=-70)], "freqSlopeConst must be > 0"),
    ([profile_line(start=77000)], "startFreq must be in GHz"),
    ([profile_line(ramp=40)], "sampling ends after the ramp"),
    ([profile_line(), "frameCfg 0 2 16 0 zero 1 0"], "line 2 (frameCfg): framePeriodicity must be a number"),
    ([profile_line(), profile_line(slope=35).replace("profileCfg 0", "profileCfg 1")],
     "a second profile with range bin"),
])
def test_a_cfg_it_cannot_interpret_is_refused_naming_line_and_field(lines, expected):
    with pytest.raises(RadarConfigError, match="cfg_test") as exc:
        parse_profile(lines, name="cfg_test")
    assert expected in str(exc.value)


def test_a_missing_cfg_file_is_a_config_error(tmp_path):
    with pytest.raises(RadarConfigError, match="cannot read"):
        parse_profile(tmp_path / "none.cfg")


# ---------------------------------------------------------------- range/rangeIdx cross-check
def ground_v1(h_m: float, n: int, rng: np.random.Generator, bin_m: float, frame: int,
              profile: np.ndarray | None = None) -> bytes:
    pts = [EncodePoint(x_m=0.05 * rng.standard_normal(), y_m=h_m + 0.005 * rng.standard_normal(),
                       z_m=0.05 * rng.standard_normal()) for _ in range(n)]
    return encode_frame(FrameSpec(frame_number=frame, points=pts, range_bin_m=bin_m, q_format=12,
                                  range_profile=profile))


def test_points_contradicting_the_configured_bin_are_a_counted_scale_fault():
    rng = np.random.default_rng(SEED)
    frame = parse_frame(ground_v1(0.785, 4, rng, BIN_1443_M, 1))
    wrong = RadarAltimeter(AltimeterConfig())  # the old fixed 0.044 m default
    r = wrong.update(frame, 0.0)
    assert r.status is ReadingStatus.SCALE_FAULT and not r.valid
    assert re.search(r"points give 0\.023[45] m per range bin, configured 0\.0440 m", r.reason)
    assert wrong.counters.scale_faults == 1 and wrong.counters.valid == 0
    right = RadarAltimeter(AltimeterConfig(range_bin_m=BIN_1443_M))
    r = right.update(frame, 0.0)
    assert r.status is ReadingStatus.OK and r.height_m == pytest.approx(0.785, abs=0.01)


def test_issue_21_stream_never_alternates_between_points_and_profile_heights():
    """IWR1443 case: 0.0235 m bins read with 0.044 m: the profile read 1.88x the points."""
    rng = np.random.default_rng(SEED)
    h = 0.785
    data = b""
    for i in range(30):
        prof = log_profile(256, BIN_1443_M, [(h, 1500.0)], rng, bias_m=0.05)
        data += ground_v1(h, 3 if i % 2 else 0, rng, BIN_1443_M, i, profile=prof)  # points only every other frame
    frames = FrameStream().feed(data)
    assert len(frames) == 30
    # the wrong scale, and no rangeIdx to check it with (an SDK 3.x sensor): disagreement, never OK
    blind = RadarAltimeter(AltimeterConfig(scale_min_idx=10_000))
    readings = [blind.update(f, i * FRAME_DT_S) for i, f in enumerate(frames)]
    both = [r for r, f in zip(readings, frames) if f.points is not None and len(f.points)]
    assert all(r.status is ReadingStatus.DISAGREE and not r.valid for r in both)
    assert blind.counters.disagreements == 15
    assert both[0].profile_m == pytest.approx((h + 0.05) * 0.044 / BIN_1443_M, rel=0.03)  # the 1.88x of the issue
    valid = [r.height_m for r in readings if r.valid]
    assert max(valid) - min(valid) < 0.05  # profile-only frames after the first: no jump back and forth
    # the configured scale: one height, every frame
    alt = RadarAltimeter(altimeter_config_from_cfg(CFG_1443, range_bin_m=BIN_1443_M))
    readings = [alt.update(f, i * FRAME_DT_S) for i, f in enumerate(frames)]
    assert all(r.valid for r in readings)
    hs = np.array([r.height_m for r in readings])
    assert np.all(np.abs(hs - h) < 0.015)
    assert alt.counters.disagreements == 0 and alt.counters.fused == 15
    assert {r.source for r in readings} == {HeightSource.FUSED, HeightSource.RANGE_PROFILE}


# ---------------------------------------------------------------- clusters in 3-D
def test_two_returns_at_one_range_on_opposite_sides_are_not_a_cluster():
    """The issue's room: x = -0.96 and +0.69 m at 4.41 m counted as the ground; the main return at 0.785 m."""
    far = [EncodePoint(x_m=-0.96, y_m=math.sqrt(4.41**2 - 0.96**2), z_m=0.0, snr_db=12.0),
           EncodePoint(x_m=0.69, y_m=math.sqrt(4.41**2 - 0.69**2), z_m=0.0, snr_db=12.0)]
    near = [EncodePoint(x_m=0.02, y_m=0.785, z_m=0.0, snr_db=31.0)]
    alt = RadarAltimeter()
    r = alt.update(parse_frame(encode_frame(FrameSpec(frame_number=1, fmt=SdkFormat.V3, points=far))), 0.0)
    assert r.status is ReadingStatus.NO_RETURN
    r = alt.update(parse_frame(encode_frame(FrameSpec(frame_number=2, fmt=SdkFormat.V3, points=far + near))), 0.1)
    assert r.valid and r.height_m == pytest.approx(0.785, abs=0.005)


def test_a_lone_point_is_the_ground_only_with_a_high_snr():
    def one(snr_db):
        pts = [EncodePoint(x_m=0.0, y_m=2.0, z_m=0.05, snr_db=snr_db)]
        return RadarAltimeter().update(parse_frame(encode_frame(FrameSpec(frame_number=1, fmt=SdkFormat.V3, points=pts))), 0.0)

    assert one(30.0).valid and one(30.0).height_m == pytest.approx(2.0, abs=0.01)
    assert one(12.0).status is ReadingStatus.NO_RETURN


# ---------------------------------------------------------------- profile normalisation
@pytest.mark.parametrize("scale", [1.0, 0.1, 0.5])
def test_profile_threshold_means_the_same_on_every_magnitude_scale(scale):
    """SDKs and platforms differ ~10x in range-profile magnitude: the threshold is in noise sigmas."""
    bin_m = 0.04
    cfg = AltimeterConfig(range_bin_m=bin_m)
    strong = log_profile(256, bin_m, [(3.0, 1200.0)], np.random.default_rng(SEED), scale=scale)
    weak = log_profile(256, bin_m, [(3.0, 120.0)], np.random.default_rng(SEED), scale=scale)  # 3 noise sigmas
    r = RadarAltimeter(cfg).update(parse_frame(encode_frame(FrameSpec(frame_number=1, range_profile=strong))), 0.0)
    assert r.valid and r.source is HeightSource.RANGE_PROFILE and r.height_m == pytest.approx(3.0, abs=0.01)
    r = RadarAltimeter(cfg).update(parse_frame(encode_frame(FrameSpec(frame_number=1, range_profile=weak))), 0.0)
    assert r.status is ReadingStatus.NO_RETURN


# ---------------------------------------------------------------- a downward-looking descent
GEAR_RANGE_M = 0.22
GEAR_X_M = 0.16


def descent_stream(rng: np.random.Generator, bin_m: float, n_frames: int = 60, h0_m: float = 4.0,
                   h1_m: float = 0.6, rain_per_frame: float = 3.0, bias_m: float = 0.05) -> tuple[bytes, np.ndarray]:
    """SDK 3.x frames: ground (points + profile), landing gear near the sensor, rain in the beam."""
    truth = np.linspace(h0_m, h1_m, n_frames)
    out = b""
    for i, h in enumerate(truth):
        pts = []
        for _ in range(int(rng.integers(2, 6))):  # ground, within 4.6 deg of the vertical
            rho, az = 0.08 * h * math.sqrt(rng.uniform()), rng.uniform(0, 2 * math.pi)
            pts.append(EncodePoint(x_m=rho * math.cos(az), y_m=h + 0.01 * rng.standard_normal(), z_m=rho * math.sin(az),
                                   snr_db=float(rng.uniform(15, 30)), velocity_mps=0.0))
        for side in (-1.0, 1.0):  # the legs: close, outside the cone
            pts.append(EncodePoint(x_m=side * GEAR_X_M, y_m=math.sqrt(GEAR_RANGE_M**2 - GEAR_X_M**2), z_m=0.0,
                                   snr_db=35.0))
        for _ in range(int(rng.poisson(rain_per_frame))):  # drops anywhere between the sensor and the ground
            r_m = rng.uniform(0.3, h)
            off, az = rng.uniform(0, math.radians(30)), rng.uniform(0, 2 * math.pi)
            pts.append(EncodePoint(x_m=r_m * math.sin(off) * math.cos(az), y_m=r_m * math.cos(off),
                                   z_m=r_m * math.sin(off) * math.sin(az), snr_db=float(rng.uniform(3, 12)),
                                   velocity_mps=float(rng.uniform(4, 9))))
        prof = log_profile(256, bin_m, [(GEAR_RANGE_M, 2500.0), (h, 1500.0)], rng, bias_m=bias_m)
        out += encode_frame(FrameSpec(frame_number=i, fmt=SdkFormat.V3, points=pts, range_profile=prof))
    return out, truth


def feed_in_chunks(data: bytes, rng: np.random.Generator) -> list:
    stream, frames, pos = FrameStream(), [], 0
    while pos < len(data):
        n = int(rng.integers(1, 700))
        frames += stream.feed(data[pos:pos + n])
        pos += n
    return frames


def test_descent_with_landing_gear_and_rain_gives_one_height_per_frame():
    rng = np.random.default_rng(SEED)
    cfg = altimeter_config_from_cfg(CFG_1443, blank_m=0.35)
    data, truth = descent_stream(rng, cfg.range_bin_m)
    frames = feed_in_chunks(data, rng)
    assert [f.frame_number for f in frames] == list(range(len(truth)))
    alt = RadarAltimeter(cfg)
    readings = [alt.update(f, i * FRAME_DT_S) for i, f in enumerate(frames)]
    assert all(r.valid for r in readings), [r.reason for r in readings if not r.valid][:3]
    err = np.array([r.height_m for r in readings]) - truth
    assert np.max(np.abs(err)) < 0.03
    assert abs(np.mean(err)) < 0.005  # the .cfg's rangeBias taken off the profile (+0.029 m without)
    assert alt.counters.disagreements == 0 and alt.counters.fused == len(truth)
    assert all(r.disagreement_sigma is not None and r.disagreement_sigma <= cfg.gate_sigma for r in readings)


def test_landing_gear_in_the_profile_without_blanking_is_reported_not_passed():
    rng = np.random.default_rng(SEED)
    cfg = altimeter_config_from_cfg(CFG_1443)  # blank_m 0: the gear's strong return is the profile peak
    data, truth = descent_stream(rng, cfg.range_bin_m, n_frames=20, rain_per_frame=0.0)
    alt = RadarAltimeter(cfg)
    readings = [alt.update(f, i * FRAME_DT_S) for i, f in enumerate(FrameStream().feed(data))]
    assert len(readings) == 20
    assert all(r.status is ReadingStatus.DISAGREE and not r.valid for r in readings)
    assert alt.counters.disagreements == 20
    assert all(r.profile_m == pytest.approx(GEAR_RANGE_M, abs=cfg.range_bin_m) for r in readings)
    assert all(r.points_m == pytest.approx(h, abs=0.03) for r, h in zip(readings, truth))


# ---------------------------------------------------------------- real device output
REC_1443 = DATA / "iwr1443_sdk2.1_room.dat"  # see tests/data/radar/README.md for its source
REC_1443_CFG = DATA / "iwr1443_sdk2.1_room.cfg"


def test_iwr1443_sdk21_recording_decodes_every_frame():
    data = REC_1443.read_bytes()
    stream = FrameStream()
    frames = stream.feed(data)
    assert data.count(bytes((2, 1, 4, 3, 6, 5, 8, 7))) == 44 and len(frames) == 44
    assert [f.frame_number for f in frames] == list(range(1412, 1456))
    assert stream.counters.corrupt == 0 and stream.counters.truncated == 0
    assert stream.counters.discarded_bytes == 280  # the capture starts inside a frame
    f = frames[0]
    assert f.header.version == 0x02010004 and f.header.platform == 0xA1443 and f.header.fmt is SdkFormat.V1
    assert f.unknown_tlvs == (6,) and len(f.range_profile) == 256
    counts = [len(f.points) for f in frames]
    assert counts[:6] == [10, 11, 10, 12, 13, 14] and sum(counts) == 508 and min(counts) == 9 and max(counts) == 15
    assert all(f.header.num_detected == len(f.points) for f in frames)


def test_iwr1443_sdk21_recording_range_scale_matches_its_cfg_and_not_the_default():
    frames = FrameStream().feed(REC_1443.read_bytes())
    cfg = altimeter_config_from_cfg(REC_1443_CFG)
    assert cfg.range_bin_m == pytest.approx(0.040853, abs=1e-6)
    scales = np.array([range_scale_m(f, cfg) for f in frames])
    assert np.all(np.abs(scales / cfg.range_bin_m - 1) < 0.003)
    alt = RadarAltimeter(AltimeterConfig())  # the old fixed 0.044 m: every frame refused
    assert all(alt.update(f, i * FRAME_DT_S).status is ReadingStatus.SCALE_FAULT for i, f in enumerate(frames))
    assert alt.counters.scale_faults == 44


def test_iwr1443_sdk21_recording_gives_one_steady_height():
    """A room seen sideways: the nearest consistent group in the cone is the pair at 8.35/8.55 m
    (x = -1.3/-1.6 m); groups nearer than it come and go (11 of 44 frames) and the profile has no
    dominant return (its peak, bin 131, is 2.7 noise sigmas above the median)."""
    frames = FrameStream().feed(REC_1443.read_bytes())
    cfg = altimeter_config_from_cfg(REC_1443_CFG)
    assert sum(len(point_candidates(f, cfg)) > 1 for f in frames) == 11
    assert all(estimate_from_profile(f, cfg) is None for f in frames)
    low_z = replace(cfg, profile_min_z=2.5)
    assert estimate_from_profile(frames[0], low_z).height_m == pytest.approx(131 * cfg.range_bin_m, abs=cfg.range_bin_m)
    alt = RadarAltimeter(cfg)
    readings = [alt.update(f, i * FRAME_DT_S) for i, f in enumerate(frames)]
    assert all(r.valid and r.source is HeightSource.POINTS for r in readings)
    hs = np.array([r.height_m for r in readings])
    assert np.all(np.abs(hs - 8.447) < 0.005)
    assert alt.counters.valid == 44 and alt.counters.implausible == 0
