"""Constants and helpers of the dashboard tests (imported by conftest.py and the test modules)."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

from pad_service.testing import SimPadProcess, start_sim_pad

REPO = Path(__file__).resolve().parents[2]
SCREENSHOTS = REPO / "artifacts" / "screenshots"
CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--headless=new", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync",
]
OPERATOR_TOKEN = "dashboard-test-operator-token"
# padfw-sim runs the plant this many times faster than real time, so the markers warm in seconds.
TIME_SCALE = 40.0
DESKTOP = {"width": 1400, "height": 1000}
PHONE = {"width": 390, "height": 844}


def wait_until(pred: Callable[[], object], timeout_s: float, what: str, period_s: float = 0.1) -> object:
    deadline = time.monotonic() + timeout_s
    while True:
        value = pred()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(period_s)


def start_pad(tmp: Path, **kw) -> SimPadProcess:
    kw.setdefault("time_scale", TIME_SCALE)
    kw.setdefault("operator_token", OPERATOR_TOKEN)
    return start_sim_pad(tmp, **kw)
