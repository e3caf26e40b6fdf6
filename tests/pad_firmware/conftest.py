"""Fixtures for the pad firmware integration tests: a real firmware process on a real
pseudo-terminal, and a pymodbus RTU client on it.

Every test that takes `padfw`, `client` (or their fast_ variants) runs twice, once per `target`:
"host" is padfw-sim (the core built for x86 with sanitizers), "qemu" the same core sources built
for ARMv6-M (Cortex-M0+) running on QEMU's mps2-an385 (pad_firmware/ports/qemu_mps2/).

When a QEMU firmware of those fixtures stops, it must have reported nothing on UART1 (no hard
fault, no stack overflow) and its stack high-water mark (sim_stack_peak_b) must be below its
stack size; the deepest one of the session goes into STACK_JSON under pytest's base temporary
directory and into the terminal summary ("QEMU firmware stack high-water mark: ...")."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest
from pymodbus.client import ModbusSerialClient

from protocol.regmap import RegisterMap, Table, load_register_map
from sim.padfw import PadfwBuildError, PadfwSim, build_padfw
from sim.padqemu import QEMU, QEMU_IMAGE, UP_LINE, PadfwQemu, build_padfw_qemu

BAUD = 115200
UNIT = 1
STACK_JSON = "qemu_stack_high_water.json"


@pytest.fixture(scope="session")
def padfw_binary():
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    try:
        return build_padfw()
    except PadfwBuildError as exc:
        pytest.fail(f"pad firmware does not build: {exc}")


@pytest.fixture(scope="session")
def regmap() -> RegisterMap:
    return load_register_map()


def make_client(port: str) -> ModbusSerialClient:
    client = ModbusSerialClient(port=port, baudrate=BAUD, timeout=1.0, retries=1)
    assert client.connect(), f"cannot open {port}"
    return client


def cross_image(name: str = QEMU_IMAGE) -> Path:
    """A cross image of the QEMU port, built if stale; fails the test without QEMU or the build."""
    if shutil.which(QEMU) is None:
        pytest.fail(f"{QEMU} not installed (Debian: qemu-system-arm; make system-deps installs it as root)")
    try:
        return build_padfw_qemu(image=name)
    except PadfwBuildError as exc:
        pytest.fail(f"pad firmware does not cross-build {name} for QEMU: {exc}")


@pytest.fixture(scope="session")
def qemu_image():
    return cross_image()


class StackHighWater:
    """The deepest stack any QEMU firmware of the session used, as it read at the end of its test."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.peak_b = 0
        self.size_b = 0
        self.firmwares = 0

    def add(self, peak_b: int, size_b: int) -> None:
        self.firmwares += 1
        if peak_b >= self.peak_b:
            self.peak_b, self.size_b = peak_b, size_b
        self.path.write_text(json.dumps({"peak_b": self.peak_b, "size_b": self.size_b, "firmwares": self.firmwares}))

    def summary(self) -> str:
        return (f"QEMU firmware stack high-water mark: {self.peak_b} of {self.size_b} B "
                f"(deepest of {self.firmwares} firmware runs; {self.path})")


_STACK_KEY = pytest.StashKey[StackHighWater]()


@pytest.fixture(scope="session")
def stack_high_water(request, tmp_path_factory) -> StackHighWater:
    record = StackHighWater(tmp_path_factory.getbasetemp() / STACK_JSON)
    request.config.stash[_STACK_KEY] = record
    return record


def pytest_terminal_summary(terminalreporter, exitstatus, config) -> None:
    record = config.stash.get(_STACK_KEY, None)
    if record is not None and record.firmwares:
        terminalreporter.write_line(record.summary())


def read_stack_b(sim: PadfwQemu, regmap: RegisterMap) -> dict[str, int]:
    """sim_stack_peak_b and sim_stack_size_b of a running QEMU firmware, on a client of its own."""
    size, peak = regmap.input("sim_stack_size_b"), regmap.input("sim_stack_peak_b")
    start, end = min(size.address, peak.address), max(size.address, peak.address) + 1
    c = make_client(sim.port)
    try:
        rr = c.read_input_registers(start, count=end - start, device_id=UNIT)
    finally:
        c.close()
    assert not rr.isError(), f"reading the stack registers of {sim!r}: {rr}; UART1: {sim.fault_report()}"
    return regmap.decode_block(Table.INPUT, start, rr.registers)


@pytest.fixture(scope="session", params=["host", "qemu"])
def target(request) -> str:
    return request.param


@pytest.fixture
def firmware_factory(target, request):
    """Makes (unstarted) firmware processes of the test's target."""
    if target == "qemu":
        image = request.getfixturevalue("qemu_image")
        return lambda **kw: PadfwQemu(image=image, **kw)
    binary = request.getfixturevalue("padfw_binary")
    return lambda **kw: PadfwSim(binary=binary, **kw)


def _stop_checked(sim, regmap: RegisterMap, stack_high_water: StackHighWater) -> None:
    qemu = isinstance(sim, PadfwQemu)
    try:
        stack = read_stack_b(sim, regmap) if qemu and sim.running else None
    finally:
        code = sim.stop()
    assert code == 0, f"{sim!r} exited with {code}; its stderr: {sim.log_tail()}"
    if not qemu:  # its stderr outlives the run, in memory (its file was unlinked at the start)
        assert "padfw-sim: firmware" in sim.log_tail(), sim.log_tail()
    if qemu:
        # UART1's words outlive the run, in memory (its file was unlinked at the start)
        assert UP_LINE in sim.diagnostics(), f"UART1 kept: {sim.diagnostics()!r}"
        assert sim.fault_report() == "", f"the firmware reported on UART1: {sim.fault_report()}"
        peak_b, size_b = stack["sim_stack_peak_b"], stack["sim_stack_size_b"]
        stack_high_water.add(peak_b, size_b)
        assert 0 < peak_b < size_b, f"stack high-water mark {peak_b} B of a {size_b} B stack"


@pytest.fixture
def padfw(firmware_factory, regmap, stack_high_water):
    """A fresh firmware at time scale 1."""
    sim = firmware_factory(time_scale=1.0).start()
    yield sim
    _stop_checked(sim, regmap, stack_high_water)


@pytest.fixture
def fast_padfw(firmware_factory, regmap, stack_high_water):
    """The firmware at 20x: physics fast, Modbus and the watchdog still in real time."""
    sim = firmware_factory(time_scale=20.0).start()
    yield sim
    _stop_checked(sim, regmap, stack_high_water)


@pytest.fixture
def client(padfw):
    c = make_client(padfw.port)
    yield c
    c.close()


@pytest.fixture
def fast_client(fast_padfw):
    c = make_client(fast_padfw.port)
    yield c
    c.close()
