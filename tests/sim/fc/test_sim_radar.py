"""The simulated TI radar on sim-fc's pty, read by the real serial altimeter (``tland onboard --radar PTY``)."""

from __future__ import annotations

import dataclasses
import io
import math
import time

import numpy as np
import pytest

from onboard.radar import FrameStream, RadarAltimeter, ReadingStatus, SerialRadar
from sim.fc.radar import GroundReturnModel, ground_frame
from sim.fc.server import FcServer, SimFcConfig

FRAME_DT_S = 0.05  # sim-fc writes a radar frame at 20 Hz
DESCENT_MPS = 1.0
START_M = 15.0
GROUND_M = 0.15  # the landing gear holds the body origin this high
HOVER_FRAMES = 1000


def test_descent_from_15_m_over_the_pty_gives_99_percent_valid_heights():
    fc = FcServer(SimFcConfig(radar_pty=True, camera=False, start_height_m=START_M, seed=7), out=io.StringIO())
    fc._setup_radar_pty()
    sim_t = [0.0]
    radar = SerialRadar(fc.radar_pty_path, clock=lambda: sim_t[0])  # no .cfg: as the integration flights run it
    readings, truth = [], []
    n_frames = int((START_M - GROUND_M) / DESCENT_MPS / FRAME_DT_S)
    try:
        for i in range(n_frames):
            h = START_M - DESCENT_MPS * FRAME_DT_S * i
            tilt = math.radians(5.0) * math.sin(0.3 * i)  # the attitude a descent in wind flies
            fc.truth = dataclasses.replace(fc.truth, position_m=np.array([0.0, 0.0, -h]),
                                           velocity_mps=np.array([0.0, 0.0, DESCENT_MPS]), roll_rad=tilt,
                                           pitch_rad=-0.5 * tilt)
            sim_t[0] = FRAME_DT_S * i
            fc._radar_frame(sim_t[0])
            got, deadline = [], time.monotonic() + 2.0
            while not got and time.monotonic() < deadline:  # one frame in, one reading out
                got = radar.poll()
            assert len(got) == 1, f"frame {i}: {len(got)} readings"
            readings += got
            truth.append(h)
    finally:
        radar.close()
        fc.close()
    assert radar.stream.counters.corrupt == 0 and radar.stream.counters.truncated == 0
    valid = [r.valid for r in readings]
    assert np.mean(valid) >= 0.99, [r.reason for r in readings if not r.valid][:5]
    err = np.array([r.height_m - h for r, h in zip(readings, truth) if r.valid])
    assert np.max(np.abs(err)) < 0.1  # bin-quantised ranges (0.044 m) around the true height


@pytest.mark.parametrize("height_m", [15.0, 20.0])
def test_a_hover_high_up_is_one_consistent_return_nearly_every_frame(height_m):
    """The cause of the 86 % at 15 m: points spread over a 10 deg cone were farther apart than the
    altimeter's 3-D cluster link and read NO_RETURN; the model's returns now sit near the nadir."""
    rng = np.random.default_rng(15)
    stream, alt = FrameStream(), RadarAltimeter()
    readings = [alt.update(f, FRAME_DT_S * i) for i in range(HOVER_FRAMES)
                for f in stream.feed(ground_frame(i, height_m, 0.0, 0.0, 0.0, rng))]
    assert len(readings) == HOVER_FRAMES
    assert sum(r.valid for r in readings) >= 0.99 * HOVER_FRAMES
    assert alt.counters.implausible == 0 and alt.counters.disagreements == 0
    assert all(r.status in (ReadingStatus.OK, ReadingStatus.NO_RETURN) for r in readings)


def test_ground_detections_lie_along_the_vertical_at_the_perpendicular_height():
    rng = np.random.default_rng(3)
    model = GroundReturnModel(angle_noise_rad=0.0, range_noise_bins=0.0)
    roll, pitch = math.radians(12.0), math.radians(-8.0)
    frame = FrameStream().feed(ground_frame(1, 10.0, roll, pitch, 0.5, rng, model))[0]
    p = frame.points
    assert len(p) >= model.points_min
    np.testing.assert_allclose(p.range_m, model.range_bin_m * round(10.0 / model.range_bin_m), atol=1e-5)
    # the vertical seen from a vehicle rolled right and pitched nose-down: to the right and ahead of the boresight
    np.testing.assert_allclose(p.x_m / p.range_m, math.sin(roll) * math.cos(pitch), atol=1e-5)
    np.testing.assert_allclose(p.z_m / p.range_m, -math.sin(pitch), atol=1e-5)
    np.testing.assert_allclose(p.velocity_mps, -0.5)
    assert FrameStream().feed(ground_frame(2, 45.0, 0.0, 0.0, 0.0, rng, model))[0].points is None
