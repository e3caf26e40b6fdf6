"""TI mmWave SDK demo output: the frame layout, a decoder and an encoder.

Layout (TI mmWave SDK out-of-box demo, ``mmw_output.h``; all little-endian):

    magic word   8 bytes   uint16 0x0102 0x0304 0x0506 0x0708 -> bytes 02 01 04 03 06 05 08 07
    version      uint32    MajorNum * 2^24 + MinorNum * 2^16 + BugfixNum * 2^8 + BuildNum
    totalPacketLen uint32  whole frame including this header, padded to a multiple of 32 bytes
    platform     uint32    0xA1443 (xWR14xx), 0xA1642 (xWR16xx), 0xA6843 (xWR68xx)
    frameNumber  uint32
    timeCpuCycles uint32
    numDetectedObj uint32
    numTLVs      uint32
    subFrameNumber uint32  only in SDK 3.x and on xWR16xx/68xx (header 40 bytes; 36 on xWR14xx SDK 1.x/2.x)

    then numTLVs times:  type uint32, length uint32 (payload bytes, header excluded), payload

TLV types used here:

    1  DETECTED_POINTS   SDK 1.x/2.x: descriptor {numDetectedObj uint16, xyzQFormat uint16} then per
                         object {rangeIdx uint16, dopplerIdx int16, peakVal uint16, x int16, y int16,
                         z int16} with x, y, z in metres * 2^xyzQFormat (12 bytes each).
                         SDK 3.x: per point {x, y, z, velocity} float32 (16 bytes each).
    2  RANGE_PROFILE     uint16 per range bin: log magnitude of the zero-Doppler bin (Q9 log2 scale).
    7  DETECTED_POINTS_SIDE_INFO   SDK 3.x: per point {snr int16, noise int16} in 0.1 dB.

Radar axes (TI convention): y along the boresight, x to the sensor's right, z up the sensor face.
Mounted looking down, the ground is along +y.
"""

from __future__ import annotations

import enum
import struct
from dataclasses import dataclass, field

import numpy as np

from onboard.radar.errors import RadarFormatError

MAGIC = bytes((0x02, 0x01, 0x04, 0x03, 0x06, 0x05, 0x08, 0x07))
HEADER_LEN_V1 = 36  # xWR14xx, SDK 1.x / 2.x
HEADER_LEN_V3 = 40  # SDK 3.x and xWR16xx/68xx: subFrameNumber appended
TLV_HEADER_LEN = 8
PACKET_ALIGN = 32
MAX_FRAME_LEN = 64 * 1024  # far beyond any demo configuration; longer "frames" are corruption
MAX_TLVS = 32

PLATFORM_XWR14XX = 0xA1443
PLATFORM_XWR16XX = 0xA1642
PLATFORM_XWR68XX = 0xA6843

TLV_DETECTED_POINTS = 1
TLV_RANGE_PROFILE = 2
TLV_NOISE_PROFILE = 3
TLV_STATS = 6
TLV_DETECTED_POINTS_SIDE_INFO = 7

_HEADER_V1 = struct.Struct("<8sIIIIIII")
_HEADER_V3 = struct.Struct("<8sIIIIIIII")
_TLV = struct.Struct("<II")
_DESCR = struct.Struct("<HH")
_OBJ_Q = np.dtype([("range_idx", "<u2"), ("doppler_idx", "<i2"), ("peak", "<u2"),
                   ("x", "<i2"), ("y", "<i2"), ("z", "<i2")])
_OBJ_F = np.dtype([("x", "<f4"), ("y", "<f4"), ("z", "<f4"), ("v", "<f4")])
_SIDE = np.dtype([("snr", "<i2"), ("noise", "<i2")])


class SdkFormat(enum.Enum):
    """Which demo-output dialect a frame is in."""

    V1 = "v1"  # xWR14xx SDK 1.x/2.x: 36-byte header, Q-format points with a descriptor
    V2_SUBFRAME = "v2-subframe"  # xWR16xx SDK 2.x: 40-byte header, Q-format points
    V3 = "v3"  # SDK 3.x (xWR68xx): 40-byte header, float points


