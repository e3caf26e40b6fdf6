"""protocol/registers.toml and protocol/regmap.py: consistency, codecs, the C header."""

from __future__ import annotations

import copy
import math
import tomllib

import pytest
from hypothesis import given
from hypothesis import strategies as st

from protocol.errors import RegisterMapError
from protocol.regmap import (
    HEADER_PATH,
    REGISTERS_TOML,
    RegType,
    Table,
    cli,
    decode_faults,
    generate_header,
    load_register_map,
    parse_register_map,
)

RM = load_register_map()
DOC = tomllib.loads(REGISTERS_TOML.read_text(encoding="utf-8"))


def test_no_two_registers_share_an_address():
    for table in Table:
        used: dict[int, str] = {}
        for reg in RM.table(table):
            for a in range(reg.address, reg.address + reg.words):
                assert a not in used, f"{reg.name} overlaps {used[a]} at {a:#06x}"
                used[a] = reg.name


def test_every_register_has_unit_range_and_description():
    for reg in RM.registers:
        assert reg.unit.strip(), reg.name
        assert reg.min <= reg.max, reg.name
        assert reg.description.strip(), reg.name
        assert reg.type.raw_min <= reg.raw_min and reg.raw_max <= reg.type.raw_max, reg.name


def test_every_register_lies_inside_its_block():
    for reg in RM.registers:
        assert RM.block(reg.block).contains(reg.address, reg.words), reg.name
        assert RM.is_mapped(reg.table, reg.address, reg.words)


def test_committed_header_matches_the_toml():
    assert HEADER_PATH.read_text(encoding="utf-8") == generate_header(RM), (
        "pad_firmware/include/regmap.h is stale: run `tland protocol regmap --write`"
    )


def test_check_fails_on_a_stale_header(tmp_path, capsys):
    stale = tmp_path / "regmap.h"
    stale.write_text(generate_header(RM).replace("REGMAP_VERSION 1u", "REGMAP_VERSION 0u"))
    assert cli(["--check", "--header", str(stale)]) == 1
    assert "stale" in capsys.readouterr().err
    assert cli(["--write", "--header", str(stale)]) == 0
    assert cli(["--check", "--header", str(stale)]) == 0


def test_check_fails_on_a_missing_header(tmp_path, capsys):
    assert cli(["--check", "--header", str(tmp_path / "nope.h")]) == 1
    assert "missing" in capsys.readouterr().err


def test_status_block_is_one_request_and_holds_every_channel():
    block = RM.status_block
    assert block.table is Table.INPUT and block.length <= 125  # FC 04 limit
    for ch in range(RM.channels):
        for base in ("face_temp_c", "sink_temp_c", "duty_permille", "power_w", "current_a", "faults", "state"):
            assert block.contains(RM.input(f"ch{ch}.{base}").address)
    for name in ("total_power_w", "power_limit_active_w", "supply_v", "faults", "uptime_s"):
        assert block.contains(RM.input(name).address, RM.input(name).words)


def test_lookup_by_table_rejects_the_other_table():
    assert RM.holding("power_limit_w").table is Table.HOLDING
    with pytest.raises(RegisterMapError):
        RM.input("power_limit_w")
    with pytest.raises(RegisterMapError):
        RM.holding("ch0.face_temp_c")
    with pytest.raises(RegisterMapError):
        RM.get("ch9.face_temp_c")


def test_channel_registers_follow_the_slot_layout():
    block = RM.block("status")
    for ch in range(4):
        assert RM.input(f"ch{ch}.face_temp_c").address == block.channel_base + ch * block.channel_stride


def test_encode_scales_and_checks_the_range():
    assert RM.encode("power_limit_w", 50.0) == [50000]
    assert RM.encode("ch1.setpoint_c", -12.34) == [(-1234) & 0xFFFF]
    with pytest.raises(RegisterMapError, match="outside its range"):
        RM.encode("ch0.contrast_target_k", 31.0)
    with pytest.raises(RegisterMapError):
        RM.encode("reference_temp_c", math.nan)


def test_decode_handles_sign_u32_word_order_and_invalid():
    assert RM.decode("ch0.face_temp_c", [0xFF38]) == pytest.approx(-2.0)
    assert math.isnan(RM.decode("ch0.face_temp_c", [32767]))
    assert RM.decode("uptime_s", [0x0001, 0x0002]) == 0x00010002  # high word first
    assert RM.decode("total_power_w", [9999]) == pytest.approx(9.999)


def test_decode_block_skips_registers_cut_by_the_edges():
    uptime = RM.input("uptime_s")
    raw = [0] * 3
    values = RM.decode_block("input", uptime.address + 1, raw)
    assert "uptime_s" not in values
    full = RM.decode_block(Table.INPUT, 0, [0] * RM.status_block.length)
    assert "uptime_s" in full and "ch3.state" in full and len(full) > 40


@given(st.sampled_from([r for r in RM.registers]), st.data())
def test_encode_decode_round_trip(reg, data):
    raw = data.draw(st.integers(reg.raw_min, reg.raw_max).filter(lambda r: r != reg.invalid_raw))
    value = reg.from_raw(raw)
    assert reg.decode(reg.encode(value)) == pytest.approx(value)


def test_fault_bits_decode_by_name():
    assert decode_faults(0) == []
    bits = RM.encode_faults(["watchdog", "thermistor_open"])
    assert decode_faults(bits) == ["thermistor_open", "watchdog"]
    assert "face_overtemp" in [d.name for d in RM.bits("faults")]
    with pytest.raises(RegisterMapError):
        RM.encode_faults(["no_such_fault"])


def test_enums_map_both_ways():
    assert RM.enum_value("mode", "contrast") == 1
    assert RM.enum_name("channel_state", 3) == "fault"


def test_sim_blocks_are_separate_and_marked():
    sim = [b for b in RM.blocks if b.sim_only]
    assert {b.table for b in sim} == {Table.INPUT, Table.HOLDING}
    for reg in RM.registers:
        assert reg.sim_only == reg.name.split(".")[-1].startswith("sim_"), reg.name
    for ch in range(4):
        assert RM.input(f"ch{ch}.sim_true_face_temp_c").sim_only


def _broken(mutate) -> dict:
    doc = copy.deepcopy(DOC)
    mutate(doc)
    return doc


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d["input"][1].update(address=0x0000), "overlaps"),
        (lambda d: d["input"][0].update(unit=""), "unit"),
        (lambda d: d["input"][0].pop("range"), "range"),
        (lambda d: d["holding"][1].update(range=[0, 100.0]), "fit"),
        (lambda d: d["input"][0].update(address=0x0500), "outside block"),
        (lambda d: d["faults"]["watchdog"].update(bit=0), "share a bit"),
    ],
)
def test_loader_rejects_inconsistent_maps(mutate, message):
    with pytest.raises(RegisterMapError, match=message):
        parse_register_map(_broken(mutate))


def test_u32_type_spans_two_words():
    assert RM.input("uptime_s").type is RegType.U32 and RM.input("uptime_s").words == 2
