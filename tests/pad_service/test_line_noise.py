"""A noisy serial line (bytes with a flipped bit, both directions): a corrupted reply is a retry of
that request, counted, not a reconnect; a corrupted frame is never taken for a value; the pad
stays fresh at 0.5 % corruption."""

from __future__ import annotations

import asyncio
import dataclasses
import os
import time

import httpx
import pytest

from pad_service.errors import PadLinkNoise
from pad_service.modbus import FirmwareLink
from protocol.messages import PadState
from sim.padfw import PadfwSim
from sim.testing.pad import start_sim_pad
from sim.testing.ptyproxy import PtyProxy
from tests.pad_service.conftest import TIME_SCALE, wait_for

SEED = 11
NOISY_FRACTION = 0.005
READS = 100
WATCH_S = 5.0


@pytest.fixture
def noisy_line():
    with PadfwSim(time_scale=TIME_SCALE) as fw:
        proxy = PtyProxy(os.path.realpath(fw.port), seed=SEED, corrupt_fraction=NOISY_FRACTION)
        try:
            yield proxy
        finally:
            proxy.close()


def test_a_corrupted_reply_is_retried_not_a_lost_link(noisy_line):
    async def go():
        link = FirmwareLink(port=noisy_line.path, timeout_s=0.1)
        await link.connect()
        noisy_line.mode = "corrupt"
        ok = lost = 0
        try:
            for _ in range(READS):
                try:
                    await link.read_status()
                    ok += 1
                except PadLinkNoise:
                    lost += 1
                assert link.connected
        finally:
            link.close()
        return ok, lost, link.counters

    ok, lost, counters = asyncio.run(go())
    assert noisy_line.bytes_altered > 0
    assert counters.crc_errors > 0 and counters.retries >= counters.crc_errors
    assert ok >= 0.9 * READS, (ok, lost, counters)  # the service-level figure is `tland bench noise`


def test_a_corrupted_frame_is_never_taken_for_a_value(noisy_line):
    """The info block never changes: every read that succeeds through 2 % noise equals the clean one."""
    async def go():
        link = FirmwareLink(port=noisy_line.path, timeout_s=0.1)
        await link.connect()
        try:
            clean = await link.read_info()
            noisy_line.corrupt_fraction, noisy_line.mode = 0.02, "corrupt"
            got = []
            for _ in range(READS):
                try:
                    got.append(await link.read_info())
                except PadLinkNoise:
                    pass
            return clean, got, link.counters
        finally:
            link.close()

    clean, got, counters = asyncio.run(go())
    assert counters.crc_errors > 10
    static = lambda i: dataclasses.replace(i, bus_crc_errors=0, bus_garbage=0)  # noqa: E731 - the firmware's own counters move
    assert len(got) > READS // 2 and all(static(i) == static(clean) for i in got)


def test_the_pad_stays_fresh_on_a_slightly_noisy_line(noisy_line, tmp_path):
    pad = start_sim_pad(tmp_path, pad_id="pad-noise", time_scale=TIME_SCALE, extra_args=["--firmware-port", noisy_line.path])
    try:
        http = httpx.Client(base_url=pad.http_url, timeout=5)
        wait_for(lambda: http.get("/api/status").json()["state"] == PadState.READY.value, 60, "READY on a clean line")
        noisy_line.mode = "corrupt"
        states = []
        t_end = time.monotonic() + WATCH_S
        while time.monotonic() < t_end:
            states.append(http.get("/api/status").json()["state"])
            time.sleep(0.1)
        link = http.get("/api/health").json()["link"]
        assert states.count(PadState.STALE.value) <= len(states) // 20, states
        assert link["reconnects"] == 0 and link["crc_errors"] > 0 and link["retries"] > 0, link
        http.close()
    finally:
        pad.stop()
