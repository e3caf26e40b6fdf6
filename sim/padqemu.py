"""padfw-qemu from Python: the pad firmware's core cross-compiled for ARMv6-M, on QEMU's
mps2-an385 machine with the plant model (pad_firmware/ports/qemu_mps2/).

It serves the same Modbus RTU (unit 1) as padfw-sim on a pseudo-terminal, whose master side is
the machine's UART0 (a pty of our own handed to QEMU as a serial device: QEMU's own ``-serial pty``
discards output while it believes no client holds the pty, which it re-checks once a second), and
behaves like padfw-sim: the plant runs ``time_scale`` times faster
than the emulated clock, which QEMU runs in real time, so Modbus timing and the heartbeat watchdog
stay in real time. UART1 carries the firmware's diagnostics (boot line, hard-fault reports) into a
file next to the log, never onto the Modbus line; a fault resets the machine, which
``-no-reboot`` turns into QEMU exiting.

Public API::

    build_padfw_qemu(*, force=False, image=QEMU_IMAGE) -> Path
        Configure (first time, with the Cortex-M0+ toolchain file, like `make firmware-cross`) and
        build padfw-qemu.elf (or another image of the port, e.g. UNALIGNED_IMAGE) into
        CROSS_BUILD_DIR (build/fw-cross, the Makefile's FW_CROSS; override with
        $TLAND_PADFW_CROSS_BUILD_DIR) when it is missing or stale.

    qemu_command(image, diag_path, *, uart0=("-serial", "null")) -> list[str]
        qemu-system-arm's argv for an image on the mps2-an385 machine: UART0 as `uart0` says,
        UART1 into diag_path, a reset exits (-no-reboot). PadfwQemu adds its pty and boot args.

    PadfwQemu(*, time_scale=1.0, ambient_c=20.0, seed=1, image=None, icount=None, ...)
        A PadfwSim (same lifecycle: start/stop/kill/restart/port/log_tail) running QEMU.
        The boot arguments go into the machine's memory with QEMU's generic loader before reset.
        icount: QEMU -icount value (e.g. "shift=0,sleep=off": one instruction per emulated ns,
        for counting instructions; the emulated clock then no longer follows real time).
          .diagnostics() -> str    what the firmware printed on UART1 (into an unlinked temporary
                                   file QEMU gets as an fdset, as padfw-sim's stderr: nothing
                                   is left behind), kept after it stopped
          .fault_report() -> str   the HARD FAULT / STACK OVERFLOW / panic lines, "" if none

    qemu_main(args) -> int         `tland firmware-sim --qemu`: print the pty path first, run
                                   until SIGTERM/SIGINT, exit 0

Errors: PadfwBuildError, PadfwSimError (as sim.padfw).
"""

from __future__ import annotations

import contextlib
import os
import re
import shutil
import select
import signal
import subprocess
import sys
import tempfile
import time
import tty
from collections.abc import Sequence
from pathlib import Path

from pymodbus.framer import FramerRTU

from sim.padfw import FIRMWARE_DIR, REPO, PadfwBuildError, PadfwSim, PadfwSimError, build_cmake_targets

__all__ = ["CROSS_BUILD_DIR", "QEMU_IMAGE", "UNALIGNED_IMAGE", "PadfwQemu", "build_padfw_qemu", "qemu_command",
           "qemu_main"]

CROSS_BUILD_DIR = Path(os.environ.get("TLAND_PADFW_CROSS_BUILD_DIR", REPO / "build" / "fw-cross"))
QEMU_IMAGE = "padfw-qemu.elf"
UNALIGNED_IMAGE = "padfw-qemu-unaligned.elf"  # one misaligned load in main(): must hard-fault
QEMU = "qemu-system-arm"
CROSS_CONFIGURE_ARGS = (f"-DCMAKE_TOOLCHAIN_FILE={FIRMWARE_DIR / 'cross' / 'cortex-m0plus.cmake'}",
                        "-DCMAKE_BUILD_TYPE=MinSizeRel")
# .sim_args in ports/qemu_mps2/mps2_an385.ld (the linker script asserts the address).
SIM_ARGS_ADDR = 0x21000000
SIM_ARGS_MAGIC = 0x51454D55
PTY_FDSET = 1
DIAG_FDSET = 2
UP_LINE = "padfw-qemu: firmware up"
FAULT_LINE = re.compile(r"^padfw-qemu: (?!firmware up).*$", re.MULTILINE)
PROBE_TIMEOUT_S = 10.0
PROBE_RESEND_S = 1.5
PROBE_QUIET_S = 0.3
# FC 08 (diagnostics) sub-function 0 (echo query data) to unit 1: answered with itself.
PROBE = bytes.fromhex("010800005150")


