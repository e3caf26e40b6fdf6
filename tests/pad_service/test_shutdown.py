"""Shutdown order of ``tland pad --sim``: a signal to the service's process group (Ctrl-C at a
terminal, the demo's killpg) switches the heaters off through Modbus first, then stops padfw-sim,
which lives in its own process group."""

from __future__ import annotations

import asyncio
import contextlib
import os
import signal
import socket
import subprocess
import time
from pathlib import Path

import httpx
import pytest

from pad_service.modbus import FirmwareLink
from sim.padfw import PadfwSim
from sim.testing.pad import READY_RE, tland_command
from tests.pad_service.conftest import TIME_SCALE, wait_for
from sim.testing.ptyproxy import PtyProxy

EXIT_TIMEOUT_S = 15.0
NOT_OFF = "could not switch the heaters off"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_in_own_group(tmp_path: Path, *extra: str) -> tuple[subprocess.Popen[str], str, Path]:
    """``tland pad --sim`` as the leader of a new process group, like a shell's foreground job."""
    data = tmp_path / "data"
    log_path = tmp_path / "pad.log"
    cmd = [*tland_command(), "pad", "--sim", "--pad-id", "pad-stop", "--data-dir", str(data),
           "--time-scale", f"{TIME_SCALE:g}", "--zenoh-listen", f"tcp/127.0.0.1:{_free_port()}",
           "--http", "127.0.0.1:0", *extra]
    with open(log_path, "w") as log:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=log, text=True, cwd=str(tmp_path),
                                env={**os.environ, "PYTHONUNBUFFERED": "1"}, start_new_session=True)
    deadline = time.monotonic() + 60
    assert proc.stdout is not None
    for line in proc.stdout:
        m = READY_RE.match(line)
        if m:
            return proc, m.group(1), log_path
        if time.monotonic() > deadline:
            break
    proc.kill()
    raise AssertionError(f"pad not ready:\n{log_path.read_text()[-2000:]}")


def heating(http_url: str) -> bool:
    st = httpx.get(http_url + "/api/status", timeout=5).json()
    return st["total_power_w"] > 0.2 and any(m["enabled"] for m in st["markers"])


def stop_group(proc: subprocess.Popen[str], sig: signal.Signals) -> int:
    os.killpg(proc.pid, sig)  # the service and everything in its group, as a terminal does
    try:
        return proc.wait(EXIT_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        raise


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signal_to_the_process_group_switches_the_heaters_off_before_the_firmware_stops(tmp_path, sig):
    proc, http_url, log_path = start_in_own_group(tmp_path)
    pid_file = tmp_path / "data" / "padfw-sim.pid"
    fw_pid = int(pid_file.read_text())
    try:
        assert os.getpgid(fw_pid) != os.getpgid(proc.pid), "padfw-sim must run in its own process group"
        wait_for(lambda: heating(http_url), 20, "the pad heating")
        rc = stop_group(proc, sig)
    finally:
        _kill_leftovers(proc, fw_pid)
    log = log_path.read_text()
    assert rc == 0, log[-2000:]
    assert NOT_OFF not in log, log[-2000:]
    assert "heaters switched off (the firmware acknowledged" in log
    # ... and padfw-sim was stopped by the service after that, not left behind
    assert log.index("heaters switched off") < log.rindex("pad service stopped")
    assert not Path(f"/proc/{fw_pid}").exists() or _zombie(fw_pid)
    assert not pid_file.exists()


def _kill_leftovers(proc: subprocess.Popen[str], fw_pid: int) -> None:
    """A failed assertion must not leave the service or its firmware running."""
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(5)
    if Path(f"/proc/{fw_pid}").exists() and not _zombie(fw_pid):
        with contextlib.suppress(ProcessLookupError):
            os.kill(fw_pid, signal.SIGKILL)


def _zombie(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split(")")[1].split()[0] == "Z"
    except OSError:
        return True


def test_the_firmware_holds_every_channel_off_after_the_service_stopped(tmp_path):
    """Observed at the firmware itself: a padfw-sim the test owns (outside the service's group),
    reached through a pty proxy; after the service exits its registers say heaters off."""
    with PadfwSim(time_scale=TIME_SCALE) as fw:
        proxy = PtyProxy(os.path.realpath(fw.port))
        try:
            proc, http_url, log_path = start_in_own_group(tmp_path, "--firmware-port", proxy.path)
            try:
                wait_for(lambda: heating(http_url), 20, "the pad heating")
                assert stop_group(proc, signal.SIGINT) == 0
            finally:
                if proc.poll() is None:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait(5)
        finally:
            proxy.close()
        assert NOT_OFF not in log_path.read_text()

        async def registers() -> tuple[list[int], float]:
            link = FirmwareLink(port=fw.port, timeout_s=0.5)
            await link.connect()
            try:
                enables = [(await link.read_holding(link.rm.holding(f"ch{n}.enable").address, 1))[0]
                           for n in range(link.rm.channels)]
                reg = link.rm.holding("power_limit_w")
                limit = reg.decode(await link.read_holding(reg.address, reg.words))
                return enables, limit
            finally:
                link.close()

        enables, limit_w = asyncio.run(registers())
        assert enables == [0] * len(enables) and limit_w == 0.0