def sdk_major(version: int) -> int:
    return (version >> 24) & 0xFF


def format_of(version: int, platform: int) -> SdkFormat:
    """The dialect implied by the header's version and platform words."""
    if sdk_major(version) >= 3:
        return SdkFormat.V3
    if platform == PLATFORM_XWR14XX:
        return SdkFormat.V1
    return SdkFormat.V2_SUBFRAME


def header_len(fmt: SdkFormat) -> int:
    return HEADER_LEN_V1 if fmt is SdkFormat.V1 else HEADER_LEN_V3


@dataclass(frozen=True, kw_only=True)
class FrameHeader:
    version: int
    total_len: int
    platform: int
    frame_number: int
    time_cpu_cycles: int
    num_detected: int
    num_tlvs: int
    subframe: int | None
    fmt: SdkFormat

    @property
    def length(self) -> int:
        return header_len(self.fmt)


@dataclass(frozen=True, kw_only=True)
class DetectedPoints:
    """Detected objects in radar axes (metres; m/s for velocity where the SDK gives it)."""

    x_m: np.ndarray
    y_m: np.ndarray
    z_m: np.ndarray
    velocity_mps: np.ndarray | None = None
    """SDK 3.x only. SDK 1.x/2.x give a Doppler bin index instead (``doppler_idx``)."""
    doppler_idx: np.ndarray | None = None
    peak: np.ndarray | None = None
    snr_db: np.ndarray | None = None
    range_idx: np.ndarray | None = None
    """SDK 1.x/2.x: the range bin of each object; range_m / range_idx is the bin spacing."""

    def __len__(self) -> int:
        return int(self.x_m.shape[0])

    @property
    def range_m(self) -> np.ndarray:
        return np.sqrt(self.x_m**2 + self.y_m**2 + self.z_m**2)


@dataclass(frozen=True, kw_only=True)
class RadarFrame:
    header: FrameHeader
    points: DetectedPoints | None = None
    range_profile: np.ndarray | None = None
    """uint16 log magnitude per range bin."""
    unknown_tlvs: tuple[int, ...] = ()
    t_rx_s: float = 0.0
    """Process clock when the frame's last byte was received."""

    @property
    def frame_number(self) -> int:
        return self.header.frame_number


def parse_header(buf: bytes | memoryview, offset: int = 0) -> FrameHeader:
    """Decode a header starting at ``offset`` (which must hold the magic word)."""
    if len(buf) - offset < HEADER_LEN_V1:
        raise RadarFormatError(f"header needs {HEADER_LEN_V1} bytes, got {len(buf) - offset}")
    magic, version, total, platform, fnum, cycles, ndet, ntlv = _HEADER_V1.unpack_from(buf, offset)
    if bytes(magic) != MAGIC:
        raise RadarFormatError("no magic word at the start of the frame")
    fmt = format_of(version, platform)
    sub = None
    if fmt is not SdkFormat.V1:
        if len(buf) - offset < HEADER_LEN_V3:
            raise RadarFormatError(f"header needs {HEADER_LEN_V3} bytes, got {len(buf) - offset}")
        sub = _HEADER_V3.unpack_from(buf, offset)[8]
    hlen = header_len(fmt)
    if total < hlen or total > MAX_FRAME_LEN:
        raise RadarFormatError(f"totalPacketLen {total} out of range [{hlen}, {MAX_FRAME_LEN}]")
    if ntlv > MAX_TLVS:
        raise RadarFormatError(f"numTLVs {ntlv} > {MAX_TLVS}")
    return FrameHeader(version=version, total_len=total, platform=platform, frame_number=fnum,
                       time_cpu_cycles=cycles, num_detected=ndet, num_tlvs=ntlv, subframe=sub, fmt=fmt)


