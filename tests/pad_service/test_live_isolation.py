"""Request handling is never held up by the WebSocket fan-out or by the socket: bursts are
coalesced per client, bounded, encoded once; replies leave at once (TCP_NODELAY). The figures
under load (200 dashboards, 300 malformed puts/s) are ``tland bench abuse``."""

from __future__ import annotations

import asyncio
import json
import statistics
import time

import httpx
import pytest

from pad_service.api import LIVE_QUEUE_MAX, LiveHub
from tests.pad_service.conftest import module_pad

BURST = 10_000
QUIET_REPLY_MS = 20.0  # ~1.5 ms on loopback; Nagle + delayed ACK made it 44 ms


def test_a_burst_is_one_status_and_bounded_events_per_client():
    async def go():
        hub = LiveHub()
        hub.bind(asyncio.get_running_loop())
        stalled, reader = hub.subscribe(), hub.subscribe()
        for i in range(BURST):
            hub.publish({"type": "status", "status": {"seq": i}})
            hub.publish({"type": "event", "event": {"id": i}})
        batch = await reader.next_batch()
        hub.unsubscribe(stalled)
        hub.unsubscribe(reader)
        return batch, stalled

    batch, stalled = asyncio.run(go())
    assert len(batch) == LIVE_QUEUE_MAX + 1
    msgs = [json.loads(t) for t in batch]
    assert msgs[-1] == {"type": "status", "status": {"seq": BURST - 1}}  # only the newest status
    assert [m["event"]["id"] for m in msgs[:-1]] == list(range(BURST - LIVE_QUEUE_MAX, BURST))  # the newest events
    assert stalled.dropped == BURST - LIVE_QUEUE_MAX and len(stalled.events) == LIVE_QUEUE_MAX


pad = module_pad("pad-live")


def test_a_reply_is_not_held_back_waiting_for_an_ack(pad):
    with httpx.Client(base_url=pad.http_url, timeout=5) as c:
        c.get("/api/status")
        ms = []
        for _ in range(20):
            t0 = time.perf_counter()
            c.get("/api/controls").raise_for_status()
            ms.append((time.perf_counter() - t0) * 1000.0)
    assert statistics.median(ms) < QUIET_REPLY_MS, ms
