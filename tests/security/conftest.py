"""The adversarial suite (issue 14): each attack from a separate Zenoh session against real
processes on loopback (``tland pad --sim``, ``tland registry``, ``tland registry simpads``),
asserting the refusal. Every attack class records (attempts, accepted) in ``TALLY``; the table is
printed at the end of the session (``pytest -s tests/security``) and every ``accepted`` must be 0.
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable

import pytest
import zenoh

TALLY: dict[str, list[int]] = {}


def record(attack: str, attempts: int, accepted: int) -> None:
    a = TALLY.setdefault(attack, [0, 0])
    a[0] += attempts
    a[1] += accepted


def attacker(*connect: str) -> zenoh.Session:
    """A Zenoh peer with no tland key at all, linked to ``connect`` (multicast scouting off)."""
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("peer"))
    cfg.insert_json5("connect/endpoints", json.dumps(list(connect)))
    cfg.insert_json5("listen/endpoints", json.dumps(["tcp/127.0.0.1:0"]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(cfg)


def wait_for(pred: Callable[[], object], timeout_s: float, what: str, period_s: float = 0.05) -> object:
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline:
        last = pred()
        if last:
            return last
        time.sleep(period_s)
    raise AssertionError(f"waited {timeout_s:g} s for {what}; last {last!r}")


def pytest_terminal_summary(terminalreporter) -> None:  # noqa: D103
    if not TALLY:
        return
    tr = terminalreporter
    tr.write_sep("-", "attacks (issue 14): attempts / accepted")
    for name, (n, ok) in sorted(TALLY.items()):
        tr.write_line(f"  {name:<58} {n:>6} / {ok}")


@pytest.fixture(scope="session")
def tally() -> dict[str, list[int]]:
    return TALLY