def _crc16(data: bytes) -> bytes:
    """The Modbus RTU CRC as it goes on the wire (pymodbus computes it byte-swapped, so big-endian)."""
    return FramerRTU.compute_CRC(data).to_bytes(2, "big")


def build_padfw_qemu(*, force: bool = False, image: str = QEMU_IMAGE) -> Path:
    """Build a cross image of the QEMU port (padfw-qemu.elf) if missing or stale; return its path."""
    if shutil.which("arm-none-eabi-gcc") is None:
        raise PadfwBuildError("arm-none-eabi-gcc is not installed (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi)")
    path = CROSS_BUILD_DIR / image
    build_cmake_targets(CROSS_BUILD_DIR, CROSS_CONFIGURE_ARGS, [image], [path], force=force)
    return path


def qemu_command(image: Path | str, diag_path: Path | str, *, uart0: Sequence[str] = ("-serial", "null")) -> list[str]:
    """qemu-system-arm on mps2-an385 running image: UART0 per uart0, UART1 into diag_path, and a
    reset (the fault handler's, qemu_panic's) ends QEMU instead of rebooting."""
    qemu = shutil.which(QEMU)
    if qemu is None:
        raise PadfwSimError(f"{QEMU} is not installed (Debian: qemu-system-arm; make system-deps installs it)")
    return [qemu, "-M", "mps2-an385", "-display", "none", "-monitor", "none", "-no-reboot", *uart0,
            "-serial", f"file:{diag_path}", "-kernel", str(image)]


