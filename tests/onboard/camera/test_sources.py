"""Camera sources: recording replay, the Zenoh frame topic (loopback), the V4L2 error path."""

from __future__ import annotations

import socket
import threading
import time

import cv2
import numpy as np
import pytest

from onboard.camera.errors import CameraError
from onboard.camera.sources import (
    ReplaySource,
    V4l2Source,
    ZenohFrameSource,
    decode_frame_message,
    encode_frame_message,
    open_source,
)
from onboard.link.clock import ScaledClock

SEED = 640


def frames(n: int, rng: np.random.Generator) -> list[np.ndarray]:
    return [rng.integers(28000, 30000, (32, 40), dtype=np.uint16) for _ in range(n)]


def test_frame_message_round_trip_and_rejections():
    img = np.arange(12, dtype=np.uint16).reshape(3, 4) * 1000
    data = encode_frame_message(img, index=7, t_exposure_s=12.5)
    out, idx, t = decode_frame_message(data)
    np.testing.assert_array_equal(out, img)
    assert (idx, t) == (7, 12.5)
    with pytest.raises(CameraError, match="needs"):
        decode_frame_message(data[:-2])
    with pytest.raises(CameraError, match="magic"):
        decode_frame_message(b"XXXX" + data[4:])


def test_replay_of_a_recording_keeps_order_pacing_and_flags_repeats(tmp_path):
    rng = np.random.default_rng(SEED)
    imgs = frames(3, rng)
    imgs.append(imgs[-1].copy())  # a frozen camera repeats its pixels in a new file
    (tmp_path / "frames").mkdir()
    rows = ["t_s,frame,roll_rad,pitch_rad,height_m"]
    for i, img in enumerate(imgs):
        cv2.imwrite(str(tmp_path / "frames" / f"{i:06d}.png"), img)
        rows.append(f"{0.2 * i:.3f},{i},0,0,5.0")
    (tmp_path / "telemetry.csv").write_text("\n".join(rows) + "\n")
    clock = ScaledClock(4.0)
    src = open_source(f"replay:{tmp_path}", clock=clock)
    got = []
    while (f := src.read(timeout_s=1.0)) is not None:
        got.append(f)
    assert len(got) == 4
    for f, img in zip(got, imgs):
        np.testing.assert_array_equal(f.image, img)
    dts = np.diff([f.t_capture_s for f in got])
    assert np.all(dts == pytest.approx(0.2, abs=0.05))  # the recording's spacing, on the (4x) clock
    assert [f.frozen for f in got] == [False, False, False, True]


def test_replay_of_a_plain_png_directory(tmp_path):
    rng = np.random.default_rng(SEED)
    for i, img in enumerate(frames(2, rng)):
        cv2.imwrite(str(tmp_path / f"f{i}.png"), img)
    src = ReplaySource(tmp_path, clock=ScaledClock(10.0), rate_hz=10.0)
    assert src.read(1.0).image.dtype == np.uint16 and src.read(1.0) is not None and src.read(1.0) is None


def test_replay_of_an_empty_directory_says_so(tmp_path):
    with pytest.raises(CameraError, match="no PNG"):
        ReplaySource(tmp_path, clock=ScaledClock())


def test_v4l2_source_without_a_device_raises_camera_error():
    with pytest.raises(CameraError, match="cannot open"):
        V4l2Source("/dev/video-does-not-exist", clock=ScaledClock())


def test_unknown_source_spec_lists_the_forms():
    with pytest.raises(CameraError, match="v4l2"):
        open_source("rtsp://camera", clock=ScaledClock())


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_zenoh_source_keeps_only_the_newest_frame_and_maps_sender_time():
    from onboard.pad import open_session

    port = _free_port()
    a = open_session(listen=[f"tcp/127.0.0.1:{port}"])
    b = open_session(connect=[f"tcp/127.0.0.1:{port}"])
    try:
        clock = ScaledClock()
        src = ZenohFrameSource(b, "tland/sim/vehicle/uav-t/camera", clock=clock, time_map=lambda t: t - 100.0)
        time.sleep(0.5)
        pub = a.declare_publisher("tland/sim/vehicle/uav-t/camera")
        rng = np.random.default_rng(SEED)
        imgs = frames(5, rng)
        for i, img in enumerate(imgs):
            pub.put(encode_frame_message(img, index=i, t_exposure_s=100.0 + i))
        pub.put(b"garbage")
        deadline = time.monotonic() + 3.0
        while src.received < 5 and time.monotonic() < deadline:
            time.sleep(0.02)
        f = src.read(timeout_s=1.0)
        assert f is not None and f.index == 4 and f.t_capture_s == pytest.approx(4.0)
        np.testing.assert_array_equal(f.image, imgs[4])
        assert src.dropped >= 1 and src.read(timeout_s=0.1) is None
        deadline = time.monotonic() + 2.0
        while src.bad < 1 and time.monotonic() < deadline:
            time.sleep(0.02)
        assert src.bad == 1
        src.close()
    finally:
        b.close()
        a.close()
