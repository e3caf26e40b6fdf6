"""The dashboard in a real Chromium against a real ``tland pad --sim`` (padfw-sim underneath).

The tests of this module share one sim pad and run in order: the first one watches the pad
warm up from cold, the later ones start from READY and leave it READY. Every test saves
screenshots of what it checked under artifacts/screenshots/.
"""

from __future__ import annotations

import os
import signal
import time

import httpx
import pytest

from sim.padrun import kill_stale_padfw

from dashkit import OPERATOR_TOKEN, PHONE, TestVehicle, start_pad, wait_until

pytestmark = pytest.mark.browser

WARM_TIMEOUT_S = 90.0
FAULT_BANNER_MAX_S = 2.0

# Records every value the page ever shows in the readiness box and the power total, so a
# momentary wrong value between two polls of the test cannot slip through.
RECORDER = """
window.__seen = { states: [], power: [] };
document.addEventListener('DOMContentLoaded', () => {
  const st = document.getElementById('state');
  const pw = document.getElementById('power-total');
  new MutationObserver(() => {
    const s = st.dataset.state;
    const a = window.__seen.states;
    if (s && a[a.length - 1] !== s) a.push(s);
  }).observe(st, { attributes: true, attributeFilter: ['data-state'] });
  new MutationObserver(() => {
    window.__seen.power.push([pw.textContent, pw.dataset.totalW, pw.dataset.budgetW]);
  }).observe(pw, { attributes: true, childList: true, characterData: true, subtree: true });
});
"""


def shown_state(page) -> str:
    return page.get_attribute("#state", "data-state") or ""


def open_dashboard(page, pad) -> None:
    page.goto(pad.http_url + "/")
    page.wait_for_function("document.getElementById('state').dataset.state !== ''"
                           " && document.getElementById('pad-id').textContent !== ''", timeout=15_000)


def login(page, token: str = OPERATOR_TOKEN) -> None:
    page.fill("#token-input", token)
    page.press("#token-input", "Enter")


def confirm_action(page, button: str) -> None:
    page.click(button)
    page.wait_for_selector("#confirm-dialog[open]")
    page.click("#confirm-ok")
    page.wait_for_function("!document.getElementById('confirm-dialog').open")


def sim_inject(pad, marker_id: int, faults: list[str]) -> None:
    r = httpx.post(pad.http_url + "/api/sim/inject-fault", json={"marker_id": marker_id, "faults": faults}, timeout=5)
    assert r.status_code == 200, r.text


def api_status(pad) -> dict:
    return httpx.get(pad.http_url + "/api/status", timeout=5).json()


def test_page_shows_warming_then_ready_and_never_power_above_budget(sim_pad, page, screenshot_dir, figures):
    page.add_init_script(RECORDER)
    open_dashboard(page, sim_pad)
    assert page.inner_text("#pad-id") == sim_pad.pad_id
    wait_until(lambda: shown_state(page) == "WARMING", 20, "WARMING on the page")
    # state and reasons read together: the warm-up can end within the next second or two
    shown, reasons = page.evaluate("[document.getElementById('state').dataset.state,"
                                   " document.getElementById('reasons').innerText]")
    assert shown != "WARMING" or reasons.strip(), "a WARMING pad must say why it is not ready"
    page.wait_for_function("document.querySelectorAll('#marker-tiles .tile').length > 0")
    page.wait_for_timeout(1500)  # let a few statuses and a chart redraw arrive
    page.screenshot(path=str(screenshot_dir / "01-warming.png"), full_page=True)

    t_warm = time.monotonic()
    wait_until(lambda: shown_state(page) == "READY", WARM_TIMEOUT_S, "READY on the page", period_s=0.25)
    figures["warming_shown_to_ready_shown_s"] = time.monotonic() - t_warm
    assert page.inner_text("#reasons").strip() == ""
    assert "Yes" in page.inner_text("#state-answer")
    assert page.inner_text("#state-word") == "FREE"  # READY and nobody holds it (the session tests: RESERVED)
    assert page.title().startswith("✔ FREE") and sim_pad.pad_id in page.title()
    assert page.text_content("#announce").startswith("Pad state now FREE")  # said to screen readers
    assert page.inner_text("#status-age").startswith("updated")
    # the pad has run for seconds only: zoom the charts to the last minute, so the warm-up shows
    page.check("input[name=chart-window][value='60']")
    assert page.text_content("#chart-window-label") == "60 seconds"
    page.wait_for_timeout(1200)
    page.screenshot(path=str(screenshot_dir / "02-ready.png"), full_page=True)

    seen = page.evaluate("window.__seen")
    states = seen["states"]
    assert "WARMING" in states and states.index("WARMING") < states.index("READY"), states
    assert "FAULT" not in states
    totals = [(float(t), float(b)) for _, t, b in seen["power"] if t not in (None, "", "undefined")]
    assert len(totals) > 10, "the power total was hardly ever updated"
    assert max(t for t, _ in totals) > 0.5, "the pad never showed any heating power while warming"
    over = [(t, b) for t, b in totals if t > b + 1e-9]
    assert not over, f"the page showed total power above the budget: {over[:5]}"
    shown_text = [txt for txt, _, _ in seen["power"]]
    assert all(txt.endswith(" W") for txt in shown_text)


