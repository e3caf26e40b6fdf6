"""Errors of the pad service.

    PadServiceError               everything this package raises on purpose
    ├── ConfigError               a bad pad.toml / command line (names the file, field and reason)
    ├── PadLinkError              the Modbus link to the firmware failed (timeout, lost port, CRC)
    │   ├── PadLinkNoise          one request got no valid reply (CRC/framing error, timeout)
    │   │                         after its retries; the port itself is fine
    │   └── PadLinkExceptionReply the firmware answered with a Modbus exception
    ├── SensorError               an I2C sensor failed or flagged its reading as invalid
    │   ├── SensorBusError        the bus transfer itself failed (NACK, I/O error)
    │   └── SensorDataError       the chip answered, but the value is flagged or out of range
    ├── SessionRefused            a session request that must get ``reply_err`` (bad signature,
    │                             replay, clock skew, malformed); it changed nothing
    └── StoreError                the SQLite store could not be opened or written

Library exceptions (pymodbus, serial, OSError from smbus2, sqlite3, zenoh) are translated at
the boundary with ``raise ... from exc``.
"""

from __future__ import annotations


class PadServiceError(Exception):
    """Base class of the pad service's own errors."""


class ConfigError(PadServiceError, ValueError):
    """Invalid configuration. ``str()`` is ``"<file>: <field> <reason>"``."""

    def __init__(self, source: str, field: str, reason: str):
        self.source = source
        self.field = field
        self.reason = reason
        super().__init__(f"{source}: {field} {reason}" if field else f"{source}: {reason}")


class PadLinkError(PadServiceError):
    """The Modbus RTU link to the pad firmware failed."""


class PadLinkNoise(PadLinkError):
    """No valid reply to one request, after its retries: a corrupted frame or none at all. The
    port is open; the next request may well get through (a noisy line is not a lost one)."""


class PadLinkExceptionReply(PadLinkError):
    """The firmware answered with a Modbus exception code."""

    def __init__(self, message: str, exception_code: int):
        self.exception_code = exception_code
        super().__init__(message)


class SensorError(PadServiceError):
    """An I2C sensor could not deliver a valid value."""


class SensorBusError(SensorError):
    """The I2C transfer failed (no acknowledge, bus I/O error)."""


class SensorDataError(SensorError):
    """The sensor answered but flagged the value (error flag, overflow, out of range)."""


class SessionRefused(PadServiceError):
    """A session request rejected before it could change anything (answered with reply_err)."""


class StoreError(PadServiceError):
    """The event/telemetry store failed."""
