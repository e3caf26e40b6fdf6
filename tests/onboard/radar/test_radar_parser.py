"""The demo-output parser on byte streams built from TI's documented layout."""

from __future__ import annotations

import math
import os
import struct
import time
import tty

import numpy as np
import pytest

from onboard.radar import (
    HEADER_LEN_V1,
    HEADER_LEN_V3,
    MAGIC,
    AltimeterConfig,
    EncodePoint,
    FrameSpec,
    FrameStream,
    HeightSource,
    RadarAltimeter,
    RadarFormatError,
    ReadingStatus,
    SdkFormat,
    SerialRadar,
    encode_frame,
    parse_frame,
)

SEED = 1443


def hand_built_v1_frame(frame_number: int, objs: list[tuple[float, float, float]], q: int = 9) -> bytes:
    """An xWR14xx SDK 1.x frame written field by field from mmw_output.h (not via the encoder)."""
    payload = struct.pack("<HH", len(objs), q)
    for x, y, z in objs:
        payload += struct.pack("<HhHhhh", 10, -2, 500, round(x * 2**q), round(y * 2**q), round(z * 2**q))
    tlv = struct.pack("<II", 1, len(payload)) + payload
    total = 36 + len(tlv)
    total += (-total) % 32
    head = struct.pack("<HHHH", 0x0102, 0x0304, 0x0506, 0x0708)
    head += struct.pack("<7I", 0x01000005, total, 0xA1443, frame_number, 123456, len(objs), 1)
    out = head + tlv
    return out + bytes(total - len(out))


def ground_points(height_m: float, n: int, rng: np.random.Generator, footprint_m: float = 0.2) -> list[EncodePoint]:
    """Ground detections within footprint_m of the vertical (one return in 3-D, as the altimeter clusters)."""
    pts = []
    for _ in range(n):
        rho = footprint_m * math.sqrt(rng.uniform())
        az = rng.uniform(0, 2 * math.pi)
        pts.append(EncodePoint(x_m=rho * math.cos(az), y_m=height_m, z_m=rho * math.sin(az)))
    return pts


def test_magic_word_is_the_documented_byte_order():
    assert MAGIC == bytes([2, 1, 4, 3, 6, 5, 8, 7])
    assert struct.pack("<4H", 0x0102, 0x0304, 0x0506, 0x0708) == MAGIC


def test_hand_built_xwr14xx_frame_decodes_q_format_points():
    raw = hand_built_v1_frame(7, [(0.25, 3.5, -0.125), (-1.0, 2.0, 0.5)])
    f = parse_frame(raw)
    assert f.header.length == HEADER_LEN_V1 == 36
    assert f.header.fmt is SdkFormat.V1
    assert f.frame_number == 7
    assert len(raw) % 32 == 0
    np.testing.assert_allclose(f.points.x_m, [0.25, -1.0])
    np.testing.assert_allclose(f.points.y_m, [3.5, 2.0])
    np.testing.assert_allclose(f.points.z_m, [-0.125, 0.5])
    np.testing.assert_array_equal(f.points.doppler_idx, [-2, -2])


def test_sdk3_frame_has_40_byte_header_and_float_points_with_snr():
    spec = FrameSpec(frame_number=42, fmt=SdkFormat.V3, subframe=0,
                     points=[EncodePoint(x_m=0.1, y_m=5.0, z_m=0.0, velocity_mps=-0.5, snr_db=17.3)])
    raw = encode_frame(spec)
    # subFrameNumber sits at bytes 36..40 and the first TLV header right after it
    assert struct.unpack_from("<I", raw, 36)[0] == 0
    assert struct.unpack_from("<II", raw, HEADER_LEN_V3)[0] == 1
    f = parse_frame(raw)
    assert f.header.length == 40 and f.header.subframe == 0
    assert f.points.velocity_mps[0] == pytest.approx(-0.5)
    assert f.points.y_m[0] == pytest.approx(5.0)
    assert f.points.snr_db[0] == pytest.approx(17.3)