def test_ready_page_is_readable_on_a_phone_at_night(sim_pad, browser, screenshot_dir):
    # at night, with the phone in dark mode (the page follows the system colour scheme)
    ctx = browser.new_context(viewport=PHONE, is_mobile=True, has_touch=True, device_scale_factor=2, color_scheme="dark")
    try:
        pg = ctx.new_page()
        # the warm-up (about 10 s) is then in the pad's store, older than the page
        wait_until(lambda: api_status(sim_pad)["state"] == "READY", WARM_TIMEOUT_S, "READY (API)")
        opened_s = time.time()
        open_dashboard(pg, sim_pad)
        wait_until(lambda: shown_state(pg) == "READY", WARM_TIMEOUT_S, "READY on the phone page")
        # the charts start with the pad's stored history (the warm-up before this page opened)
        wait_until(lambda: pg.evaluate("window.tlandDashboard.history.samples.length") > 5, 5, "history samples")
        first_t = pg.evaluate("window.tlandDashboard.history.samples[0].t")
        assert first_t < opened_s - 5, f"oldest chart sample {opened_s - first_t:.1f} s before the page opened"
        assert pg.evaluate("window.tlandDashboard.history.samples[0].markers.size") == 4
        # one column, nothing wider than the screen
        scroll_w = pg.evaluate("document.documentElement.scrollWidth")
        assert scroll_w <= PHONE["width"] + 1, f"page is {scroll_w} px wide on a {PHONE['width']} px phone"
        box = pg.locator("#state").bounding_box()
        assert box and box["width"] <= PHONE["width"]
        pg.wait_for_timeout(800)
        assert pg.evaluate("getComputedStyle(document.body).backgroundColor") == "rgb(17, 21, 26)"
        pg.screenshot(path=str(screenshot_dir / "03-phone-ready-dark.png"), full_page=True)
    finally:
        ctx.close()


def test_controls_are_absent_before_login_and_a_wrong_token_is_refused(sim_pad, page, screenshot_dir):
    open_dashboard(page, sim_pad)
    for sel in ("#heating-off", "#heating-on", "#standby-on", "#contrast-input", "#clear-faults"):
        assert page.locator(sel).count() == 0, f"{sel} is on the page before login"
    login(page, "not-the-operator-token")
    page.wait_for_function("document.getElementById('login-result').textContent.includes('refused')")
    assert "not the operator token" in page.inner_text("#login-result")
    assert page.locator("#heating-off").count() == 0
    assert page.is_visible("#token-input")
    page.screenshot(path=str(screenshot_dir / "04-wrong-token-refused.png"), full_page=True)


