"""A pseudo-terminal man-in-the-middle between the pad service and padfw-sim.

The service opens :attr:`PtyProxy.path` (a fresh pty's slave side); the proxy copies bytes to and
from the firmware's serial device. While :attr:`mode` is ``"corrupt"`` it flips a bit in a
fraction of the bytes (seeded), while ``"drop"`` it throws bytes away; ``"pass"`` is a clean wire.
Used by the serial-noise tests and ``tland bench noise``.
"""

from __future__ import annotations

import os
import random
import select
import termios
import threading
import tty


class PtyProxy:
    def __init__(self, device: str, *, seed: int = 1, corrupt_fraction: float = 0.05):
        self._dev = os.open(device, os.O_RDWR | os.O_NOCTTY)
        tty.setraw(self._dev)
        self._master, slave = os.openpty()
        tty.setraw(slave)
        attrs = termios.tcgetattr(slave)
        termios.tcsetattr(slave, termios.TCSANOW, attrs)
        self.path = os.ttyname(slave)
        self._slave = slave  # kept open so the pty survives the service closing and reopening it
        self._rng = random.Random(seed)
        self.corrupt_fraction = corrupt_fraction
        self.mode = "pass"
        self.bytes_altered = 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="ptyproxy", daemon=True)
        self._thread.start()

    def _mangle(self, data: bytes) -> bytes:
        if self.mode == "drop":
            self.bytes_altered += len(data)
            return b""
        if self.mode == "corrupt":
            out = bytearray(data)
            for i in range(len(out)):
                if self._rng.random() < self.corrupt_fraction:
                    out[i] ^= 1 << self._rng.randrange(8)
                    self.bytes_altered += 1
            return bytes(out)
        return data

    def _run(self) -> None:
        while not self._stop.is_set():
            r, _, _ = select.select([self._master, self._dev], [], [], 0.05)
            for fd in r:
                try:
                    data = os.read(fd, 4096)
                except OSError:
                    continue
                data = self._mangle(data)
                if not data:
                    continue
                try:
                    os.write(self._dev if fd == self._master else self._master, data)
                except OSError:
                    pass

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2)
        for fd in (self._master, self._slave, self._dev):
            try:
                os.close(fd)
            except OSError:
                pass
