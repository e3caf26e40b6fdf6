"""The mmWave demo's configuration port (the "CLI" UART, 115200 baud): send a chirp profile.

The out-of-box demo starts streaming on the data port only after its configuration has been
typed into the CLI port, one command per line (TI's ``.cfg`` files: ``sensorStop``,
``flushCfg``, ``dfeDataOutputMode 1``, ``channelCfg ...``, ``profileCfg ...``, ...,
``sensorStart``), each answered with ``Done`` (or ``Error ...``) and the ``mmwDemo:/>`` prompt.
Lines starting with ``%`` are comments. For an altimeter, keep ``clutterRemoval`` off (see
``_altimeter``) and enable the range profile in ``guiMonitor``.
"""

from __future__ import annotations

import time
from collections.abc import Iterable
from pathlib import Path

import serial

from onboard.radar.errors import RadarLinkError

CLI_BAUD = 115200


def config_lines(path: str | Path) -> list[str]:
    lines = []
    for raw in Path(path).read_text().splitlines():
        line = raw.strip()
        if line and not line.startswith("%"):
            lines.append(line)
    if not lines:
        raise RadarLinkError(f"{path}: no configuration commands")
    return lines


def send_config(port: str, lines: Iterable[str], *, baudrate: int = CLI_BAUD, timeout_s: float = 2.0) -> list[str]:
    """Type each command and wait for ``Done``; raise RadarLinkError naming the command that failed."""
    try:
        ser = serial.serial_for_url(port, baudrate=baudrate, timeout=0.05)
    except (serial.SerialException, ValueError, OSError) as exc:
        raise RadarLinkError(f"cannot open radar CLI port {port}: {exc}") from exc
    answers = []
    try:
        for cmd in lines:
            ser.write((cmd + "\n").encode())
            buf = b""
            t_end = time.monotonic() + timeout_s
            while time.monotonic() < t_end:
                buf += ser.read(256)
                text = buf.decode(errors="replace")
                if "Done" in text:
                    break
                if "Error" in text or "not recognized" in text:
                    raise RadarLinkError(f"radar refused {cmd!r}: {text.strip()[-120:]}")
            else:
                raise RadarLinkError(f"radar did not answer {cmd!r} within {timeout_s:g} s")
            answers.append(buf.decode(errors="replace"))
    except (serial.SerialException, OSError) as exc:
        raise RadarLinkError(f"radar CLI port {port} failed: {exc}") from exc
    finally:
        ser.close()
    return answers
