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

    def close(self) -> None:
        try:
            self._ser.close()
        except (serial.SerialException, OSError):
            pass

    def __enter__(self) -> SerialRadar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