def test_operator_controls_work_after_login(sim_pad, page, screenshot_dir):
    open_dashboard(page, sim_pad)
    wait_until(lambda: shown_state(page) == "READY", WARM_TIMEOUT_S, "READY before the control test")
    target_before = api_status(sim_pad)["markers"][0]["target_contrast_k"]
    login(page)
    page.wait_for_selector("#heating-off")
    assert "Logged in" in page.inner_text("#login-result")
    # every control has a name a screen reader can say
    unnamed = page.evaluate("""() => [...document.querySelectorAll('button, input, select')]
        .filter((e) => e.offsetParent !== null)
        .filter((e) => !(e.labels && e.labels.length) && !e.getAttribute('aria-label') && !e.textContent.trim())
        .map((e) => e.outerHTML)""")
    assert not unnamed, f"controls without an accessible name: {unnamed}"
    assert not page.is_visible("#token-input")
    # each control shows the pad's current setting; the button that would change nothing is disabled
    page.wait_for_function("document.getElementById('heating-setting').dataset.on === 'true'")
    assert page.inner_text("#heating-setting") == "(now on)" and page.is_disabled("#heating-on")
    assert not page.is_disabled("#heating-off")
    assert page.inner_text("#standby-setting") == "(now not in standby)" and page.is_disabled("#standby-off")
    controls = httpx.get(sim_pad.http_url + "/api/controls", timeout=5).json()
    assert controls["heating_on"] is True and controls["standby"] is False
    assert f"now {controls['contrast_target_k']:.1f} K" in page.inner_text("#contrast-setting")

    # by keyboard alone: Tab reaches "Heating off", Enter asks, the dialog opens on Cancel, Escape cancels
    # and a cancelled confirmation sends nothing
    for _ in range(40):
        if page.evaluate("document.activeElement && document.activeElement.id") == "heating-off":
            break
        page.keyboard.press("Tab")
    assert page.evaluate("document.activeElement.id") == "heating-off", "Tab never reached the heating-off button"
    page.keyboard.press("Enter")
    page.wait_for_selector("#confirm-dialog[open]")
    assert page.evaluate("document.activeElement.id") == "confirm-cancel", "the dialog must open on Cancel"
    assert "OFF" in page.inner_text("#confirm-text")
    page.screenshot(path=str(screenshot_dir / "05-confirm-heating-off.png"), full_page=False)
    page.keyboard.press("Escape")
    page.wait_for_function("!document.getElementById('confirm-dialog').open")
    page.wait_for_function("document.getElementById('control-result').textContent.includes('Cancelled')")
    time.sleep(0.8)
    assert api_status(sim_pad)["state"] == "READY"

    confirm_action(page, "#heating-off")
    page.wait_for_function("document.getElementById('control-result').textContent.startsWith('✔')")
    wait_until(lambda: shown_state(page) == "OFF", 10, "OFF after heating off")
    assert api_status(sim_pad)["state"] == "OFF"
    page.wait_for_function("document.getElementById('heating-setting').dataset.on === 'false'")
    assert page.inner_text("#heating-setting") == "(now off)" and page.is_disabled("#heating-off")
    assert httpx.get(sim_pad.http_url + "/api/controls", timeout=5).json()["heating_on"] is False
    page.wait_for_timeout(500)
    page.screenshot(path=str(screenshot_dir / "06-heating-off.png"), full_page=True)

    confirm_action(page, "#heating-on")
    wait_until(lambda: shown_state(page) in ("WARMING", "READY"), 10, "heating back on")

    confirm_action(page, "#standby-on")
    wait_until(lambda: shown_state(page) == "OFF", 10, "OFF in standby")
    assert "standby" in page.inner_text("#reasons").lower()
    page.wait_for_function("document.getElementById('standby-setting').dataset.on === 'true'")
    assert page.inner_text("#standby-setting") == "(now in standby)" and page.is_disabled("#standby-on")
    confirm_action(page, "#standby-off")
    wait_until(lambda: shown_state(page) in ("WARMING", "READY"), 10, "out of standby")

    # a new contrast target reaches the firmware and comes back in every marker tile
    page.fill("#contrast-input", "6")
    confirm_action(page, "#contrast-apply")
    page.wait_for_function("document.getElementById('control-result').textContent.startsWith('✔')")
    wait_until(lambda: all(abs(abs(m["target_contrast_k"]) - 6.0) < 1e-6 for m in api_status(sim_pad)["markers"]),
               10, "contrast target 6 K in the status")
    wait_until(lambda: "of +6.0 K" in page.inner_text("#marker-tiles"), 10, "6 K target in the tiles")
    wait_until(lambda: shown_state(page) == "READY", WARM_TIMEOUT_S, "READY again after the controls")
    page.screenshot(path=str(screenshot_dir / "07-logged-in-controls.png"), full_page=True)

    # every action shows up in the event list, filterable by text
    page.fill("#text-filter", "heating")
    wait_until(lambda: "heating" in page.inner_text("#event-rows").lower(), 5, "heating events in the list")

    # leave the pad as this module's other tests expect it: the default target
    r = httpx.post(sim_pad.http_url + "/api/control/contrast", json={"contrast_k": target_before},
                   headers={"Authorization": f"Bearer {OPERATOR_TOKEN}"}, timeout=5)
    assert r.status_code == 200, r.text
    wait_until(lambda: api_status(sim_pad)["state"] == "READY", WARM_TIMEOUT_S, "READY at the default target")


