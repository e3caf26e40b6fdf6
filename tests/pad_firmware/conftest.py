"""Fixtures for the pad firmware integration tests: a real padfw-sim process on a real
pseudo-terminal, and a pymodbus RTU client on it."""

from __future__ import annotations

import shutil

import pytest
from pymodbus.client import ModbusSerialClient

from protocol.regmap import RegisterMap, load_register_map
from sim.padfw import PadfwBuildError, PadfwSim, build_padfw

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


@pytest.fixture
def padfw(padfw_binary, request):
    """A fresh padfw-sim (time scale from @pytest.mark.parametrize-able `padfw_time_scale`)."""
    scale = getattr(request, "param", 1.0)
    sim = PadfwSim(time_scale=scale, binary=padfw_binary)
    sim.start()
    yield sim
    code = sim.stop()
    assert code == 0, f"padfw-sim exited with {code}; log {sim.log_path}"


@pytest.fixture
def fast_padfw(padfw_binary):
    """padfw-sim at 20x: physics fast, Modbus and the watchdog still in real time."""
    with PadfwSim(time_scale=20.0, binary=padfw_binary) as sim:
        yield sim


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