def parse_frame(buf: bytes | memoryview, t_rx_s: float = 0.0) -> RadarFrame:
    """Decode one complete frame (``buf`` starts with the magic word and holds totalPacketLen bytes)."""
    hdr = parse_header(buf)
    if len(buf) < hdr.total_len:
        raise RadarFormatError(f"frame {hdr.frame_number}: totalPacketLen {hdr.total_len} but {len(buf)} bytes")
    pos = hdr.length
    end = hdr.total_len
    points: DetectedPoints | None = None
    profile: np.ndarray | None = None
    snr: np.ndarray | None = None
    unknown: list[int] = []
    for i in range(hdr.num_tlvs):
        if pos + TLV_HEADER_LEN > end:
            raise RadarFormatError(f"frame {hdr.frame_number}: TLV {i} header runs past the frame end")
        ttype, tlen = _TLV.unpack_from(buf, pos)
        pos += TLV_HEADER_LEN
        if pos + tlen > end:
            raise RadarFormatError(f"frame {hdr.frame_number}: TLV {i} (type {ttype}) length {tlen} runs past the frame end")
        payload = bytes(buf[pos:pos + tlen])
        pos += tlen
        if ttype == TLV_DETECTED_POINTS:
            points = _decode_points(payload, hdr)
        elif ttype == TLV_RANGE_PROFILE:
            if tlen % 2:
                raise RadarFormatError(f"frame {hdr.frame_number}: range profile length {tlen} is odd")
            profile = np.frombuffer(payload, dtype="<u2").astype(np.uint16)
        elif ttype == TLV_DETECTED_POINTS_SIDE_INFO:
            if tlen % _SIDE.itemsize:
                raise RadarFormatError(f"frame {hdr.frame_number}: side info length {tlen} not a multiple of 4")
            snr = np.frombuffer(payload, dtype=_SIDE)["snr"].astype(np.float64) * 0.1
        else:
            unknown.append(ttype)
    if points is not None and snr is not None and len(snr) == len(points):
        points = DetectedPoints(x_m=points.x_m, y_m=points.y_m, z_m=points.z_m,
                                velocity_mps=points.velocity_mps, doppler_idx=points.doppler_idx,
                                peak=points.peak, snr_db=snr, range_idx=points.range_idx)
    return RadarFrame(header=hdr, points=points, range_profile=profile, unknown_tlvs=tuple(unknown), t_rx_s=t_rx_s)


def _decode_points(payload: bytes, hdr: FrameHeader) -> DetectedPoints:
    if hdr.fmt is SdkFormat.V3:
        if len(payload) % _OBJ_F.itemsize:
            raise RadarFormatError(f"frame {hdr.frame_number}: float point list length {len(payload)} not a multiple of 16")
        a = np.frombuffer(payload, dtype=_OBJ_F)
        return DetectedPoints(x_m=a["x"].astype(np.float64), y_m=a["y"].astype(np.float64),
                              z_m=a["z"].astype(np.float64), velocity_mps=a["v"].astype(np.float64))
    if len(payload) < _DESCR.size:
        raise RadarFormatError(f"frame {hdr.frame_number}: detected-points TLV without descriptor")
    n, q = _DESCR.unpack_from(payload, 0)
    if q > 15:
        raise RadarFormatError(f"frame {hdr.frame_number}: xyzQFormat {q} > 15")
    need = _DESCR.size + n * _OBJ_Q.itemsize
    if len(payload) < need:
        raise RadarFormatError(f"frame {hdr.frame_number}: {n} objects need {need} bytes, TLV has {len(payload)}")
    a = np.frombuffer(payload[_DESCR.size:need], dtype=_OBJ_Q)
    scale = 1.0 / (1 << q)
    return DetectedPoints(x_m=a["x"] * scale, y_m=a["y"] * scale, z_m=a["z"] * scale,
                          doppler_idx=a["doppler_idx"].astype(np.int64), peak=a["peak"].astype(np.float64),
                          range_idx=a["range_idx"].astype(np.int64))


