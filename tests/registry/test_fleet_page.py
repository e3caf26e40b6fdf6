"""The fleet page in the system Chromium (Playwright) against a real registry process."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from protocol.messages import PadState
from registry.geo import great_circle_m
from sim.testing.registry import start_registry

from .conftest import HOME, wait_until

pytestmark = pytest.mark.browser

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = ["--headless=new", "--no-sandbox", "--disable-gpu", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SCREENSHOTS = Path(__file__).resolve().parents[2] / "artifacts" / "screenshots"
DASH = "http://dash.example/{pad_id}/"


@pytest.fixture
def page():
    if not CHROMIUM.exists() or shutil.which(str(CHROMIUM)) is None:
        pytest.fail(f"{CHROMIUM} is missing: install Debian's chromium (`make test` does, as root)", pytrace=False)
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=str(CHROMIUM), args=CHROMIUM_ARGS)
        try:
            ctx = browser.new_context(viewport={"width": 1400, "height": 900})
            pg = ctx.new_page()
            errors: list[str] = []
            pg.on("pageerror", lambda exc: errors.append(str(exc)))
            pg.js_errors = errors  # type: ignore[attr-defined]
            yield pg
            ctx.close()
        finally:
            browser.close()


def _row_ids(page) -> list[str]:
    return page.eval_on_selector_all("#rows tr[data-pad-id]", "rs => rs.map(r => r.dataset.padId)")


def test_fleet_page_lists_filters_and_links(tmp_path, fleet_factory, page):
    with start_registry(tmp_path, extra_args=["--dashboard-url", DASH]) as reg:
        fleet = fleet_factory(reg.zenoh_endpoint, count=5, seed=7)
        warming, gone = fleet.pad_ids[1], fleet.pad_ids[4]
        fleet.set_state(warming, PadState.WARMING)
        page.goto(reg.http_url + "/")
        wait_until(lambda: len(_row_ids(page)) == 5, what="5 rows")
        assert _row_ids(page) == sorted(fleet.pad_ids)
        wait_until(lambda: page.inner_text(f"tr[data-pad-id='{warming}'] .state").endswith("WARMING"), what="warming tag")
        assert page.get_attribute(f"tr[data-pad-id='{warming}'] a", "href") == DASH.format(pad_id=warming)

        fleet.kill(gone)
        wait_until(lambda: "OFFLINE" in page.inner_text(f"tr[data-pad-id='{gone}'] .state"), timeout_s=5, what="offline")

        # ready only, near home, within the distance of the third-nearest ready pad
        ready = sorted((p for p in fleet.pad_ids if p not in (warming, gone)),
                       key=lambda p: great_circle_m(*HOME, fleet.info(p).site.lat_deg, fleet.info(p).site.lon_deg))
        d2 = great_circle_m(*HOME, fleet.info(ready[1]).site.lat_deg, fleet.info(ready[1]).site.lon_deg)
        page.fill("#lat", str(HOME[0]))
        page.fill("#lon", str(HOME[1]))
        page.fill("#radius", f"{(d2 + 5.0) / 1000.0:.4f}")
        page.check("#ready")
        page.click("button[type=submit]")
        wait_until(lambda: _row_ids(page) == ready[:2], what="filtered rows in distance order")
        assert "km" in page.inner_text(f"tr[data-pad-id='{ready[0]}']")

        # history panel
        page.click(f"tr[data-pad-id='{ready[0]}'] td")
        wait_until(lambda: page.is_visible("#detail") and page.locator("#history tr").count() >= 1, what="history")
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "fleet.png"), full_page=True)

        # a bad filter shows the registry's reason
        page.fill("#lat", "95")
        page.click("button[type=submit]")
        wait_until(lambda: page.is_visible("#error") and "near_lat_deg" in page.inner_text("#error"), what="error shown")
        assert page.js_errors == []  # type: ignore[attr-defined]


PHONE = {"width": 390, "height": 844}


def test_fleet_page_on_a_phone_shows_every_column_and_counts_one_pad(tmp_path, fleet_factory, page):
    """Issue 17: on a phone the table was cut at "Dista…", and its header read "1 pads"."""
    page.set_viewport_size(PHONE)
    with start_registry(tmp_path, extra_args=["--dashboard-url", DASH]) as reg:
        fleet = fleet_factory(reg.zenoh_endpoint, count=1, seed=3)
        page.goto(reg.http_url + "/")
        wait_until(lambda: len(_row_ids(page)) == 1, what="1 row")
        wait_until(lambda: page.inner_text("#summary").startswith("1 pad ·"), what="the summary in the singular")
        # near home: the distance column has a value, which must be on the screen with its name
        page.fill("#lat", str(HOME[0]))
        page.fill("#lon", str(HOME[1]))
        page.click("button[type=submit]")
        row = f"tr[data-pad-id='{fleet.pad_ids[0]}']"
        wait_until(lambda: "km" in page.inner_text(row) or " m" in page.inner_text(row), what="a distance")
        assert page.evaluate("document.documentElement.scrollWidth") <= PHONE["width"] + 1, "the page is wider than the phone"
        # each value under its column's name (drawn by CSS before the value: not in innerText)
        shown = dict(page.locator(f"{row} td").evaluate_all(
            "tds => tds.filter(td => td.offsetParent !== null)"
            ".map(td => [td.dataset.label, getComputedStyle(td, '::before').content + td.textContent])"))
        for name in ("Pad", "Name", "State", "Online", "Distance", "Site", "Power", "Last seen", "Dashboard"):
            assert shown.get(name, "").startswith(f'"{name}: "'), f"{name} is not shown on the phone: {shown}"
        for box in page.locator(f"{row} td").evaluate_all("tds => tds.map(td => td.getBoundingClientRect().right)"):
            assert box <= PHONE["width"] + 0.5, f"a cell reaches {box:.0f} px on a {PHONE['width']} px phone"
        SCREENSHOTS.mkdir(parents=True, exist_ok=True)
        page.screenshot(path=str(SCREENSHOTS / "fleet-phone.png"), full_page=True)
        assert page.js_errors == []  # type: ignore[attr-defined]