class PadfwQemu(PadfwSim):
    """padfw-qemu under qemu-system-arm (see the module docstring)."""

    def __init__(self, *, image: Path | str | None = None, icount: str | None = None, **kwargs) -> None:
        if kwargs.get("port") or kwargs.get("emulate_line"):
            raise ValueError("padfw-qemu serves its own pty; port= and emulate_line= are padfw-sim options")
        super().__init__(**kwargs)
        self._image = Path(image) if image is not None else None
        self.icount = icount
        self._holder: int | None = None
        self._master: int | None = None
        self._pty_path = ""
        self._diag_w: int | None = None  # QEMU's end of UART1's file (closed here once QEMU has it)
        self._diag_r: int | None = None  # ours
        self._diag_text = ""

    def command(self) -> list[str]:
        image = self._image or build_padfw_qemu()
        self._open_diag()
        self._open_pty()
        words = (SIM_ARGS_MAGIC, round(self.time_scale * 10), round(self.ambient_c * 100) & 0xFFFFFFFF,
                 int(self.seed) & 0xFFFFFFFF)
        modbus = ["-add-fd", f"fd={self._diag_w},set={DIAG_FDSET}",  # UART1's, for qemu_command below
                  "-add-fd", f"fd={self._master},set={PTY_FDSET}", "-chardev",
                  f"serial,id=modbus,path=/dev/fdset/{PTY_FDSET}", "-serial", "chardev:modbus"]
        cmd = qemu_command(image, f"/dev/fdset/{DIAG_FDSET}", uart0=modbus)
        for i, word in enumerate(words):
            cmd += ["-device", f"loader,addr={SIM_ARGS_ADDR + 4 * i:#x},data={word:#x},data-len=4"]
        if self.icount:
            cmd += ["-icount", self.icount]
        return cmd + list(self.extra_args)

    def _open_diag(self) -> None:
        """UART1's file, unlinked at once: QEMU writes it through an fdset (a file chardev opens it
        write-only, so its descriptor is write-only too), we read it through our own."""
        self._close_diag()
        fd, name = tempfile.mkstemp(prefix="padfw-qemu-", suffix=".uart1")
        try:
            self._diag_w, self._diag_r = os.open(name, os.O_WRONLY), os.open(name, os.O_RDONLY)
        finally:
            os.close(fd)
            os.unlink(name)
        os.set_inheritable(self._diag_w, True)

    def _close_diag(self) -> None:
        for fd in (self._diag_w, self._diag_r):
            if fd is not None:
                os.close(fd)
        self._diag_w = self._diag_r = None

    def _open_pty(self) -> None:
        """A pty of our own: QEMU gets the master (as a plain serial device: QEMU's `-serial pty`
        polls whether a client holds the other side once a second and discards output meanwhile),
        clients the slave, which we hold open in raw mode as padfw-sim does."""
        self._close_pty()
        self._master, self._holder = os.openpty()
        tty.setraw(self._holder)
        os.set_blocking(self._holder, False)
        os.set_inheritable(self._master, True)
        self._pty_path = os.ttyname(self._holder)

    def _close_pty(self) -> None:
        for fd in (self._master, self._holder):
            if fd is not None:
                os.close(fd)
        self._master = self._holder = None

    def _spawn(self, cmd: list[str]) -> subprocess.Popen[bytes]:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=self._log, stdin=subprocess.DEVNULL,
                                pass_fds=(self._master, self._diag_w), start_new_session=self.new_session)
        os.close(self._master)  # QEMU has its copies
        os.close(self._diag_w)
        self._master = self._diag_w = None
        return proc

    def _await_port(self) -> str:
        """Wait for the boot line on UART1, then until the firmware answers an echo request on
        the pty, so a client's first request is not lost."""
        fd = self._holder
        probe = PROBE + _crc16(PROBE)
        deadline = time.monotonic() + PROBE_TIMEOUT_S
        # Nothing goes out before the firmware has enabled its UART: QEMU's CMSDK UART refuses
        # bytes until then, and bytes refused at boot can stay stuck in QEMU's character layer.
        while UP_LINE not in self.diagnostics():
            if time.monotonic() > deadline or not self.running:
                self.kill()
                raise PadfwSimError(f"padfw-qemu did not boot within {PROBE_TIMEOUT_S} s: "
                                    f"{self.diagnostics() or self.log_tail()}")
            time.sleep(0.01)
        got = b""
        resend_at = 0.0
        while probe not in got:
            now = time.monotonic()
            if now > deadline or not self.running:
                self.kill()
                raise PadfwSimError(f"padfw-qemu did not answer on {self._pty_path} within {PROBE_TIMEOUT_S} s: "
                                    f"{self.fault_report() or self.log_tail()}")
            if now >= resend_at:  # a pty QEMU has not seen opened yet is read a second later
                os.write(fd, probe)
                resend_at = now + PROBE_RESEND_S
            got += self._read_for(fd, 0.02)
        while self._read_for(fd, PROBE_QUIET_S):  # a second echo, if a resent probe got through too
            pass
        return self._pty_path

    @staticmethod
    def _read_for(fd: int, wait_s: float) -> bytes:
        ready, _, _ = select.select([fd], [], [], wait_s)
        if not ready:
            return b""
        with contextlib.suppress(BlockingIOError):
            return os.read(fd, 512)
        return b""

    def _finish(self) -> int:
        code = super()._finish()
        self._close_pty()
        self._diag_text = self.diagnostics()  # what it said stays readable (fault_report after a crash)
        self._close_diag()
        return code

    def diagnostics(self) -> str:
        """What the firmware wrote on UART1: live while it runs, kept in memory once it stopped."""
        if self._diag_r is None:
            return self._diag_text
        return os.pread(self._diag_r, os.fstat(self._diag_r).st_size, 0).decode(errors="replace")

    def fault_report(self) -> str:
        return "\n".join(FAULT_LINE.findall(self.diagnostics()))

    def __repr__(self) -> str:
        state = "running" if self.running else "stopped"
        return f"PadfwQemu(port={self._port!r}, time_scale={self.time_scale}, {state})"


def qemu_main(time_scale: float, ambient_c: float, seed: int) -> int:
    """``tland firmware-sim --qemu``: the pty path on the first line, then run until a signal."""
    stop = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda *_: stop.append(1))
    try:
        sim = PadfwQemu(time_scale=time_scale, ambient_c=ambient_c, seed=seed).start()
    except (ValueError, PadfwBuildError, PadfwSimError) as exc:
        print(f"tland firmware-sim --qemu: {exc}", flush=True, file=sys.stderr)
        return 2
    print(sim.port, flush=True)
    while not stop and sim.running:
        time.sleep(0.1)
    crashed = not sim.running
    code = sim.stop()
    report = sim.fault_report()
    if crashed or report:
        print(f"tland firmware-sim --qemu: QEMU exited with {code}: {report}", file=sys.stderr)
        return 1
    return 0
