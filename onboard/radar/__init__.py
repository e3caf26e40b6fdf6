"""Radar altimeter: TI IWR1443 / IWR6843 mmWave demo output over the data UART.

    FrameStream().feed(bytes, t_rx_s) -> list[RadarFrame]     sync, resync, decode (never raises)
    parse_frame(buf) -> RadarFrame                             one complete frame (RadarFormatError)
    RadarAltimeter(altimeter_config_from_cfg("profile.cfg")).update(frame, t_s) -> AltimeterReading
    parse_profile("profile.cfg") -> ChirpProfile                range resolution, bin spacing (RadarConfigError)
    SerialRadar(port, clock=...).poll() -> list[AltimeterReading]
    send_config(cli_port, config_lines("profile.cfg"))        start the demo (CLI port, 115200 baud)
    encode_frame(FrameSpec(...)) -> bytes                     the same layout, for tests and the simulator

See ``_tlv`` for the documented byte layout and ``_altimeter`` for the height rules.
"""

from onboard.radar._altimeter import (
    DEFAULT_RANGE_BIN_M,
    AltimeterConfig,
    AltimeterCounters,
    AltimeterReading,
    Estimate,
    HeightSource,
    RadarAltimeter,
    ReadingStatus,
    altimeter_config_from_cfg,
    estimate_from_points,
    estimate_from_profile,
    height_from_points,
    point_candidates,
    height_from_profile,
    range_scale_m,
)
from onboard.radar._cli import CLI_BAUD, config_lines, send_config
from onboard.radar._profile import ChirpProfile, parse_profile
from onboard.radar._serial import DATA_BAUD, SerialRadar
from onboard.radar._stream import FrameStream, StreamCounters
from onboard.radar._tlv import (
    HEADER_LEN_V1,
    HEADER_LEN_V3,
    MAGIC,
    DetectedPoints,
    EncodePoint,
    FrameHeader,
    FrameSpec,
    RadarFrame,
    SdkFormat,
    encode_frame,
    parse_frame,
    parse_header,
)
from onboard.radar.errors import RadarConfigError, RadarError, RadarFormatError, RadarLinkError

__all__ = [
    "AltimeterConfig", "AltimeterReading", "HeightSource", "RadarAltimeter", "ReadingStatus",
    "height_from_points", "height_from_profile", "CLI_BAUD", "config_lines", "send_config", "DATA_BAUD", "SerialRadar", "FrameStream",
    "StreamCounters", "HEADER_LEN_V1", "HEADER_LEN_V3", "MAGIC", "DetectedPoints", "EncodePoint",
    "FrameHeader", "FrameSpec", "RadarFrame", "SdkFormat", "encode_frame", "parse_frame",
    "parse_header", "RadarError", "RadarFormatError", "RadarLinkError",
    "DEFAULT_RANGE_BIN_M", "AltimeterCounters", "Estimate", "altimeter_config_from_cfg", "estimate_from_points",
    "estimate_from_profile", "point_candidates", "range_scale_m", "ChirpProfile", "parse_profile", "RadarConfigError",
]
