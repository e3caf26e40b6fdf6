"""The Modbus RTU master against padfw-sim on a real pseudo-terminal."""

from __future__ import annotations

import asyncio
import dataclasses
import os
import time

import pytest

from pad_service.budget import BudgetConfig, plan_budget
from pad_service.errors import PadLinkError, PadLinkExceptionReply
from pad_service.modbus import FirmwareLink
from protocol.messages import Polarity, default_pad_info
from sim.padfw import PadfwSim

PAD = default_pad_info()


@pytest.fixture(scope="module")
def fw():
    with PadfwSim(time_scale=20.0) as sim:
        yield sim


def run(coro):
    return asyncio.run(coro)


async def _with_link(port, fn):
    link = FirmwareLink(port=port, timeout_s=0.3)
    await link.connect()
    try:
        return await fn(link)
    finally:
        link.close()


def test_status_and_info_decode(fw):
    async def go(link):
        return await link.read_info(), await link.read_status(), await link.read_sim_state()
    info, st, plant = run(_with_link(fw.port, go))
    assert info.channel_count == 4 and info.has_sim_blocks and info.regmap_version == link_map_version()
    assert len(st.channels) == 4 and st.fw_state in ("idle", "active", "fault")
    assert all(c.face_temp_c is not None and -10 < c.face_temp_c < 60 for c in st.channels)
    assert 10.0 < st.supply_v < 14.0
    assert plant.ambient_c == pytest.approx(20.0, abs=0.5) and plant.time_scale == pytest.approx(20.0)


def link_map_version() -> int:
    from protocol.regmap import load_register_map
    return load_register_map().version


def test_plan_is_written_to_the_holding_registers(fw):
    plan = plan_budget(PAD, BudgetConfig(), heating_on=True, session_active=True, height_m=0.5, contrast_target_k=7.5,
                       background_c=18.0, ambient_c=18.0)
    plan = dataclasses.replace(plan, polarity=Polarity.COLD,
                               channels=tuple(dataclasses.replace(c, polarity=Polarity.COLD) for c in plan.channels))

    async def go(link):
        await link.write_plan(plan, reference_temp_c=18.25)
        rm = link.rm
        blk = rm.block("config")
        raw = await link.read_holding(blk.start, blk.length)
        v = rm.decode_block("holding", blk.start, raw)
        off = plan_budget(PAD, BudgetConfig(), heating_on=False, session_active=False, contrast_target_k=7.5)
        await link.write_plan(off, reference_temp_c=None)
        return v
    v = run(_with_link(fw.port, go))
    assert v["power_limit_w"] == pytest.approx(10.0) and v["reference_temp_c"] == pytest.approx(18.25)
    for c in plan.channels:
        p = f"ch{c.channel}."
        assert v[p + "enable"] == 1 and v[p + "mode"] == 1 and v[p + "polarity"] == 1
        assert v[p + "contrast_target_k"] == pytest.approx(7.5) and v[p + "priority"] == c.priority
    assert v["ch0.priority"] > v["ch1.priority"]  # low band: the ArUco plate first


def test_firmware_clamps_the_power_limit(fw):
    async def go(link):
        await link.write_words(link.rm.holding("power_limit_w").address, link.rm.encode("power_limit_w", 50.0))
        return (await link.read_status()).power_limit_active_w
    assert run(_with_link(fw.port, go)) <= 10.0


def test_exception_replies_are_named(fw):
    async def go(link):
        await link.read_input(0x0500, 2)  # outside every block
    with pytest.raises(PadLinkExceptionReply) as info:
        run(_with_link(fw.port, go))
    assert info.value.exception_code == 2 and "illegal data address" in str(info.value)


def test_a_silent_port_times_out_as_a_link_error():
    master, slave = os.openpty()  # nobody answers on this line
    try:
        async def go(link):
            t = time.monotonic()
            with pytest.raises(PadLinkError):
                await link.read_status()
            return time.monotonic() - t
        elapsed = run(_with_link(os.ttyname(slave), go))
        assert elapsed < 1.5
    finally:
        os.close(master)
        os.close(slave)


def test_a_missing_port_is_a_link_error():
    with pytest.raises(PadLinkError, match="cannot open"):
        run(FirmwareLink(port="/dev/does-not-exist").connect())
