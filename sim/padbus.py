"""A simulated SMBus with register-level models of the INA226 and the MLX90614.

The drivers in :mod:`pad_service.i2c` run unchanged against it: the chips keep their registers,
compute current and power from the calibration register exactly as the INA226 datasheet says
(Current = Shunt x CAL / 2048, Power = Current x Bus / 20000), and the MLX90614 returns
LSB, MSB and a CRC-8 PEC. The physical truth comes from callables (in ``tland pad --sim`` the
padfw-sim plant), and faults can be injected: a missing acknowledge, the error flag, a bad PEC,
math overflow, a chip reset.

A missing device raises ``OSError(errno.EREMOTEIO)`` as the Linux i2c-dev driver does.
"""

from __future__ import annotations

import errno
import threading
from collections.abc import Callable

from pad_service.i2c import (
    INA226_DIE_ID,
    INA226_MANUFACTURER_ID,
    INA226_MASK_CVRF,
    INA226_MASK_OVF,
    KELVIN_OFFSET,
    MLX90614_ERROR_FLAG,
    crc8_smbus,
)


class SimDevice:
    address: int
    nack: bool = False

    def read(self, register: int, length: int) -> list[int]:
        raise NotImplementedError

    def write(self, register: int, data: list[int]) -> None:
        raise NotImplementedError


class SimSMBus:
    """Drop-in for ``smbus2.SMBus`` (the block-transfer subset the drivers use). Thread-safe."""

    def __init__(self, devices: list[SimDevice] | None = None):
        self._devices: dict[int, SimDevice] = {}
        self._lock = threading.Lock()
        for d in devices or []:
            self.attach(d)

    def attach(self, device: SimDevice) -> None:
        self._devices[device.address] = device

    def _device(self, addr: int) -> SimDevice:
        dev = self._devices.get(addr)
        if dev is None or dev.nack:
            raise OSError(errno.EREMOTEIO, f"no acknowledge from 0x{addr:02x}")
        return dev

    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int, force: bool | None = None) -> list[int]:
        with self._lock:
            return self._device(i2c_addr).read(register, length)

    def write_i2c_block_data(self, i2c_addr: int, register: int, data: list[int], force: bool | None = None) -> None:
        with self._lock:
            self._device(i2c_addr).write(register, list(data))

    def close(self) -> None:
        pass


class SimINA226(SimDevice):
    """INA226 on a shunt; the truth is ``source() -> (bus_voltage_v, current_a)``."""

    def __init__(self, source: Callable[[], tuple[float, float]], *, address: int = 0x40, shunt_ohm: float = 0.01):
        self.address = address
        self.shunt_ohm = shunt_ohm
        self.source = source
        self.force_overflow = False
        self.nack = False
        self.regs: dict[int, int] = {}
        self._reset()

    def _reset(self) -> None:
        self.regs = {0x00: 0x4127, 0x05: 0, 0x06: 0, 0x07: 0}

    def _convert(self) -> None:
        bus_v, current_a = self.source()
        shunt_raw = int(round(current_a * self.shunt_ohm / 2.5e-6))
        shunt_raw = max(-32768, min(32767, shunt_raw))
        bus_raw = max(0, min(0x7FFF, int(round(bus_v / 1.25e-3))))
        cal = self.regs[0x05]
        current_raw = (shunt_raw * cal) // 2048
        overflow = self.force_overflow or not -32768 <= current_raw <= 32767
        current_raw = max(-32768, min(32767, current_raw))
        power_raw = abs(current_raw) * bus_raw // 20000
        overflow = overflow or power_raw > 0xFFFF
        self.regs[0x01] = shunt_raw & 0xFFFF
        self.regs[0x02] = bus_raw
        self.regs[0x03] = min(power_raw, 0xFFFF)
        self.regs[0x04] = current_raw & 0xFFFF
        self.regs[0x06] = (self.regs[0x06] & ~(INA226_MASK_OVF | INA226_MASK_CVRF)) | INA226_MASK_CVRF | (INA226_MASK_OVF if overflow else 0)

    def read(self, register: int, length: int) -> list[int]:
        if register == 0xFE:
            word = INA226_MANUFACTURER_ID
        elif register == 0xFF:
            word = INA226_DIE_ID
        elif register in (0x01, 0x02, 0x03, 0x04, 0x06):
            if register == 0x06:
                self._convert()
            word = self.regs[register]
            if register == 0x06:
                self.regs[0x06] &= ~INA226_MASK_CVRF  # reading mask/enable clears CVRF
        elif register in self.regs:
            word = self.regs[register]
        else:
            raise OSError(errno.EIO, f"INA226: no register 0x{register:02x}")
        return [(word >> 8) & 0xFF, word & 0xFF][:length]

    def write(self, register: int, data: list[int]) -> None:
        if len(data) != 2:
            raise OSError(errno.EIO, "INA226: registers are 16-bit")
        word = (data[0] << 8) | data[1]
        if register == 0x00:
            if word & 0x8000:
                self._reset()
            else:
                self.regs[0x00] = word
        elif register == 0x05:
            self.regs[0x05] = word & 0x7FFF
        elif register in (0x06, 0x07):
            self.regs[register] = word
        else:
            raise OSError(errno.EIO, f"INA226: register 0x{register:02x} is read-only")

    def chip_reset(self) -> None:
        """As after a brown-out: calibration back to 0."""
        self._reset()


class SimMLX90614(SimDevice):
    """MLX90614; the truth is ``source() -> (object_temp_c, ambient_temp_c)``."""

    def __init__(self, source: Callable[[], tuple[float, float]], *, address: int = 0x5A):
        self.address = address
        self.source = source
        self.error_flag = False
        self.corrupt_pec = False
        self.nack = False

    def read(self, register: int, length: int) -> list[int]:
        obj_c, amb_c = self.source()
        if register == 0x07:
            value_c = obj_c
        elif register == 0x06:
            value_c = amb_c
        elif register == 0x08:
            value_c = obj_c
        else:
            raise OSError(errno.EIO, f"MLX90614: command 0x{register:02x} not simulated")
        word = int(round((value_c + KELVIN_OFFSET) / 0.02)) & 0x7FFF
        if self.error_flag and register in (0x07, 0x08):
            word = MLX90614_ERROR_FLAG | 0x7FFF
        lsb, msb = word & 0xFF, (word >> 8) & 0xFF
        pec = crc8_smbus([self.address << 1, register, (self.address << 1) | 1, lsb, msb])
        if self.corrupt_pec:
            pec ^= 0x5A
        return [lsb, msb, pec][:length]

    def write(self, register: int, data: list[int]) -> None:
        raise OSError(errno.EIO, "MLX90614: EEPROM writes are not simulated")
