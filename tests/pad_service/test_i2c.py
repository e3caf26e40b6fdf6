"""The INA226 and MLX90614 drivers against the simulated SMBus (register-level chip models)."""

from __future__ import annotations

import errno

import pytest

from pad_service.errors import SensorBusError, SensorDataError
from pad_service.i2c import INA226, MLX90614, crc8_smbus, ina226_calibration
from sim.padbus import SimINA226, SimMLX90614, SimSMBus

SHUNT_OHM = 0.01
MAX_CURRENT_A = 4.0


def test_pec_matches_the_mlx90614_datasheet_example():
    # Datasheet example: SA 0x5A read of RAM 0x07 returns LSB 0xD2, MSB 0x3A, PEC 0x30.
    assert crc8_smbus([0xB4, 0x07, 0xB5, 0xD2, 0x3A]) == 0x30


def test_ina226_calibration_follows_the_datasheet_equation():
    cal, lsb = ina226_calibration(0.002, 10.0)
    # Current_LSB = 10 A / 2^15 = 305.2 uA; CAL = 0.00512 / (305.2e-6 * 0.002) = 8388
    assert cal == 8388
    assert lsb == pytest.approx(10.0 / 32768, rel=1e-3)
    with pytest.raises(ValueError):
        ina226_calibration(0.0, 1.0)


def _ina(bus_v=12.0, current_a=0.5):
    truth = {"v": bus_v, "i": current_a}
    chip = SimINA226(lambda: (truth["v"], truth["i"]), shunt_ohm=SHUNT_OHM)
    drv = INA226(SimSMBus([chip]), shunt_ohm=SHUNT_OHM, max_current_a=MAX_CURRENT_A)
    return truth, chip, drv


@pytest.mark.parametrize("bus_v,current_a", [(12.0, 0.5), (11.4, 0.83), (12.6, 0.0), (12.0, 2.9)])
def test_ina226_reads_supply_power_through_the_calibration_register(bus_v, current_a):
    truth, chip, drv = _ina(bus_v, current_a)
    drv.configure()
    assert chip.regs[0x05] == drv.calibration  # the driver really wrote CAL
    r = drv.read()
    assert r.bus_voltage_v == pytest.approx(bus_v, abs=2e-3)
    assert r.current_a == pytest.approx(current_a, abs=2 * drv.current_lsb_a + 1e-3)
    assert r.power_w == pytest.approx(bus_v * current_a, abs=0.02 + 0.01 * bus_v * current_a)
    assert r.shunt_voltage_v == pytest.approx(current_a * SHUNT_OHM, abs=5e-6)


def test_ina226_words_are_big_endian_on_the_wire():
    _, chip, drv = _ina(12.0, 1.0)
    drv.configure()
    raw = chip.read(0xFE, 2)
    assert raw == [0x54, 0x49]  # "TI", MSB first


def test_ina226_flags_math_overflow():
    _, chip, drv = _ina()
    drv.configure()
    chip.force_overflow = True
    with pytest.raises(SensorDataError, match="overflow"):
        drv.read()


def test_ina226_notices_a_chip_reset_that_lost_the_calibration():
    _, chip, drv = _ina()
    drv.configure()
    chip.chip_reset()
    with pytest.raises(SensorDataError, match="calibration"):
        drv.read()
    drv.configure()
    assert drv.read().power_w > 0


def test_ina226_missing_acknowledge_is_a_bus_error():
    _, chip, drv = _ina()
    chip.nack = True
    with pytest.raises(SensorBusError) as info:
        drv.configure()
    assert isinstance(info.value.__cause__, OSError) and info.value.__cause__.errno == errno.EREMOTEIO


def test_ina226_refuses_a_chip_with_the_wrong_manufacturer_id():
    class Impostor(SimINA226):
        def read(self, register, length):
            return [0x12, 0x34] if register == 0xFE else super().read(register, length)
    drv = INA226(SimSMBus([Impostor(lambda: (12.0, 0.1))]))
    with pytest.raises(SensorDataError, match="manufacturer"):
        drv.configure()


def _mlx(obj_c=14.5, amb_c=19.0):
    truth = {"o": obj_c, "a": amb_c}
    chip = SimMLX90614(lambda: (truth["o"], truth["a"]))
    return truth, chip, MLX90614(SimSMBus([chip]))


@pytest.mark.parametrize("obj_c,amb_c", [(14.5, 19.0), (-12.3, -5.0), (48.2, 35.0)])
def test_mlx90614_object_and_ambient_temperatures(obj_c, amb_c):
    _, _, drv = _mlx(obj_c, amb_c)
    r = drv.read()
    assert r.object_temp_c == pytest.approx(obj_c, abs=0.011)  # 0.02 K/LSB
    assert r.ambient_temp_c == pytest.approx(amb_c, abs=0.011)


def test_mlx90614_error_flag_is_a_data_error():
    _, chip, drv = _mlx()
    chip.error_flag = True
    with pytest.raises(SensorDataError, match="error flag"):
        drv.object_temp_c()
    assert drv.ambient_temp_c() == pytest.approx(19.0, abs=0.02)


def test_mlx90614_corrupted_transfer_fails_the_pec_check():
    _, chip, drv = _mlx()
    chip.corrupt_pec = True
    with pytest.raises(SensorBusError, match="PEC"):
        drv.read()
    assert MLX90614(SimSMBus([chip]), check_pec=False).object_temp_c() == pytest.approx(14.5, abs=0.02)


def test_mlx90614_missing_device_is_a_bus_error():
    drv = MLX90614(SimSMBus([]))
    with pytest.raises(SensorBusError, match="no acknowledge"):
        drv.read()