def test_range_profile_tlv_round_trips_bin_values():
    prof = np.arange(256, dtype=np.uint16) * 3
    f = parse_frame(encode_frame(FrameSpec(frame_number=1, range_profile=prof)))
    np.testing.assert_array_equal(f.range_profile, prof)


def test_tlv_length_past_frame_end_is_a_format_error():
    raw = bytearray(hand_built_v1_frame(3, [(0.0, 1.0, 0.0)]))
    struct.pack_into("<I", raw, 36 + 4, 5000)  # TLV length
    with pytest.raises(RadarFormatError, match="past the frame end"):
        parse_frame(bytes(raw))


@pytest.mark.parametrize("fmt", list(SdkFormat))
def test_stream_split_at_every_byte_yields_all_frames(fmt):
    rng = np.random.default_rng(SEED)
    frames = [encode_frame(FrameSpec(frame_number=i, fmt=fmt, points=ground_points(2.0 + i, 3, rng)))
              for i in range(4)]
    data = b"".join(frames)
    s = FrameStream()
    got = []
    for i in range(len(data)):  # one byte at a time: every possible split point
        got += s.feed(data[i:i + 1])
    assert [f.frame_number for f in got] == [0, 1, 2, 3]
    assert s.counters.corrupt == 0 and s.counters.discarded_bytes == 0


def test_stream_random_chunks_with_leading_garbage():
    rng = np.random.default_rng(SEED)
    data = rng.integers(0, 256, 333, dtype=np.uint8).tobytes()  # mid-frame start after power-up
    data += b"".join(encode_frame(FrameSpec(frame_number=i, points=ground_points(3.0, 2, rng))) for i in range(10))
    s = FrameStream()
    got, pos = [], 0
    while pos < len(data):
        n = int(rng.integers(1, 200))
        got += s.feed(data[pos:pos + n])
        pos += n
    assert [f.frame_number for f in got] == list(range(10))
    assert s.counters.discarded_bytes >= 333 - 8


def test_corrupted_frame_is_dropped_and_stream_resynchronises():
    rng = np.random.default_rng(SEED)
    good = [encode_frame(FrameSpec(frame_number=i, points=ground_points(4.0, 2, rng))) for i in range(3)]
    bad = bytearray(good[1])
    struct.pack_into("<I", bad, 12, 10_000_000)  # totalPacketLen absurd
    s = FrameStream()
    got = s.feed(good[0] + bytes(bad) + good[2])
    assert [f.frame_number for f in got] == [0, 2]
    assert s.counters.corrupt >= 1


def test_frame_cut_short_on_the_wire_is_dropped_and_the_next_kept():
    rng = np.random.default_rng(SEED)
    a = encode_frame(FrameSpec(frame_number=10, points=ground_points(4.0, 5, rng)))
    b = encode_frame(FrameSpec(frame_number=11, points=ground_points(4.0, 5, rng)))
    s = FrameStream()
    got = s.feed(a[:50] + b)
    got += s.feed(encode_frame(FrameSpec(frame_number=12)))
    assert [f.frame_number for f in got] == [11, 12]
    assert s.counters.truncated == 1


def test_altimeter_takes_nearest_consistent_return_not_a_single_stray_point():
    rng = np.random.default_rng(SEED)
    pts = ground_points(6.0, 4, rng) + [EncodePoint(x_m=0.0, y_m=1.2, z_m=0.0)]  # one stray near point
    alt = RadarAltimeter(AltimeterConfig(min_points=2))
    r = alt.update(parse_frame(encode_frame(FrameSpec(frame_number=1, points=pts))), t_s=0.0)
    assert r.status is ReadingStatus.OK and r.source is HeightSource.POINTS
    assert r.height_m == pytest.approx(6.0, abs=0.08)


def test_altimeter_falls_back_to_range_profile_when_clutter_removal_hides_ground():
    bin_m = 0.044
    prof = np.full(256, 2000, dtype=np.uint16)
    k = 57  # true height 57.4 bins
    prof[k - 1], prof[k], prof[k + 1] = 6000, 9000, 7000
    alt = RadarAltimeter(AltimeterConfig(range_bin_m=bin_m))
    r = alt.update(parse_frame(encode_frame(FrameSpec(frame_number=1, range_profile=prof))), t_s=0.0)
    assert r.source is HeightSource.RANGE_PROFILE
    assert k * bin_m < r.height_m < (k + 0.5) * bin_m  # parabolic refinement moves towards the larger neighbour


