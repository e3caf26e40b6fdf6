"""Fixtures for the pad firmware integration tests: a real firmware process on a real
pseudo-terminal, and a pymodbus RTU client on it.

Every test that takes `padfw`, `client` (or their fast_ variants) runs twice, once per `target`:
"host" is padfw-sim (the core built for x86 with sanitizers), "qemu" the same core sources built
for ARMv6-M (Cortex-M0+) running on QEMU's mps2-an385 (pad_firmware/ports/qemu_mps2/)."""

from __future__ import annotations

import shutil

import pytest
from pymodbus.client import ModbusSerialClient

from protocol.regmap import RegisterMap, load_register_map
from sim.padfw import PadfwBuildError, PadfwSim, build_padfw
from sim.padqemu import QEMU, PadfwQemu, build_padfw_qemu

BAUD = 115200
UNIT = 1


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


@pytest.fixture(scope="session")
def qemu_image():
    if shutil.which(QEMU) is None:
        pytest.fail(f"{QEMU} not installed (Debian: qemu-system-arm; make system-deps installs it as root)")
    try:
        return build_padfw_qemu()
    except PadfwBuildError as exc:
        pytest.fail(f"pad firmware does not cross-build for QEMU: {exc}")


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


def _stop_checked(sim) -> None:
    code = sim.stop()
    assert code == 0, f"{sim!r} exited with {code}; log {sim.log_path}"
    if isinstance(sim, PadfwQemu):
        assert sim.fault_report() == "", f"the firmware reported on UART1: {sim.fault_report()}"


@pytest.fixture
def padfw(firmware_factory):
    """A fresh firmware at time scale 1."""
    sim = firmware_factory(time_scale=1.0).start()
    yield sim
    _stop_checked(sim)


@pytest.fixture
def fast_padfw(firmware_factory):
    """The firmware at 20x: physics fast, Modbus and the watchdog still in real time."""
    sim = firmware_factory(time_scale=20.0).start()
    yield sim
    _stop_checked(sim)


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
