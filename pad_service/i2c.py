"""I2C sensor drivers (smbus2), written against the datasheets.

INA226 (TI SBOS547): supply current/power monitor on the pad's 12 V input. Registers are 16-bit
big-endian words (MSB first on the wire, so ``read_word_data``'s little-endian result would be
byte-swapped; we use two-byte block transfers instead).

    0x00 configuration  (bit 15 reset; averaging, conversion times, mode; POR 0x4127)
    0x01 shunt voltage  signed, 2.5 uV/LSB
    0x02 bus voltage    1.25 mV/LSB
    0x03 power          Power_LSB = 25 x Current_LSB
    0x04 current        signed, Current_LSB
    0x05 calibration    CAL = 0.00512 / (Current_LSB x R_shunt)          (datasheet eq. 1)
    0x06 mask/enable    bit 3 CVRF conversion ready, bit 2 OVF math overflow
    0xFE manufacturer   0x5449 ("TI");   0xFF die id 0x2260

Current_LSB = max_expected_current / 2^15 (datasheet eq. 2).

MLX90614 (Melexis datasheet rev. 13): IR thermometer looking at the ground next to the pad,
the background the markers must stand out against. SMBus, default address 0x5A; RAM reads use
command 0x00 | address: 0x06 Ta (die/ambient), 0x07 Tobj1. A read returns LSB, MSB, PEC; the
value is 0.02 K/LSB; bit 15 set is the error flag. PEC is CRC-8 (polynomial x^8+x^2+x+1 = 0x07)
over the whole transaction: address+W, command, address+R, LSB, MSB.

The drivers take any object with smbus2.SMBus's ``read_i2c_block_data`` and
``write_i2c_block_data`` (the real bus, or :class:`sim.padbus.SimSMBus`), and raise only
:class:`~pad_service.errors.SensorBusError` / :class:`~pad_service.errors.SensorDataError`.
"""

from __future__ import annotations

import dataclasses
from typing import Protocol

from pad_service.errors import SensorBusError, SensorDataError


class SMBusLike(Protocol):
    def read_i2c_block_data(self, i2c_addr: int, register: int, length: int, force: bool | None = None) -> list[int]: ...

    def write_i2c_block_data(self, i2c_addr: int, register: int, data: list[int], force: bool | None = None) -> None: ...


# ---- INA226 -------------------------------------------------------------------------------

INA226_REG_CONFIG = 0x00
INA226_REG_SHUNT = 0x01
INA226_REG_BUS = 0x02
INA226_REG_POWER = 0x03
INA226_REG_CURRENT = 0x04
INA226_REG_CALIBRATION = 0x05
INA226_REG_MASK_ENABLE = 0x06
INA226_REG_MANUFACTURER = 0xFE
INA226_REG_DIE_ID = 0xFF
INA226_MANUFACTURER_ID = 0x5449
INA226_DIE_ID = 0x2260
INA226_SHUNT_LSB_V = 2.5e-6
INA226_BUS_LSB_V = 1.25e-3
INA226_CONFIG_RESET = 0x8000
# AVG=16 (010), VBUSCT=1.1 ms (100), VSHCT=1.1 ms (100), MODE=shunt+bus continuous (111).
INA226_CONFIG_DEFAULT = 0x4000 | (0b010 << 9) | (0b100 << 6) | (0b100 << 3) | 0b111
INA226_MASK_CVRF = 1 << 3
INA226_MASK_OVF = 1 << 2
INA226_DEFAULT_ADDRESS = 0x40


def ina226_calibration(shunt_ohm: float, max_current_a: float) -> tuple[int, float]:
    """``(CAL register value, Current_LSB in A)`` for a shunt and the largest expected current."""
    if not shunt_ohm > 0 or not max_current_a > 0:
        raise ValueError("shunt_ohm and max_current_a must be > 0")
    current_lsb_a = max_current_a / 32768.0
    cal = int(0.00512 / (current_lsb_a * shunt_ohm))
    if not 1 <= cal <= 0x7FFF:  # bit 15 of the calibration register is reserved
        raise ValueError(f"calibration {cal} out of range for shunt {shunt_ohm} ohm / {max_current_a} A")
    # Recompute the LSB the chip will actually use with the truncated CAL.
    return cal, 0.00512 / (cal * shunt_ohm)


def _s16(word: int) -> int:
    return word - 0x10000 if word & 0x8000 else word


@dataclasses.dataclass(frozen=True, kw_only=True)
class SupplyReading:
    bus_voltage_v: float
    current_a: float
    power_w: float
    shunt_voltage_v: float


