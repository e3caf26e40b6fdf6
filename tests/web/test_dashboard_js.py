"""The dashboard's pure JavaScript modules (web/js/format.js, history.js, charts.js), run in the
real Chromium. The page's files are served as they are on a pad, by a static file server."""

from __future__ import annotations

import functools
import http.server
import threading
from collections.abc import Iterator
from pathlib import Path

import pytest

WEB = Path(__file__).resolve().parents[2] / "web"


class _Quiet(http.server.SimpleHTTPRequestHandler):
    def log_message(self, *args: object) -> None:
        pass


@pytest.fixture(scope="module")
def web_url() -> Iterator[str]:
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(_Quiet, directory=str(WEB)))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield f"http://127.0.0.1:{server.server_address[1]}"
    finally:
        server.shutdown()
        server.server_close()


@pytest.fixture
def js(browser, web_url):
    ctx = browser.new_context()
    pg = ctx.new_page()
    pg.goto(web_url + "/common.css")  # any same-origin document, so module imports resolve

    def run(body: str, arg=None):
        return pg.evaluate(
            "async ([body, arg]) => { const fmt = await import('/js/format.js');"
            " const hist = await import('/js/history.js'); const charts = await import('/js/charts.js');"
            " return (new Function('fmt', 'hist', 'charts', 'arg', body))(fmt, hist, charts, arg); }",
            [body, arg],
        )

    try:
        yield run
    finally:
        ctx.close()


def test_cross_check_agrees_within_tolerance_and_flags_a_disagreement(js):
    ok = js("return fmt.crossCheck(6.0, 6.6)")
    assert ok["ok"] is True and abs(ok["diffW"] - 0.6) < 1e-9
    assert "agrees" in ok["text"]
    bad = js("return fmt.crossCheck(4.0, 7.5)")
    assert bad["ok"] is False
    assert "disagree by 3.50 W" in bad["text"]
    verdict = js("return fmt.crossCheck(4.0, 4.2, 'supply power 4.2 W (INA226) disagrees')")
    assert verdict["ok"] is False and "The pad reports: supply power 4.2 W (INA226) disagrees" in verdict["text"]
    missing = js("return fmt.crossCheck(4.0, null)")
    assert missing["ok"] is None and "not available" in missing["text"]


def test_fault_codes_become_plain_words(js):
    assert js("return fmt.faultWords('thermistor_open')") == "temperature sensor disconnected (open circuit)"
    assert js("return fmt.faultWords('ch2.overcurrent')") == "Peltier current above its limit"
    assert js("return fmt.faultWords('something_new')") == "something new"
    assert js("return fmt.plainReason('fault marker 1: thermistor_open')") == \
        "fault marker 1: temperature sensor disconnected (open circuit)"
    assert js("return fmt.plainReason('heating is off')") == "heating is off"


def test_every_pad_state_has_a_symbol_and_an_answer(js):
    for state in ("READY", "WARMING", "DEGRADED", "FAULT", "STALE", "OFF"):
        info = js("return fmt.stateInfo(arg)", state)
        assert info["icon"] and info["answer"], state
    assert js("return fmt.stateInfo('READY').answer").startswith("Yes")
    assert all(js("return fmt.stateInfo(arg).answer", s).split(" ")[0] in ("No", "Not", "Unknown") for s in ("WARMING", "FAULT", "OFF", "STALE", "DEGRADED"))


def test_thermal_span_reaches_below_the_background_only_for_cold_markers(js):
    hot = js("return fmt.thermalSpan(10, 8, false)")
    cold = js("return fmt.thermalSpan(10, 8, true)")
    assert hot["hi"] == pytest.approx(22.0) and cold["hi"] == pytest.approx(22.0)
    assert hot["lo"] == pytest.approx(8.0)
    assert cold["lo"] == pytest.approx(-2.0)
    # a face at the background is darker than one at the target
    dark, bright = js("const s = fmt.thermalSpan(10, 8); return [fmt.thermalColour(10, s), fmt.thermalColour(18, s)]")
    lum = lambda c: sum(int(v) for v in c[4:-1].split(","))  # noqa: E731
    assert lum(dark) < lum(bright)


def test_marker_class_and_word_never_rely_on_colour_alone(js):
    cases = [
        ({"enabled": True, "at_contrast": True, "faults": []}, "ok", "✔"),
        ({"enabled": True, "at_contrast": False, "faults": []}, "warn", "◔"),
        ({"enabled": True, "at_contrast": True, "faults": ["overcurrent"]}, "bad", "✖"),
        ({"enabled": False, "at_contrast": False, "faults": []}, "off", "○"),
    ]
    for ms, cls, symbol in cases:
        assert js("return fmt.markerClass(arg)", ms) == cls
        assert js("return fmt.contrastWord(arg)", ms).startswith(symbol)