def test_fault_banner_within_2s_of_a_fault_and_cleared_by_clear_faults(sim_pad, page, screenshot_dir, figures):
    open_dashboard(page, sim_pad)
    wait_until(lambda: shown_state(page) == "READY", WARM_TIMEOUT_S, "READY before the fault test")
    login(page)
    page.wait_for_selector("#clear-faults")
    assert page.is_hidden("#fault-banner")

    t0 = time.monotonic()
    sim_inject(sim_pad, 1, ["face_sensor_open"])
    page.wait_for_selector("#fault-banner", state="visible", timeout=5_000)
    dt = time.monotonic() - t0
    figures["fault_injected_to_banner_s"] = dt
    assert dt <= FAULT_BANNER_MAX_S, f"fault banner after {dt:.2f} s"
    assert "disconnected" in page.inner_text("#fault-banner-text") or "sensor" in page.inner_text("#fault-banner-text")
    wait_until(lambda: shown_state(page) == "FAULT", 5, "FAULT state")
    assert "✖" in page.inner_text("#marker-tiles")
    page.wait_for_timeout(600)
    page.screenshot(path=str(screenshot_dir / "08-fault.png"), full_page=True)

    sim_inject(sim_pad, 1, [])  # the wire is mended; the fault stays latched until cleared
    time.sleep(1.0)
    assert page.is_visible("#fault-banner"), "a latched fault must stay until cleared"
    t_clear = time.monotonic()
    confirm_action(page, "#clear-faults")
    page.wait_for_selector("#fault-banner", state="hidden", timeout=10_000)
    figures["clear_confirmed_to_banner_gone_s"] = time.monotonic() - t_clear
    assert page.inner_text("#control-result").startswith("✔")
    wait_until(lambda: shown_state(page) in ("WARMING", "READY"), 10, "not FAULT after clearing")
    # the event list tells the story, and its kind filter narrows it to the faults
    rows = page.locator("#event-rows tr")
    wait_until(lambda: "latched faults cleared" in page.inner_text("#event-rows"), 5, "the clear in the event list")
    assert "temperature sensor disconnected" in page.inner_text("#event-rows")
    page.uncheck("#kind-state")
    assert page.locator("#event-rows tr[data-kind='state']").count() == 0
    assert page.locator("#event-rows tr[data-kind='fault']").count() >= 2  # raised, then cleared
    page.check("#kind-state")
    assert page.locator("#event-rows tr[data-kind='state']").count() > 0
    page.select_option("#severity-filter", "error")
    assert rows.count() > 0 and all(k == "fault" for k in rows.evaluate_all("rs => rs.map(r => r.dataset.kind)"))
    page.select_option("#severity-filter", "")
    page.screenshot(path=str(screenshot_dir / "09-fault-cleared.png"), full_page=True)
    wait_until(lambda: shown_state(page) == "READY", WARM_TIMEOUT_S, "READY after the fault")


def test_warm_ground_degrades_the_pad_then_cold_markers_make_it_ready(sim_pad, page, screenshot_dir):
    """A ground warmer than the air: the hot markers lose their contrast (DEGRADED), the service
    turns them cold, and the page shows cold markers with targets below the background."""
    page.add_init_script(RECORDER)
    open_dashboard(page, sim_pad)
    wait_until(lambda: shown_state(page) == "READY", WARM_TIMEOUT_S, "READY before warming the ground")
    ground_c = api_status(sim_pad)["background_temp_c"]
    r = httpx.post(sim_pad.http_url + "/api/sim/world", json={"background_c": ground_c + 6.0}, timeout=5)
    assert r.status_code == 200, r.text
    try:
        # the pad stays DEGRADED (contrast lost) until its cold markers are at contrast; the
        # recorder keeps the state even if the page has moved on by the time this polls
        page.wait_for_function("window.__seen.states.includes('DEGRADED')", timeout=20_000)
        page.screenshot(path=str(screenshot_dir / "13-ground-warmer-degraded.png"), full_page=False)
        wait_until(lambda: "cold" in page.inner_text("#marker-tiles"), 15, "cold markers in the tiles")
        wait_until(lambda: shown_state(page) == "READY", WARM_TIMEOUT_S, "READY with cold markers")
        target_k = abs(api_status(sim_pad)["markers"][0]["target_contrast_k"])
        tiles = page.inner_text("#marker-tiles")
        assert f"of −{target_k:.1f} K" in tiles, tiles
        assert f"−{target_k:.0f} K" in page.text_content("#pad-svg")
        page.wait_for_timeout(800)
        page.screenshot(path=str(screenshot_dir / "14-cold-markers-ready.png"), full_page=True)
        seen = page.evaluate("window.__seen.states")
        assert seen.index("DEGRADED") < len(seen) - 1 and seen[-1] == "READY", seen
        reasons_seen = page.evaluate("[...window.tlandDashboard.events.events.values()].map(e => e.message).join(' | ')")
        assert "lost contrast" in reasons_seen
    finally:
        httpx.post(sim_pad.http_url + "/api/sim/world", json={"background_c": ground_c}, timeout=5)
    wait_until(lambda: shown_state(page) == "READY" and "hot" in page.inner_text("#marker-tiles")
               and "cold" not in page.inner_text("#marker-tiles"), WARM_TIMEOUT_S, "hot and READY again")


