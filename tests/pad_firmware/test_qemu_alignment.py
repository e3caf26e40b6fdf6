"""The QEMU port traps a misaligned access, as the Cortex-M0+ it stands for would.

QEMU's mps2-an385 is a Cortex-M3, on which an unaligned LDR simply works unless CCR.UNALIGN_TRP
is set; startup.c sets it. padfw-qemu-unaligned.elf has the same startup.c and linker script as
padfw-qemu.elf and one misaligned 32-bit load in main() (ports/qemu_mps2/unaligned_probe.c).
That the normal image never faults is checked whenever a QEMU firmware of the other tests stops
(conftest._stop_checked)."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

from sim.padqemu import UNALIGNED_IMAGE, qemu_command

from .conftest import cross_image

EXIT_TIMEOUT_S = 10.0
CFSR_UNALIGNED = 1 << 24  # UFSR (CFSR bits 16..31) bit 8: UNALIGNED
NM = "arm-none-eabi-nm"
REPORT = re.compile(r"HARD FAULT pc=0x(?P<pc>[0-9a-f]{8}) .*\bcfsr=0x(?P<cfsr>[0-9a-f]{8})")


@pytest.fixture(scope="module")
def unaligned_image() -> Path:
    return cross_image(UNALIGNED_IMAGE)


def symbol_range(image: Path, name: str) -> range:
    """Addresses of a function in an ELF image (the Thumb bit cleared)."""
    if shutil.which(NM) is None:
        pytest.fail(f"{NM} not installed (Debian: binutils-arm-none-eabi, with gcc-arm-none-eabi)")
    out = subprocess.run([NM, "--print-size", "--defined-only", str(image)], capture_output=True, text=True,
                         check=True).stdout
    for line in out.splitlines():
        fields = line.split()
        if len(fields) == 4 and fields[3] == name and fields[2] in "Tt":
            start = int(fields[0], 16) & ~1
            return range(start, start + int(fields[1], 16))
    raise AssertionError(f"no function {name} in {image}")


def run_to_exit(image: Path, tmp_path: Path) -> tuple[int, str]:
    """Run image under QEMU until it exits (a reset, with -no-reboot); its code and UART1."""
    diag = tmp_path / "uart1.txt"
    with open(tmp_path / "qemu.log", "wb") as log:
        proc = subprocess.Popen(qemu_command(image, diag), stdin=subprocess.DEVNULL, stdout=log, stderr=log)
        try:
            code = proc.wait(EXIT_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            code = None
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    text = diag.read_text(errors="replace") if diag.exists() else ""
    assert code is not None, f"QEMU did not exit within {EXIT_TIMEOUT_S} s; UART1: {text!r}"
    return code, text


def test_misaligned_word_load_hard_faults_in_main(unaligned_image, tmp_path):
    code, uart1 = run_to_exit(unaligned_image, tmp_path)
    assert "NO FAULT" not in uart1, f"the misaligned load went through: {uart1!r}"
    report = REPORT.search(uart1)
    assert report, f"no HARD FAULT report on UART1: {uart1!r}"
    cfsr = int(report["cfsr"], 16)
    assert cfsr & CFSR_UNALIGNED, f"CFSR {cfsr:#010x} lacks UNALIGNED (bit 24): {report[0]}"
    pc = int(report["pc"], 16)
    main = symbol_range(unaligned_image, "main")
    assert pc in main, f"faulting pc {pc:#010x} is outside main [{main.start:#x}, {main.stop:#x})"
    assert code == 0, f"QEMU exited with {code} (a guest reset under -no-reboot exits 0); UART1: {uart1!r}"