def test_altimeter_rejects_jump_then_reacquires_after_consistent_readings():
    rng = np.random.default_rng(SEED)
    alt = RadarAltimeter(AltimeterConfig(max_rate_mps=2.0, jump_margin_m=0.2, reacquire_count=3))

    def reading(h, t):
        return alt.update(parse_frame(encode_frame(FrameSpec(frame_number=int(t * 10), points=ground_points(h, 3, rng)))), t)

    assert reading(5.0, 0.0).status is ReadingStatus.OK
    assert reading(5.05, 0.1).status is ReadingStatus.OK
    assert reading(12.0, 0.2).status is ReadingStatus.IMPLAUSIBLE
    assert reading(12.0, 0.3).status is ReadingStatus.IMPLAUSIBLE
    last = reading(12.0, 0.4)
    assert last.status is ReadingStatus.REACQUIRED and last.height_m == pytest.approx(12.0, abs=0.1)


def test_altimeter_reports_no_return_on_empty_frame():
    r = RadarAltimeter().update(parse_frame(encode_frame(FrameSpec(frame_number=1))), 0.0)
    assert r.status is ReadingStatus.NO_RETURN and not r.valid


def test_altimeter_config_names_the_bad_field():
    with pytest.raises(ValueError, match="min_points"):
        AltimeterConfig(min_points=0)


def test_serial_radar_reads_frames_over_a_real_pty():
    rng = np.random.default_rng(SEED)
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        radar = SerialRadar(os.ttyname(slave), clock=time.monotonic)
        data = b"".join(encode_frame(FrameSpec(frame_number=i, points=ground_points(3.0, 3, rng))) for i in range(5))
        os.write(master, data[:100])
        os.write(master, data[100:])
        readings = []
        deadline = time.monotonic() + 3.0
        while len(readings) < 5 and time.monotonic() < deadline:
            readings += radar.poll()
            time.sleep(0.01)
        radar.close()
        assert [r.frame_number for r in readings] == [0, 1, 2, 3, 4]
        assert all(r.valid and abs(r.height_m - 3.0) < 0.05 for r in readings)
    finally:
        os.close(master)
        os.close(slave)


def _fake_cli(master: int, refuse: str | None, stop) -> None:
    buf = b""
    while not stop.is_set():
        try:
            buf += os.read(master, 256)
        except BlockingIOError:
            time.sleep(0.01)
            continue
        except OSError:
            return
        while b"\n" in buf:
            line, buf = buf.split(b"\n", 1)
            cmd = line.decode().strip()
            reply = f"{cmd}\nError -1\nmmwDemo:/>" if refuse and cmd.startswith(refuse) else f"{cmd}\nDone\nmmwDemo:/>"
            os.write(master, reply.encode())


@pytest.mark.parametrize("refuse", [None, "profileCfg"])
def test_cli_config_is_typed_line_by_line_and_errors_name_the_command(tmp_path, refuse):
    import threading

    from onboard.radar import RadarLinkError, config_lines, send_config

    cfg = tmp_path / "alt.cfg"
    cfg.write_text("% altimeter profile\nsensorStop\nflushCfg\nprofileCfg 0 77 7 7 57.14 0 0 70 1 240 4884 0 0 30\n"
                   "clutterRemoval -1 0\nsensorStart\n")
    lines = config_lines(cfg)
    assert lines[0] == "sensorStop" and len(lines) == 5
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    stop = threading.Event()
    th = threading.Thread(target=_fake_cli, args=(master, refuse, stop), daemon=True)
    th.start()
    try:
        if refuse:
            with pytest.raises(RadarLinkError, match="profileCfg"):
                send_config(os.ttyname(slave), lines)
        else:
            answers = send_config(os.ttyname(slave), lines)
            assert len(answers) == 5 and all("Done" in a for a in answers)
    finally:
        stop.set()
        th.join(2)
        os.close(master)
        os.close(slave)
