"""The radar's data UART (pyserial): non-blocking reads into the frame stream and the altimeter."""

from __future__ import annotations

from collections.abc import Callable

import serial

from onboard.radar._altimeter import AltimeterConfig, AltimeterReading, RadarAltimeter
from onboard.radar._stream import FrameStream
from onboard.radar.errors import RadarLinkError

DATA_BAUD = 921600  # mmWave demo data port (the CLI port is 115200)


class SerialRadar:
    """Reads the data port; :meth:`poll` returns the readings of every frame completed since.

    ``port`` is a device path (``/dev/ttyACM1``), a pty path, or any pyserial URL (``loop://``).
    ``clock`` stamps frames at reception (monotonic seconds of this process).
    """

    def __init__(self, port: str, *, clock: Callable[[], float], baudrate: int = DATA_BAUD,
                 config: AltimeterConfig | None = None) -> None:
        self.port_name = port
        self._clock = clock
        try:
            self._ser = serial.serial_for_url(port, baudrate=baudrate, timeout=0)
        except (serial.SerialException, ValueError, OSError) as exc:
            raise RadarLinkError(f"cannot open radar data port {port}: {exc}") from exc
        self.stream = FrameStream()
        self.altimeter = RadarAltimeter(config)

    def poll(self) -> list[AltimeterReading]:
        try:
            n = self._ser.in_waiting
            data = self._ser.read(n or 1)
        except (serial.SerialException, OSError) as exc:
            raise RadarLinkError(f"radar data port {self.port_name} failed: {exc}") from exc
        if not data:
            return []
        t = self._clock()
        return [self.altimeter.update(f, t) for f in self.stream.feed(data, t)]

    def summary(self) -> dict[str, object]:
        """The counters of the run so far, as ``tland onboard``'s end-of-run ``radar`` event: frames
        decoded, valid heights (fused from points and profile among them), the frames refused per
        cause, and the stream's resynchronisations (a corrupt or cut-short frame skipped)."""
        a, s = self.altimeter.counters, self.stream.counters
        return {"port": self.port_name, "frames": a.frames, "valid": a.valid, "fused": a.fused,
                "refused": {"disagree": a.disagreements, "scale_fault": a.scale_faults,
                            "implausible": a.implausible, "no_return": a.no_return},
                "resyncs": s.corrupt + s.truncated, "discarded_bytes": s.discarded_bytes,
                "range_bin_m": round(self.altimeter.config.range_bin_m, 6),
                "last_fault": a.last_fault, "last_stream_error": s.last_error}

    def close(self) -> None:
        try:
            self._ser.close()
        except (serial.SerialException, OSError):
            pass

    def __enter__(self) -> SerialRadar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
