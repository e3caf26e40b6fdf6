"""``tland onboard`` reports the serial altimeter's counters in one ``radar`` event at the end of a run."""

from __future__ import annotations

import io
import json
import os
import struct
import time
import tty
from pathlib import Path

import numpy as np

from onboard.mission.app import OnboardApp
from onboard.mission.config import MissionAbort, OnboardConfig, Outcome
from onboard.radar import EncodePoint, FrameSpec, SerialRadar, altimeter_config_from_cfg, encode_frame

SEED = 2
CFG_1443 = Path(__file__).resolve().parents[2] / "data" / "radar" / "iwr1443_altimeter.cfg"
WRONG_BIN_M = 0.044  # the old fixed default: 8 % off this .cfg's 0.04085 m


def ground(frame: int, h_m: float, rng: np.random.Generator, bin_m: float, profile: np.ndarray | None = None,
           n: int = 3) -> bytes:
    pts = [EncodePoint(x_m=0.03 * rng.standard_normal(), y_m=h_m, z_m=0.03 * rng.standard_normal()) for _ in range(n)]
    return encode_frame(FrameSpec(frame_number=frame, points=pts, range_bin_m=bin_m, q_format=12, range_profile=profile))


def profile_peak_at(r_m: float, bin_m: float, rng: np.random.Generator) -> np.ndarray:
    p = 3000.0 + 40.0 * rng.standard_normal(256)
    p[int(round((r_m + 0.05) / bin_m))] += 1500.0  # the .cfg's rangeBias 0.05 m is in the profile
    return p.astype(np.uint16)


def corrupt(frame: bytes) -> bytes:
    """numTLVs (header offset 32) beyond any demo's: the parser skips the frame and resynchronises."""
    return frame[:32] + struct.pack("<I", 99) + frame[36:]


class _RadarOnly(OnboardApp):
    """The run of an app whose set-up opens the radar, reads what the sensor sent, then stops: what
    the control loop reads in flight, without an autopilot or a pad."""

    sensor_fd = -1
    """The pty's master side: what the radar's data UART sends once the port is open."""
    stream = b""

    def _setup(self) -> None:
        cfg = self.cfg
        self.radar = SerialRadar(cfg.radar, clock=self.clock, config=altimeter_config_from_cfg(cfg.radar_cfg))
        os.write(self.sensor_fd, self.stream)
        readings, deadline = [], time.monotonic() + 5.0
        while len(readings) < 11 and time.monotonic() < deadline:
            readings += self.radar.poll()
        raise MissionAbort(Outcome.STOPPED, f"test: {len(readings)} radar readings")


def test_end_of_run_radar_event_counts_frames_heights_refusals_and_resyncs():
    rng = np.random.default_rng(SEED)
    bin_m = altimeter_config_from_cfg(CFG_1443).range_bin_m
    frames = [ground(i, 2.0, rng, bin_m) for i in range(5)]  # 5 valid
    frames += [ground(5 + i, 2.0, rng, WRONG_BIN_M) for i in range(2)]  # 2 range / rangeIdx contradicting the .cfg
    frames += [corrupt(ground(7, 2.0, rng, bin_m))]  # 1 resync
    frames += [ground(8 + i, 2.0, rng, bin_m, profile_peak_at(3.0, bin_m, rng)) for i in range(2)]  # 2 disagree
    frames += [ground(10, 6.0, rng, bin_m)]  # 1 jump of 4 m at once
    frames += [encode_frame(FrameSpec(frame_number=11))]  # 1 with no detection
    master, slave = os.openpty()
    tty.setraw(slave)
    port = os.ttyname(slave)
    out = io.StringIO()
    try:
        app = _RadarOnly(OnboardConfig(radar=port, radar_cfg=str(CFG_1443), status_line=False), out=out,
                         err=io.StringIO())
        app.sensor_fd, app.stream = master, b"".join(frames)
        assert app.run() == 1
    finally:
        os.close(master)
        os.close(slave)
    events = [json.loads(line) for line in out.getvalue().splitlines()]
    names = [e["event"] for e in events]
    assert names[-2:] == ["radar", "result"]  # once, just before the result
    radar = events[-2]
    assert radar["frames"] == 11 and radar["valid"] == 5 and radar["fused"] == 0
    assert radar["refused"] == {"disagree": 2, "scale_fault": 2, "implausible": 1, "no_return": 1}
    assert radar["resyncs"] == 1 and "numTLVs 99" in radar["last_stream_error"]
    assert radar["range_bin_m"] == round(bin_m, 6) and radar["port"] == port
    assert "jump +4.00 m" in radar["last_fault"]


def test_no_radar_event_when_the_height_comes_from_the_autopilot():
    class _NoRadar(OnboardApp):
        def _setup(self) -> None:
            raise MissionAbort(Outcome.STOPPED, "test: nothing opened")

    out = io.StringIO()
    _NoRadar(OnboardConfig(radar="mavlink", status_line=False), out=out, err=io.StringIO()).run()
    assert [json.loads(line)["event"] for line in out.getvalue().splitlines()] == ["error", "result"]
