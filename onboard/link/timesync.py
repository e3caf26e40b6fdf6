"""TIMESYNC: map the autopilot's clock to ours.

We send ``TIMESYNC(tc1=0, ts1=now_ns)``; the autopilot answers ``(tc1=its_ns, ts1=our ts1)``. With
``rtt = now - ts1`` the autopilot clock at the midpoint was ``tc1``, so
``offset = tc1 - (ts1 + now) / 2`` and ``t_autopilot = t_local + offset``. The estimate keeps the
sample with the smallest round trip among the recent ones (queueing only ever adds delay).
The autopilot's own requests (tc1 == 0) are answered with our clock.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass


@dataclass(frozen=True)
class SyncSample:
    offset_ns: int
    rtt_ns: int


class TimeSync:
    def __init__(self, window: int = 16) -> None:
        self._samples: deque[SyncSample] = deque(maxlen=window)
        self._pending: set[int] = set()
        self._fallback_ns: int | None = None

    def request(self, now_ns: int) -> int:
        self._pending.add(now_ns)
        if len(self._pending) > 64:
            self._pending = set(sorted(self._pending)[-32:])
        return now_ns

    def on_reply(self, tc1_ns: int, ts1_ns: int, now_ns: int) -> bool:
        """A reply to one of our requests; returns False if it was not ours."""
        if ts1_ns not in self._pending:
            return False
        self._pending.discard(ts1_ns)
        rtt = now_ns - ts1_ns
        if rtt < 0:
            return False
        self._samples.append(SyncSample(offset_ns=tc1_ns - (ts1_ns + now_ns) // 2, rtt_ns=rtt))
        return True

    def observe_boot_time(self, autopilot_ns: int, now_ns: int) -> None:
        """Before any TIMESYNC reply: a message's own stamp gives an offset biased by the link delay."""
        if self._fallback_ns is None:
            self._fallback_ns = autopilot_ns - now_ns

    @property
    def synced(self) -> bool:
        return bool(self._samples)

    @property
    def offset_ns(self) -> int | None:
        if self._samples:
            return min(self._samples, key=lambda s: s.rtt_ns).offset_ns
        return self._fallback_ns

    @property
    def rtt_ns(self) -> int | None:
        return min(s.rtt_ns for s in self._samples) if self._samples else None

    def to_local_s(self, autopilot_s: float) -> float:
        off = self.offset_ns or 0
        return autopilot_s - off * 1e-9

    def to_autopilot_s(self, local_s: float) -> float:
        off = self.offset_ns or 0
        return local_s + off * 1e-9