def test_ina226_disagreeing_with_the_firmware_is_shown_and_degrades_the_pad(sim_pad, page, screenshot_dir):
    """A load on the supply the firmware does not see: the INA226 reads more than the markers
    draw. The page flags the cross-check (in words, not only colour) and shows the pad DEGRADED."""
    open_dashboard(page, sim_pad)
    wait_until(lambda: shown_state(page) == "READY", WARM_TIMEOUT_S, "READY before the cross-check test")
    assert page.get_attribute("#ina226", "data-ok") == "true"
    r = httpx.post(sim_pad.http_url + "/api/sim/world", json={"extra_load_w": 3.0}, timeout=5)
    assert r.status_code == 200, r.text
    try:
        wait_until(lambda: page.get_attribute("#ina226", "data-ok") == "false", 10, "the cross-check to disagree")
        assert "disagree" in page.inner_text("#ina226")
        wait_until(lambda: shown_state(page) == "DEGRADED", 10, "DEGRADED from the cross-check")
        assert "INA226" in page.inner_text("#reasons")
        assert "The pad reports" in page.inner_text("#ina226")  # the pad's verdict, in its words
        page.wait_for_timeout(500)
        page.screenshot(path=str(screenshot_dir / "15-ina226-disagrees.png"), full_page=False)
    finally:
        httpx.post(sim_pad.http_url + "/api/sim/world", json={"extra_load_w": 0.0}, timeout=5)
    wait_until(lambda: page.get_attribute("#ina226", "data-ok") == "true", 10, "the cross-check to agree again")
    wait_until(lambda: shown_state(page) == "READY", WARM_TIMEOUT_S, "READY again")


def test_session_panel_follows_a_vehicle_from_reserve_to_release(sim_pad, page, screenshot_dir):
    open_dashboard(page, sim_pad)
    wait_until(lambda: shown_state(page) == "READY", WARM_TIMEOUT_S, "READY before the session test")
    assert "No vehicle holds the pad" in page.inner_text("#session-current")
    vehicle = TestVehicle(sim_pad, "uav-dash-7")
    try:
        grant = vehicle.reserve("landing")
        vehicle.phase("approach", 6.5)
        page.wait_for_function(f"document.getElementById('session-current').dataset.sessionId === {grant.session_id!r}", timeout=5_000)
        wait_until(lambda: "approach" in page.inner_text("#session-current"), 5, "the phase hint on the page")
        panel = page.inner_text("#session-current")
        assert "uav-dash-7" in panel and "landing" in panel and "6.5 m" in panel and "expires" in panel
        page.screenshot(path=str(screenshot_dir / "10-session.png"), full_page=True)
        vehicle.release()
        wait_until(lambda: "No vehicle holds the pad" in page.inner_text("#session-current"), 5, "the session to end")
        wait_until(lambda: "uav-dash-7" in page.inner_text("#session-recent"), 20, "the session in the recent list")
        page.fill("#text-filter", "uav-dash-7")
        wait_until(lambda: "session" in page.inner_text("#event-rows"), 5, "session events in the list")
    finally:
        vehicle.close()