class INA226:
    """Supply power monitor. ``configure()`` once (resets, writes config and calibration)."""

    def __init__(self, bus: SMBusLike, *, address: int = INA226_DEFAULT_ADDRESS, shunt_ohm: float = 0.01,
                 max_current_a: float = 4.0):
        self._bus = bus
        self.address = address
        self.shunt_ohm = shunt_ohm
        self.calibration, self.current_lsb_a = ina226_calibration(shunt_ohm, max_current_a)
        self.power_lsb_w = 25.0 * self.current_lsb_a

    def _read(self, reg: int) -> int:
        try:
            data = self._bus.read_i2c_block_data(self.address, reg, 2)
        except OSError as exc:
            raise SensorBusError(f"INA226@0x{self.address:02x}: read of register 0x{reg:02x} failed: {exc}") from exc
        if len(data) != 2:
            raise SensorBusError(f"INA226@0x{self.address:02x}: short read of register 0x{reg:02x}")
        return (data[0] << 8) | data[1]  # big-endian

    def _write(self, reg: int, value: int) -> None:
        try:
            self._bus.write_i2c_block_data(self.address, reg, [(value >> 8) & 0xFF, value & 0xFF])
        except OSError as exc:
            raise SensorBusError(f"INA226@0x{self.address:02x}: write of register 0x{reg:02x} failed: {exc}") from exc

    def configure(self, config: int = INA226_CONFIG_DEFAULT) -> None:
        maker = self._read(INA226_REG_MANUFACTURER)
        if maker != INA226_MANUFACTURER_ID:
            raise SensorDataError(f"INA226@0x{self.address:02x}: manufacturer id 0x{maker:04x}, expected 0x5449")
        self._write(INA226_REG_CONFIG, INA226_CONFIG_RESET)
        self._write(INA226_REG_CONFIG, config)
        self._write(INA226_REG_CALIBRATION, self.calibration)
        back = self._read(INA226_REG_CALIBRATION)
        if back != self.calibration:
            raise SensorDataError(f"INA226@0x{self.address:02x}: calibration reads back {back}, wrote {self.calibration}")

    def read(self) -> SupplyReading:
        mask = self._read(INA226_REG_MASK_ENABLE)  # reading clears CVRF
        if mask & INA226_MASK_OVF:
            raise SensorDataError(f"INA226@0x{self.address:02x}: math overflow (OVF): current or power exceeds the calibrated range")
        if self._read(INA226_REG_CALIBRATION) == 0:
            raise SensorDataError(f"INA226@0x{self.address:02x}: calibration register is 0 (chip was reset?)")
        shunt_v = _s16(self._read(INA226_REG_SHUNT)) * INA226_SHUNT_LSB_V
        bus_v = self._read(INA226_REG_BUS) * INA226_BUS_LSB_V
        current_a = _s16(self._read(INA226_REG_CURRENT)) * self.current_lsb_a
        power_w = self._read(INA226_REG_POWER) * self.power_lsb_w
        return SupplyReading(bus_voltage_v=bus_v, current_a=current_a, power_w=power_w, shunt_voltage_v=shunt_v)


# ---- MLX90614 -----------------------------------------------------------------------------

MLX90614_DEFAULT_ADDRESS = 0x5A
MLX90614_RAM_TA = 0x06
MLX90614_RAM_TOBJ1 = 0x07
MLX90614_LSB_K = 0.02
MLX90614_ERROR_FLAG = 0x8000
KELVIN_OFFSET = 273.15


def crc8_smbus(data: bytes | list[int]) -> int:
    """SMBus PEC: CRC-8, polynomial 0x07, initial value 0, no reflection."""
    crc = 0
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x07) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


@dataclasses.dataclass(frozen=True, kw_only=True)
class IrReading:
    object_temp_c: float
    ambient_temp_c: float


class MLX90614:
    """IR thermometer for the background (ground) temperature and the ambient (die) temperature."""

    # Datasheet: Tobj range -70..382.2 C, Ta -40..125 C.
    OBJECT_RANGE_C = (-70.0, 382.2)
    AMBIENT_RANGE_C = (-40.0, 125.0)

    def __init__(self, bus: SMBusLike, *, address: int = MLX90614_DEFAULT_ADDRESS, check_pec: bool = True):
        self._bus = bus
        self.address = address
        self.check_pec = check_pec

    def _read_ram_k(self, reg: int) -> float:
        command = 0x00 | reg
        try:
            data = self._bus.read_i2c_block_data(self.address, command, 3)
        except OSError as exc:
            raise SensorBusError(f"MLX90614@0x{self.address:02x}: read of RAM 0x{reg:02x} failed: {exc}") from exc
        if len(data) != 3:
            raise SensorBusError(f"MLX90614@0x{self.address:02x}: short read of RAM 0x{reg:02x}")
        lsb, msb, pec = data
        if self.check_pec:
            expected = crc8_smbus([self.address << 1, command, (self.address << 1) | 1, lsb, msb])
            if pec != expected:
                raise SensorBusError(f"MLX90614@0x{self.address:02x}: PEC 0x{pec:02x} != 0x{expected:02x} (corrupted transfer)")
        word = (msb << 8) | lsb
        if word & MLX90614_ERROR_FLAG:
            raise SensorDataError(f"MLX90614@0x{self.address:02x}: error flag set in RAM 0x{reg:02x} (0x{word:04x})")
        return word * MLX90614_LSB_K

    def object_temp_c(self) -> float:
        t = self._read_ram_k(MLX90614_RAM_TOBJ1) - KELVIN_OFFSET
        lo, hi = self.OBJECT_RANGE_C
        if not lo <= t <= hi:
            raise SensorDataError(f"MLX90614@0x{self.address:02x}: object temperature {t:.2f} C outside {lo}..{hi} C")
        return t

    def ambient_temp_c(self) -> float:
        t = self._read_ram_k(MLX90614_RAM_TA) - KELVIN_OFFSET
        lo, hi = self.AMBIENT_RANGE_C
        if not lo <= t <= hi:
            raise SensorDataError(f"MLX90614@0x{self.address:02x}: ambient temperature {t:.2f} C outside {lo}..{hi} C")
        return t

    def read(self) -> IrReading:
        return IrReading(object_temp_c=self.object_temp_c(), ambient_temp_c=self.ambient_temp_c())
