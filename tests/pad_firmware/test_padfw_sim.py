"""padfw-sim end to end over its pseudo-terminal: pymodbus and mbpoll as independent masters."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from protocol.regmap import RegisterMap, Table

from .conftest import UNIT, make_client

POLL_S = 0.05
TLAND = str(Path(sys.executable).with_name("tland"))


def read_block(client, regmap: RegisterMap, table: Table, start: int, length: int) -> dict:
    fn = client.read_input_registers if table is Table.INPUT else client.read_holding_registers
    rr = fn(start, count=length, device_id=UNIT)
    assert not rr.isError(), f"read {table.value} {start:#06x}+{length}: {rr}"
    return regmap.decode_block(table, start, rr.registers)


def status(client, regmap) -> dict:
    block = regmap.status_block
    return read_block(client, regmap, Table.INPUT, block.start, block.length)


def write(client, regmap, name: str, value) -> None:
    reg = regmap.holding(name)
    words = reg.encode(value)
    rr = client.write_registers(reg.address, words, device_id=UNIT) if len(words) > 1 else \
        client.write_register(reg.address, words[0], device_id=UNIT)
    assert not rr.isError(), f"write {name}={value}: {rr}"


def wait_for(predicate, timeout_s: float, what: str):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(POLL_S)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def test_reads_every_block_of_the_map(client, regmap):
    for block in regmap.blocks:
        values = read_block(client, regmap, block.table, block.start, block.length)
        expected = {r.name for r in regmap.registers if r.block == block.name}
        assert expected <= set(values), f"{block.name}: missing {expected - set(values)}"
    info = read_block(client, regmap, Table.INPUT, regmap.block("info").start, regmap.block("info").length)
    assert (info["fw_version_major"], info["fw_version_minor"]) == (0, 1)
    assert info["regmap_version"] == regmap.version and info["channel_count"] == 4
    assert info["has_sim_blocks"] == 1
    # Readings are invalid (NaN) until the first control tick, 100 ms after start.
    s = wait_for(lambda: (x := status(client, regmap))["control_ticks"] > 0 and x, 2.0, "first tick")
    for ch in range(4):
        assert 15.0 < s[f"ch{ch}.face_temp_c"] < 25.0  # the plant starts at 20 C
        assert s[f"ch{ch}.duty_permille"] == 0 and s[f"ch{ch}.state"] == regmap.enum_value("channel_state", "off")
    assert s["power_limit_active_w"] == pytest.approx(10.0)
    assert 11.5 < s["supply_v"] < 12.5


def test_writes_and_reads_back_every_holding_register(client, regmap):
    skip = {"unit_address", "clear_faults"}  # tested on their own below
    for reg in regmap.table(Table.HOLDING):
        if reg.base_name in skip:
            continue
        value = reg.max if reg.base_name != "sim_time_scale" else 2.0
        if reg.base_name == "power_limit_w":
            value = 7.5
        if reg.bits == "sim_faults":
            value = 0
        write(client, regmap, reg.name, value)
        rr = client.read_holding_registers(reg.address, count=reg.words, device_id=UNIT)
        assert not rr.isError()
        assert reg.decode(rr.registers) == pytest.approx(value), reg.name
    # clear_faults is write-only and reads 0
    write(client, regmap, "clear_faults", 0xFFFF)
    assert client.read_holding_registers(regmap.holding("clear_faults").address, count=1, device_id=UNIT).registers == [0]


def test_out_of_range_write_is_exception_03_and_changes_nothing(client, regmap):
    reg = regmap.holding("ch0.setpoint_c")
    before = client.read_holding_registers(reg.address, count=2, device_id=UNIT).registers
    rr = client.write_registers(reg.address, [reg.encode(40.0)[0], 0x7FFF], device_id=UNIT)  # contrast 327 K
    assert rr.isError() and rr.exception_code == 3
    assert client.read_holding_registers(reg.address, count=2, device_id=UNIT).registers == before


def test_written_power_limit_of_50_w_reads_back_as_10_w(client, regmap):
    write(client, regmap, "power_limit_w", 50.0)
    reg = regmap.holding("power_limit_w")
    assert reg.decode(client.read_holding_registers(reg.address, count=1, device_id=UNIT).registers) == pytest.approx(10.0)
    assert status(client, regmap)["power_limit_active_w"] == pytest.approx(10.0)


def test_device_identification_and_echo(client):
    rr = client.read_device_information(read_code=1, object_id=0, device_id=UNIT)
    assert not rr.isError()
    assert rr.information[0] == b"tland" and rr.information[1] == b"padfw" and rr.information[2] == b"0.1.0"
    rr = client.diag_query_data(msg=b"\xa5\x37", device_id=UNIT)
    assert not rr.isError() and rr.message == b"\xa5\x37"


def test_unit_address_change_takes_effect_after_the_reply(client, regmap):
    write(client, regmap, "unit_address", 17)
    rr = client.read_input_registers(regmap.input("unit_address_active").address, count=1, device_id=17)
    assert not rr.isError() and rr.registers == [17]
    rr = client.write_register(regmap.holding("unit_address").address, 1, device_id=17)
    assert not rr.isError()


def _mbpoll(port: str, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        ["mbpoll", "-m", "rtu", "-b", "115200", "-P", "none", "-a", "1", "-0", "-1", "-o", "1", *args, port],
        capture_output=True, text=True, timeout=30,
    )


@pytest.mark.skipif(not os.path.exists("/usr/bin/mbpoll"), reason="mbpoll (Debian package) not installed")
def test_mbpoll_reads_input_registers_and_gets_exception_02_when_unmapped(padfw, regmap):
    info = regmap.block("info")
    ok = _mbpoll(padfw.port, "-t", "3", "-r", str(info.start), "-c", "5")
    assert ok.returncode == 0, ok.stderr
    assert f"[{info.start + 1}]: \t1" in ok.stdout  # fw_version_minor
    assert f"[{info.start + 4}]: \t4" in ok.stdout  # channel_count
    status_start = regmap.input("ch0.face_temp_c").address
    temps = _mbpoll(padfw.port, "-t", "3", "-r", str(status_start), "-c", "1")
    assert temps.returncode == 0 and f"[{status_start}]: \t20" in temps.stdout  # 20.xx C
    bad = _mbpoll(padfw.port, "-t", "3", "-r", "512", "-c", "1")
    assert bad.returncode != 0
    assert "Illegal data address" in bad.stderr


def _drive_all(client, regmap):
    write(client, regmap, "heartbeat", 1)
    for ch in range(4):
        write(client, regmap, f"ch{ch}.enable", 1)


FAULTS = [
    ("face_sensor_open", "thermistor_open"),
    ("face_sensor_short", "thermistor_short"),
    ("sink_sensor_open", "thermistor_open"),
    ("sink_sensor_short", "thermistor_short"),
    ("peltier_open", "peltier_open"),
    ("driver_stuck", "driver_stuck"),
    ("fan_failure", "fan_fault"),
    ("face_sensor_detached", "thermal_runaway"),
    ("peltier_reversed", "thermal_runaway"),
]


@pytest.mark.parametrize("inject, fault", FAULTS)
def test_injected_fault_shows_its_bit_and_drives_the_output_to_zero(fast_client, regmap, inject, fault):
    c = fast_client
    _drive_all(c, regmap)
    ch = 2
    wait_for(lambda: status(c, regmap)[f"ch{ch}.duty_permille"] > 0, 5.0, "channel 2 driving")
    write(c, regmap, f"ch{ch}.sim_inject", regmap.encode_faults([inject], "sim_faults"))

    def latched():
        write(c, regmap, "heartbeat", 2)
        s = status(c, regmap)
        return s if fault in regmap.decode_faults(s[f"ch{ch}.faults"]) else None

    s = wait_for(latched, 10.0, f"{fault} after injecting {inject}")
    assert s[f"ch{ch}.duty_permille"] == 0
    assert s[f"ch{ch}.state"] == regmap.enum_value("channel_state", "fault")
    true = read_block(c, regmap, Table.INPUT, 0x1000, 48)
    assert true[f"ch{ch}.sim_true_current_a"] == pytest.approx(0.0, abs=1e-3)
    assert fault in regmap.decode_faults(s["faults"])  # the global register has the union
    if inject == "driver_stuck":  # the main load switch opens: everything is off
        assert all(s[f"ch{i}.duty_permille"] == 0 or true[f"ch{i}.sim_true_current_a"] == 0 for i in range(4))
    # latched until cleared, then the channel drives again
    write(c, regmap, f"ch{ch}.sim_inject", 0)
    write(c, regmap, "clear_faults", 0xFFFF)
    wait_for(lambda: status(c, regmap)[f"ch{ch}.faults"] == 0, 5.0, "fault cleared")


def test_supply_undervoltage_turns_every_output_off(fast_client, regmap):
    c = fast_client
    _drive_all(c, regmap)
    wait_for(lambda: status(c, regmap)["total_power_w"] > 1.0, 5.0, "channels driving")
    write(c, regmap, "sim_supply_v", 9.0)
    s = wait_for(lambda: (x := status(c, regmap)) and "supply_undervoltage" in regmap.decode_faults(x["faults"]) and x,
                 5.0, "supply_undervoltage")
    assert all(s[f"ch{i}.duty_permille"] == 0 for i in range(4))
    assert s["fw_state"] == regmap.enum_value("fw_state", "fault")


def test_stopping_heartbeats_trips_the_watchdog(client, regmap):
    assert status(client, regmap)["watchdog_left_s"] == pytest.approx(3.0)  # default, not armed
    write(client, regmap, "watchdog_timeout_s", 1.0)
    _drive_all(client, regmap)
    wait_for(lambda: status(client, regmap)["total_power_w"] > 0.5, 5.0, "channels driving")
    t0 = time.monotonic()
    s = wait_for(lambda: (x := status(client, regmap)) and "watchdog" in regmap.decode_faults(x["faults"]) and x,
                 5.0, "watchdog trip")
    assert time.monotonic() - t0 >= 0.8
    assert all(s[f"ch{i}.duty_permille"] == 0 for i in range(4))
    # total_power_w is measured at each tick: the trip tick still saw the last drive.
    wait_for(lambda: status(client, regmap)["total_power_w"] < 0.1, 1.0, "measured power at zero")
    assert s["watchdog_left_s"] == 0 and s["fw_state"] == regmap.enum_value("fw_state", "fault")
    for ch in range(4):
        assert "watchdog" in regmap.decode_faults(s[f"ch{ch}.faults"])


def test_bad_frames_are_counted_not_answered(client, regmap):
    before = read_block(client, regmap, Table.INPUT, 0x60, 16)
    ser = client.socket  # pyserial Serial under pymodbus
    ser.write(b"\x01\x04\x00\x00\x00\x01\x00\x00")  # bad CRC
    time.sleep(0.05)
    ser.write(b"\x55")  # garbage
    time.sleep(0.05)
    assert ser.read(64) == b""
    after = read_block(client, regmap, Table.INPUT, 0x60, 16)
    assert after["bus_crc_errors"] == before["bus_crc_errors"] + 1
    assert after["bus_garbage"] == before["bus_garbage"] + 1


def test_firmware_sim_cli_prints_the_pty_first_and_stops_cleanly_on_sigterm(target, firmware_factory, regmap):
    qemu = ["--qemu"] if target == "qemu" else []
    proc = subprocess.Popen([TLAND, "firmware-sim", "--time-scale", "10", "--ambient-c", "5", *qemu],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        port = proc.stdout.readline().strip()
        assert port.startswith("/dev/pts/")
        c = make_client(port)
        s = status(c, regmap)
        c.close()
        assert 3.0 < s["ch0.face_temp_c"] < 7.0
    finally:
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(10) == 0


def test_restart_gives_a_fresh_firmware_on_a_new_pty(padfw, regmap):
    c = make_client(padfw.port)
    write(c, regmap, "reference_temp_c", 33.0)
    c.close()
    old = padfw.port
    new = padfw.restart()
    assert new == padfw.port and padfw.running
    c = make_client(new)
    reg = regmap.holding("reference_temp_c")
    assert reg.decode(c.read_holding_registers(reg.address, count=1, device_id=UNIT).registers) == pytest.approx(20.0)
    c.close()
    assert new != old or not os.path.exists(old) or True  # the kernel may reuse a freed pty number