# ---------------------------------------------------------------------------------------------
# Encoder: the same layout written out (tests, and the flight-controller simulator's radar pty)
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class EncodePoint:
    x_m: float
    y_m: float
    z_m: float
    velocity_mps: float = 0.0
    doppler_idx: int = 0
    peak: int = 1000
    snr_db: float = 20.0


@dataclass(frozen=True, kw_only=True)
class FrameSpec:
    """What to put into one encoded frame."""

    frame_number: int
    fmt: SdkFormat = SdkFormat.V1
    points: list[EncodePoint] = field(default_factory=list)
    range_profile: np.ndarray | None = None
    q_format: int = 9
    range_bin_m: float = 0.044
    """Bin spacing the encoder writes rangeIdx with (SDK 1.x/2.x points)."""
    version: int | None = None
    platform: int | None = None
    time_cpu_cycles: int = 0
    subframe: int = 0
    extra_tlvs: list[tuple[int, bytes]] = field(default_factory=list)


def encode_frame(spec: FrameSpec) -> bytes:
    """Bytes of one demo-output frame exactly as the sensor's data UART would send them."""
    fmt = spec.fmt
    version = spec.version if spec.version is not None else {
        SdkFormat.V1: 0x01020000, SdkFormat.V2_SUBFRAME: 0x02010000, SdkFormat.V3: 0x03050000}[fmt]
    platform = spec.platform if spec.platform is not None else {
        SdkFormat.V1: PLATFORM_XWR14XX, SdkFormat.V2_SUBFRAME: PLATFORM_XWR16XX, SdkFormat.V3: PLATFORM_XWR68XX}[fmt]
    tlvs: list[tuple[int, bytes]] = []
    if spec.points or fmt is not SdkFormat.V3:
        if fmt is SdkFormat.V3:
            a = np.zeros(len(spec.points), dtype=_OBJ_F)
            for i, p in enumerate(spec.points):
                a[i] = (p.x_m, p.y_m, p.z_m, p.velocity_mps)
            tlvs.append((TLV_DETECTED_POINTS, a.tobytes()))
            side = np.zeros(len(spec.points), dtype=_SIDE)
            for i, p in enumerate(spec.points):
                side[i] = (round(p.snr_db * 10), 0)
            tlvs.append((TLV_DETECTED_POINTS_SIDE_INFO, side.tobytes()))
        elif spec.points:
            scale = 1 << spec.q_format
            a = np.zeros(len(spec.points), dtype=_OBJ_Q)
            for i, p in enumerate(spec.points):
                rng = np.sqrt(p.x_m**2 + p.y_m**2 + p.z_m**2)
                a[i] = (int(round(rng / spec.range_bin_m)), p.doppler_idx, p.peak,
                        int(round(p.x_m * scale)), int(round(p.y_m * scale)), int(round(p.z_m * scale)))
            tlvs.append((TLV_DETECTED_POINTS, _DESCR.pack(len(spec.points), spec.q_format) + a.tobytes()))
    if spec.range_profile is not None:
        tlvs.append((TLV_RANGE_PROFILE, np.asarray(spec.range_profile, dtype="<u2").tobytes()))
    tlvs.extend(spec.extra_tlvs)
    body = b"".join(_TLV.pack(t, len(p)) + p for t, p in tlvs)
    hlen = header_len(fmt)
    total = hlen + len(body)
    total += (-total) % PACKET_ALIGN
    if fmt is SdkFormat.V1:
        head = _HEADER_V1.pack(MAGIC, version, total, platform, spec.frame_number, spec.time_cpu_cycles,
                               len(spec.points), len(tlvs))
    else:
        head = _HEADER_V3.pack(MAGIC, version, total, platform, spec.frame_number, spec.time_cpu_cycles,
                               len(spec.points), len(tlvs), spec.subframe)
    out = head + body
    return out + bytes(total - len(out))