def test_telemetry_rows_in_each_shape_normalise_to_the_same_sample(js):
    rows = [
        {"stamp_s": 100.0, "total_power_w": 5.0, "supply_power_w": 5.4, "background_temp_c": 11.0,
         "markers": [{"marker_id": 2, "face_temp_c": 19.0, "contrast_k": 8.0, "power_w": 1.5}]},
        {"stamp_s": 100.0, "total_power_w": 5.0, "supply_power_w": 5.4, "background_temp_c": 11.0,
         "markers": {"2": {"face_temp_c": 19.0, "contrast_k": 8.0, "power_w": 1.5}}},
        {"stamp_s": 100.0, "total_power_w": 5.0, "supply_power_w": 5.4, "background_temp_c": 11.0,
         "m2_face_temp_c": 19.0, "m2_contrast_k": 8.0, "m2_power_w": 1.5},
        {"stamp_s": 100.0, "total_power_w": 5.0, "supply_power_w": 5.4, "background_temp_c": 11.0,
         "face_temp_c_2": 19.0, "contrast_k_2": 8.0, "power_w_2": 1.5},
        # pad_service's own rows (pad_service/api.py): short names
        {"stamp_s": 100.0, "state": "WARMING", "total_power_w": 5.0, "supply_power_w": 5.4, "budget_w": 10.0,
         "background_c": 11.0, "markers": [{"marker_id": 2, "face_c": 19.0, "sink_c": 14.0, "contrast_k": 8.0,
                                            "duty_permille": 300, "power_w": 1.5}]},
    ]
    body = ("const s = hist.normaliseRow(arg); const m = s.markers.get(2);"
            " return [s.t, s.total_w, s.supply_w, s.background_c, [...s.markers.keys()], m.face_temp_c, m.contrast_k, m.power_w];")
    results = [js(body, r) for r in rows]
    assert results[0] == [100.0, 5.0, 5.4, 11.0, [2], 19.0, 8.0, 1.5]
    assert all(r == results[0] for r in results), results
    assert js("return hist.normaliseRow({total_power_w: 3})") is None


def test_history_keeps_order_and_only_the_last_minutes(js):
    out = js("""
      const h = new hist.History();
      for (let t = 0; t <= 1000; t += 10) h.add({t, total_w: t, markers: new Map()});
      h.add({t: 905, total_w: -1, markers: new Map()});   // late history row: goes in place
      h.add({t: 1000, total_w: -2, markers: new Map()});  // duplicate stamp: ignored
      const ts = h.samples.map((s) => s.t);
      return {first: ts[0], last: ts[ts.length - 1], sorted: ts.every((t, i) => i === 0 || ts[i - 1] < t),
              has905: ts.includes(905), lastTotal: h.samples[h.samples.length - 1].total_w, keep: hist.KEEP_S};
    """)
    assert out["sorted"] and out["has905"]
    assert out["last"] == 1000 and out["lastTotal"] == 1000
    assert out["first"] >= 1000 - out["keep"] and out["first"] - 10 < 1000 - out["keep"]


def test_chart_ticks_are_round_and_cover_the_range(js):
    ticks = js("return charts.niceTicks(11.3, 23.9, 5)")
    assert ticks[0] >= 11.3 and ticks[-1] <= 23.9
    steps = {round(b - a, 9) for a, b in zip(ticks, ticks[1:])}
    assert len(steps) == 1 and steps.pop() in (1, 2, 2.5, 5)
    assert js("return charts.niceTicks(0, 10, 5)") == [0, 2, 4, 6, 8, 10]


# ---- the vehicle in the pad drawing (web/js/paddraw.js) ----------------------------------------

DRAW = """
const draw = await import('/js/paddraw.js');
const info = {pad_id: 'pad-js', size_x_m: 1, size_y_m: 1, contrast_target_k: 8, site: {heading_deg: 0},
              markers: [{marker_id: 0, kind: 'aruco', x_m: 0.08, y_m: 0, size_m: 0.1, margin_m: 0.01}]};
const svg = document.createElementNS('http://www.w3.org/2000/svg', 'svg');
svg.append(document.createElementNS('http://www.w3.org/2000/svg', 'title'));
draw.renderPad(svg, info, null, arg);
const g = svg.querySelector('#pad-vehicle');
return g && {on: g.dataset.onDrawing, text: g.textContent, title: svg.querySelector('title').textContent,
             dot: !!g.querySelector('.vehicle-dot'), arrow: !!g.querySelector('.vehicle-arrow'),
             dash: g.querySelector('.vehicle-ring')?.getAttribute('stroke-dasharray') ?? null,
             opacity: g.getAttribute('opacity')};
"""


@pytest.fixture
def draw(browser, web_url):
    ctx = browser.new_context()
    pg = ctx.new_page()
    pg.goto(web_url + "/common.css")
    try:
        yield lambda vehicle: pg.evaluate(f"async (arg) => {{ {DRAW} }}", vehicle)
    finally:
        ctx.close()


VEHICLE = {"vehicle_id": "uav-01", "phase": "refine", "x_m": 0.1, "y_m": 0.0, "height_m": 0.9, "yaw_rad": 0.0,
           "estimate_healthy": True, "fresh": True, "ageS": 0.2}


def test_a_vehicle_over_the_pad_is_drawn_with_its_height(draw):
    out = draw(VEHICLE)
    assert out["on"] == "true" and out["dot"] and not out["arrow"]
    assert "uav-01 0.90 m" in out["text"] and out["dash"] == "" and out["opacity"] == "1"
    assert "Vehicle uav-01 at x +0.10 m, y +0.00 m, 0.90 m above the pad" in out["title"]


def test_a_vehicle_off_the_drawing_sits_at_its_edge_pointing_the_way_with_its_distance(draw):
    out = draw({**VEHICLE, "x_m": 5.0, "y_m": 0.0, "height_m": 6.5})
    assert out["on"] == "false" and out["arrow"] and not out["dot"]
    assert "6.50 m · 5.0 m away" in out["text"]


def test_an_old_or_unhealthy_vehicle_state_says_so(draw):
    out = draw({**VEHICLE, "estimate_healthy": False, "fresh": False, "ageS": 7.4})
    assert out["dash"] and out["opacity"] == "0.5" and "7 s ago" in out["text"]
    assert draw(None) is None  # no vehicle, nothing drawn


def test_a_vehicle_without_a_position_is_named_with_its_height(draw):
    out = draw({**VEHICLE, "x_m": None, "y_m": None})
    assert out["on"] == "false" and "uav-01 0.90 m, position unknown" in out["text"]
