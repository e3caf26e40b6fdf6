"""Fixtures for the dashboard tests: a real ``tland pad --sim`` (padfw-sim underneath) and the
system Chromium driven by Playwright. Screenshots go to ``artifacts/screenshots/``."""

from __future__ import annotations

import json
import shutil
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))  # for `import dashkit` under --import-mode=importlib

from dashkit import CHROMIUM, CHROMIUM_ARGS, DESKTOP, SCREENSHOTS, start_pad  # noqa: E402

from sim.testing.pad import SimPadProcess  # noqa: E402


@pytest.fixture(scope="session")
def screenshot_dir() -> Path:
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)
    return SCREENSHOTS


@pytest.fixture(scope="session")
def figures() -> Iterator[dict[str, float]]:
    """Timings the browser tests measured (seconds), written to artifacts/dashboard-figures.json."""
    data: dict[str, float] = {}
    yield data
    if data:
        out = SCREENSHOTS.parent / "dashboard-figures.json"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps({k: round(v, 3) for k, v in sorted(data.items())}, indent=2) + "\n")


# Module scope: the Playwright sync API runs an event loop on this thread while it is open, so it
# must not outlive the modules that use it (other areas' tests may call asyncio.run).
@pytest.fixture(scope="module")
def browser():
    if not CHROMIUM.exists() or shutil.which(str(CHROMIUM)) is None:
        pytest.fail(f"{CHROMIUM} is missing: install Debian's chromium (`make test` does, as root)", pytrace=False)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


@pytest.fixture(scope="module")
def sim_pad(tmp_path_factory) -> Iterator[SimPadProcess]:
    """One sim pad shared by a module's tests (each test leaves the pad as it found it)."""
    pad = start_pad(tmp_path_factory.mktemp("pad"))
    try:
        yield pad
    finally:
        pad.stop()


@pytest.fixture
def page(browser):
    ctx = browser.new_context(viewport=DESKTOP)
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda exc: errors.append(str(exc)))
    pg.js_errors = errors  # type: ignore[attr-defined]
    try:
        yield pg
    finally:
        ctx.close()
    assert not errors, f"JavaScript errors on the page: {errors}"