def test_disconnected_banner_when_the_service_dies_and_cleared_after_restart(tmp_path, page, screenshot_dir, figures):
    pad = start_pad(tmp_path)
    try:
        open_dashboard(page, pad)
        assert page.is_hidden("#conn-banner")
        port = int(pad.http_url.rsplit(":", 1)[1])
        zport = int(pad.zenoh_endpoint.rsplit(":", 1)[1])
        t_kill = time.monotonic()
        pad.kill()
        page.wait_for_selector("#conn-banner", state="visible", timeout=5_000)
        figures["service_killed_to_banner_s"] = time.monotonic() - t_kill
        assert shown_state(page) == "STALE"
        assert "offline" in page.inner_text("#conn-state")
        page.wait_for_timeout(1500)
        page.screenshot(path=str(screenshot_dir / "11-disconnected.png"), full_page=False)

        pad = start_pad(tmp_path, http_port=port, zenoh_port=zport)
        t_up = time.monotonic()
        page.wait_for_selector("#conn-banner", state="hidden", timeout=15_000)
        figures["service_ready_to_banner_gone_s"] = time.monotonic() - t_up
        wait_until(lambda: shown_state(page) != "STALE", 10, "a fresh state after reconnecting")
        assert "live" in page.inner_text("#conn-state")
        page.screenshot(path=str(screenshot_dir / "12-reconnected.png"), full_page=False)

        # a frozen service keeps its socket open but sends nothing: the page must notice by itself
        os.kill(pad.proc.pid, signal.SIGSTOP)
        try:
            t0 = time.monotonic()
            wait_until(lambda: shown_state(page) == "STALE", 10, "STALE while the service is frozen")
            page.wait_for_selector("#conn-banner", state="visible", timeout=15_000)
            silent_s = time.monotonic() - t0
            figures["service_frozen_to_banner_s"] = silent_s
        finally:
            os.kill(pad.proc.pid, signal.SIGCONT)
        assert silent_s < 12, f"banner {silent_s:.1f} s after the service froze"
        page.wait_for_selector("#conn-banner", state="hidden", timeout=15_000)
        assert "live" in page.inner_text("#conn-state")
    finally:
        pad.stop()
        # a killed service leaves its padfw-sim running, as a real pad's firmware would; end it
        kill_stale_padfw(pad.data_dir / "padfw-sim.pid")


def test_link_panel_shows_the_modbus_counters(sim_pad, page):
    open_dashboard(page, sim_pad)
    page.wait_for_function("document.querySelector('#link-rows tr[data-key=\"crc_errors\"] td') !== null", timeout=10_000)
    link = httpx.get(sim_pad.http_url + "/api/health", timeout=5).json()["link"]
    for key in ("crc_errors", "timeouts", "retries", "reconnects", "missed_polls"):
        shown = page.inner_text(f'#link-rows tr[data-key="{key}"] td')
        assert shown.isdigit() and int(shown) <= link[key] + 5, (key, shown, link[key])
    assert int(page.inner_text('#link-rows tr[data-key="polls"] td')) > 0


def test_login_takes_the_operator_name_and_the_log_says_who_acted(tmp_path, page):
    from tests.pad_service.test_operators import add_operator
    cfg = tmp_path / "pad.toml"
    cfg.write_text("[http]\n")
    alice, bob = add_operator(cfg, "alice"), add_operator(cfg, "bob", "viewer")
    pad = start_pad(tmp_path, pad_id="pad-names", extra_args=["--config", str(cfg)])
    try:
        open_dashboard(page, pad)
        page.fill("#name-input", "bob")
        login(page, bob)
        page.wait_for_function("document.getElementById('login-result').textContent.includes('viewer')")
        assert page.locator("#heating-off").count() == 0  # a viewer gets no controls
        page.click("#logout-button")
        page.fill("#name-input", "alice")
        login(page, bob)
        page.wait_for_function("document.getElementById('login-result').textContent.includes('Refused')")
        page.fill("#name-input", "alice")
        login(page, alice)
        page.wait_for_selector("#heating-off")
        assert "alice" in page.inner_text("#login-result")
        confirm_action(page, "#heating-off")
        wait_until(lambda: not httpx.get(pad.http_url + "/api/controls", timeout=5).json()["heating_on"], 5, "heating off")
        ev = httpx.get(pad.http_url + "/api/events", params={"kind": "control"}, timeout=5).json()[-1]
        assert ev["data"]["operator"] == "alice" and "by alice" in ev["message"]
    finally:
        pad.stop()
