"""The dashboard's first screen through a landing session, in a real Chromium against a real
``tland pad --sim``: a vehicle of the pad's fleet reserves the pad over Zenoh (signed with its own
key), publishes its state while it descends, and releases.

For each state (free, reserved, landing, released) the top card must answer "can a vehicle land
here now?" with the session in it, and the session card and the newest events must be on the first
screen of a 1440 x 900 desktop and a 390 x 844 phone. The tests run in order on one pad (a lease
of 60 s, so the session outlives the checks without renewals) and save a screenshot of each state
at each size under artifacts/screenshots/ (20-* .. 23-*).
"""

from __future__ import annotations

import contextlib
import threading

import httpx
import pytest

from dashkit import FIRST_SCREEN_DESKTOP, FIRST_SCREEN_PHONE, TestVehicle, start_pad, wait_until

pytestmark = pytest.mark.browser

WARM_TIMEOUT_S = 90.0
LEASE_S = 60
VEHICLE_ID = "uav-01"
STATE_RATE_HZ = 5.0
# where the vehicle is in the landing test: pad frame P (x pad north, y right), metres
VEHICLE_X_M, VEHICLE_Y_M, VEHICLE_HEIGHT_M, VEHICLE_YAW_RAD = 0.12, -0.05, 0.9, 0.3
SVG_TOLERANCE_M = 1e-3


