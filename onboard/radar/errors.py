"""Errors of the radar altimeter package.

    RadarError                 everything this package raises
    ├── RadarFormatError       bytes that are not a valid mmWave demo frame (bad header, TLV overrun)
    ├── RadarLinkError         the serial port could not be opened or read (wraps serial.SerialException)
    └── RadarConfigError       a demo .cfg whose range scale cannot be interpreted (names line and field)

The stream parser never raises on bad bytes: it counts them and resynchronises on the next magic
word. RadarFormatError comes only from the one-shot ``parse_frame`` on a complete buffer.
"""

from __future__ import annotations


class RadarError(RuntimeError):
    """Base class of the radar package."""


class RadarFormatError(RadarError, ValueError):
    """A buffer that is not one valid demo-output frame."""


class RadarLinkError(RadarError):
    """The radar's data port failed."""


class RadarConfigError(RadarError, ValueError):
    """A radar configuration (TI .cfg) that cannot be interpreted."""