@pytest.fixture(scope="module")
def pad(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("session-pad")
    cfg = tmp / "pad.toml"
    cfg.write_text(f"[sessions]\nlease_s = {LEASE_S}\n")
    p = start_pad(tmp, pad_id="pad-sess", extra_args=["--config", str(cfg)])
    try:
        wait_until(lambda: api(p, "/api/status")["state"] == "READY", WARM_TIMEOUT_S, "the pad READY (API)", period_s=0.25)
        yield p
    finally:
        p.stop()


@pytest.fixture(scope="module")
def vehicle(pad):
    v = TestVehicle(pad, VEHICLE_ID)
    try:
        yield v
    finally:
        v.close()


@pytest.fixture(scope="module")
def pages(browser, pad):
    """The dashboard open on a desktop and on a phone, side by side, for the whole module."""
    ctxs = {"desktop": browser.new_context(viewport=FIRST_SCREEN_DESKTOP),
            "phone": browser.new_context(viewport=FIRST_SCREEN_PHONE, is_mobile=True, has_touch=True, device_scale_factor=2)}
    out = {}
    errors: list[str] = []
    try:
        for name, ctx in ctxs.items():
            pg = ctx.new_page()
            pg.on("pageerror", lambda exc: errors.append(str(exc)))
            pg.goto(pad.http_url + "/")
            pg.wait_for_function("document.getElementById('state').dataset.state === 'READY'", timeout=15_000)
            out[name] = pg
        yield out
    finally:
        for ctx in ctxs.values():
            ctx.close()
    assert not errors, f"JavaScript errors on the page: {errors}"


def api(pad, path: str) -> dict:
    return httpx.get(pad.http_url + path, timeout=5).json()


def word(pg) -> str:
    return pg.inner_text("#state-word")


def wait_word(pages, expected: str, timeout_s: float = 10.0) -> None:
    for name, pg in pages.items():
        wait_until(lambda: word(pg) == expected, timeout_s, f"{expected} in the top card ({name})")


def assert_first_screen(pg, name: str) -> None:
    """The session card whole, and the newest event row, inside the first viewport (not scrolled)."""
    pg.evaluate("window.scrollTo(0, 0)")
    vp = pg.viewport_size
    box = pg.locator("#session").bounding_box()
    assert box is not None
    assert box["y"] >= 0 and box["y"] + box["height"] <= vp["height"], \
        f"{name}: the session card spans y {box['y']:.0f}..{box['y'] + box['height']:.0f} px, the screen is {vp['height']} px"
    assert box["x"] >= 0 and box["x"] + box["width"] <= vp["width"], f"{name}: the session card is wider than the screen"
    row = pg.locator("#event-rows tr").first
    rb = row.bounding_box()
    assert rb is not None and rb["y"] + rb["height"] <= vp["height"], \
        f"{name}: the newest event is at y {rb and rb['y']:.0f} px, below the first screen ({vp['height']} px)"
    assert pg.evaluate("document.documentElement.scrollWidth") <= vp["width"] + 1, f"{name}: wider than the screen"


def shoot(pages, screenshot_dir, stem: str) -> None:
    for name, pg in pages.items():
        pg.evaluate("window.scrollTo(0, 0)")
        pg.screenshot(path=str(screenshot_dir / f"{stem}-{name}.png"), full_page=False)


@contextlib.contextmanager
def publishing_state(vehicle: TestVehicle, **state):
    """The vehicle publishes its state at STATE_RATE_HZ until the block ends (as onboard does)."""
    stop = threading.Event()

    def run() -> None:
        while not stop.is_set():
            vehicle.state("refine", **state)
            stop.wait(1.0 / STATE_RATE_HZ)

    t = threading.Thread(target=run, name="vehicle-state", daemon=True)
    t.start()
    try:
        yield
    finally:
        stop.set()
        t.join(2.0)


def test_free_pad_says_free_with_the_session_card_and_events_on_the_first_screen(pad, pages, screenshot_dir):
    wait_word(pages, "FREE")
    for name, pg in pages.items():
        assert pg.get_attribute("#state", "data-state") == "READY"
        assert pg.get_attribute("#state", "data-availability") == "free"
        assert pg.inner_text("#state-answer").startswith("Yes")
        assert "No vehicle holds the pad" in pg.inner_text("#session-current")
        assert pg.title().startswith("✔ FREE")
        assert_first_screen(pg, name)
    shoot(pages, screenshot_dir, "20-session-free")


def test_reserved_pad_names_the_vehicle_its_intent_and_the_lease_left(pad, pages, vehicle, screenshot_dir):
    grant = vehicle.reserve("landing")
    wait_word(pages, "RESERVED")
    for name, pg in pages.items():
        assert pg.get_attribute("#state", "data-state") == "READY"  # the pad is ready; not for everyone
        assert pg.get_attribute("#state", "data-availability") == "reserved"
        answer = pg.inner_text("#state-answer")
        assert answer.startswith(f"Reserved for {VEHICLE_ID} (landing, ") and " left)" in answer, answer
        pg.wait_for_function(f"document.getElementById('session-current').dataset.sessionId === {grant.session_id!r}")
        assert pg.locator("#pad-vehicle").count() == 0, "no vehicle state yet: nothing to draw"
        assert pg.title().startswith("◆ RESERVED")
        assert_first_screen(pg, name)
    shoot(pages, screenshot_dir, "21-session-reserved")


def test_landing_vehicle_is_drawn_where_its_state_puts_it_with_its_height(pad, pages, vehicle, screenshot_dir):
    vehicle.phase("refine", VEHICLE_HEIGHT_M)
    with publishing_state(vehicle, x_m=VEHICLE_X_M, y_m=VEHICLE_Y_M, height_m=VEHICLE_HEIGHT_M, yaw_rad=VEHICLE_YAW_RAD):
        # the pad shows the holder's state in its session API ...
        cur = wait_until(lambda: (api(pad, "/api/session")["current"] or {}).get("vehicle"), 5, "the vehicle in /api/session")
        assert (cur["vehicle_id"], cur["x_m"], cur["y_m"], cur["height_m"]) == (VEHICLE_ID, VEHICLE_X_M, VEHICLE_Y_M, VEHICLE_HEIGHT_M)
        info = api(pad, "/api/info")
        margin_m = 0.16 * max(info["size_x_m"], info["size_y_m"])
        want_u = margin_m + info["size_y_m"] / 2 + VEHICLE_Y_M  # P (x north, y right) -> SVG (u right, v down)
        want_v = margin_m + info["size_x_m"] / 2 - VEHICLE_X_M
        for name, pg in pages.items():
            # ... and the page draws it from the live feed
            pg.wait_for_selector("#pad-vehicle[data-fresh='true']", timeout=5_000)
            wait_until(lambda: "0.9 m" in pg.inner_text("#state-answer"), 5, f"the height in the top card ({name})")
            assert word(pg) == "RESERVED"
            answer = pg.inner_text("#state-answer")
            assert answer.startswith(f"Reserved for {VEHICLE_ID} (landing, 0.9 m, ") and " left)" in answer, answer
            assert pg.get_attribute("#pad-vehicle", "data-on-drawing") == "true"
            assert f"{VEHICLE_ID} 0.90 m" in pg.text_content("#pad-vehicle")
            cx = float(pg.get_attribute("#pad-vehicle .vehicle-dot", "cx"))
            cy = float(pg.get_attribute("#pad-vehicle .vehicle-dot", "cy"))
            assert abs(cx - want_u) < SVG_TOLERANCE_M and abs(cy - want_v) < SVG_TOLERANCE_M, (cx, cy, want_u, want_v)
            # the phase hint reaches the card with the pad's next status, which may come after the
            # vehicle's own state: waited for, not assumed
            wait_until(lambda: "refine" in pg.inner_text("#session-current"), 5, f"the phase hint in the session card ({name})")
            assert "vehicle says" in pg.inner_text("#session-current")
            assert_first_screen(pg, name)
        # the phone shows the drawing further down: scroll to it for a second picture
        shoot(pages, screenshot_dir, "22-session-landing")
        phone = pages["phone"]
        phone.locator("#pad").scroll_into_view_if_needed()
        phone.screenshot(path=str(screenshot_dir / "22-session-landing-phone-drawing.png"), full_page=False)
        pages["desktop"].locator("#pad").screenshot(path=str(screenshot_dir / "22-session-landing-desktop-drawing.png"))


def test_released_pad_is_free_again_and_the_vehicle_leaves_the_drawing(pad, pages, vehicle, screenshot_dir):
    vehicle.release()
    wait_word(pages, "FREE")
    for name, pg in pages.items():
        assert pg.inner_text("#state-answer").startswith("Yes")
        assert pg.locator("#pad-vehicle").count() == 0, f"{name}: the released vehicle is still drawn"
        wait_until(lambda: "released" in pg.inner_text("#session-recent"), 20, f"the release in the recent sessions ({name})")
        assert VEHICLE_ID in pg.inner_text("#session-recent")
        wait_until(lambda: "released" in pg.inner_text("#event-rows tr:first-child") or
                   "released" in pg.inner_text("#event-rows"), 5, f"the release in the events ({name})")
        assert_first_screen(pg, name)
    shoot(pages, screenshot_dir, "23-session-released")
