"""sim/report.py: the demo's report page from a synthetic flight (no processes, no flight)."""

from __future__ import annotations

import math
import re

import pytest

from protocol.messages import default_pad_info
from sim.report import (UNIT_RE, FlightLog, contrast_text, marker_names, num, pyplot, save, summary_rows,
                        write_html, write_report)

DT_S = 0.1
TOP_M = 3.0
ONBOARD_TO_SIM_S = 2.5  # the onboard's clock started 2.5 s after the simulator's


def _height_m(t: float) -> float:
    """On the ground to 2 s, up to 3 m by 5 s, hover to 7 s, down by 11 s, then on the ground."""
    if t < 2.0 or t > 11.0:
        return 0.15
    if t < 5.0:
        return 0.15 + (TOP_M - 0.15) * (t - 2.0) / 3.0
    if t < 7.0:
        return TOP_M
    return TOP_M - (TOP_M - 0.15) * (t - 7.0) / 4.0


def synthetic_log(mode: str = "own") -> FlightLog:
    n = int(13.0 / DT_S)
    truth = [{"t_s": round(k * DT_S, 3), "x_m": 0.03 * math.cos(k / 10), "y_m": 0.02 * math.sin(k / 10),
              "z_m": -_height_m(k * DT_S), "mode": "OFFBOARD", "armed": 1.5 <= k * DT_S <= 11.5,
              "on_ground": _height_m(k * DT_S) < 0.2} for k in range(n)]
    ob = [{"event": "command", "t_s": 1.5 - ONBOARD_TO_SIM_S + 3.0, "command": "arm", "result": "accepted"}]
    phases = [(2.0, "idle", "takeoff"), (5.0, "takeoff", "handover"), (7.0, "handover", "acquire"),
              (7.0, "acquire", "approach"), (9.5, "approach", "refine"), (10.5, "refine", "touchdown"),
              (11.0, "touchdown", "landed")]
    if mode == "autopilot":  # the onboard reports no phases of the autopilot's landing
        phases = phases[:2]
    for t, a, b in phases:
        ob.append({"event": "phase", "t_s": t - ONBOARD_TO_SIM_S, "from": a, "to": b, "reason": "test"})
    ob.append({"event": "landing_start", "t_s": 7.0 - ONBOARD_TO_SIM_S, "mode": mode})
    for k in range(int(2.5 / 0.2), int(11.5 / 0.2)):  # ekf events from the first fix at 2.5 s
        t = k * 0.2
        ob.append({"event": "ekf", "t_s": round(t - ONBOARD_TO_SIM_S, 3), "t_ap_s": round(t, 3),
                   "position_m": [0.01, -0.01, -_height_m(t) + 0.005], "sigma_m": [0.01, 0.01, 0.02],
                   "yaw_rad": 0.0, "sigma_yaw_rad": 0.01, "healthy": True, "blind_s": 0.05})
    ob.append({"event": "ground_contact", "t_s": 11.5 - ONBOARD_TO_SIM_S})
    ob.append({"event": "result", "t_s": 12.0 - ONBOARD_TO_SIM_S, "outcome": "landed", "reason": "landed and disarmed",
               "latency": {"frame_to_setpoint_p50_ms": 30.0, "frame_to_setpoint_p99_ms": 90.0,
                           "setpoint_rate_sim_hz": 20.0, "frame_to_landing_target_p50_ms": 12.0,
                           "frame_to_landing_target_p99_ms": 40.0, "landing_targets": 60.0},
               "latency_samples_ms": {"frame_to_setpoint_ms": [20.0 + k % 30 for k in range(100)],
                                      "frame_to_landing_target_ms": [10.0 + k % 7 for k in range(60)]}})
    fc = [{"event": "touchdown", "t_s": 11.0, "x_m": 0.004, "y_m": -0.003, "error_m": 0.005, "speed_mps": 0.3}]
    info = default_pad_info().model_dump(mode="json")
    polls = [{"wall_s": 1.0 + k, "state": "WARMING" if k < 3 else "READY", "total_power_w": 9.0 if k < 3 else 1.0,
              "budget_w": 10.0,
              "markers": [{"marker_id": m["marker_id"], "contrast_k": -0.04 if k == 0 else min(8.0, 3.0 * k),
                           "target_contrast_k": 8.0, "power_w": 2.0} for m in info["markers"]]}
             for k in range(20)]
    return FlightLog(truth=truth, ob_events=ob, fc_events=fc, pad_status=polls, pad_info=info,
                     marks={"pad_up": 1.0, "pad_ready": 4.0, "takeoff": 6.0, "touchdown": 16.0},
                     speed=2.0, mode=mode, wall_s=20.0)


@pytest.fixture(scope="module")
def own_report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    summary = write_report(out, synthetic_log("own"))
    return out, summary, (out / "report.html").read_text()


def test_report_page_refers_to_nothing_outside_itself(own_report):
    out, _, page = own_report
    assert "http://" not in page and "https://" not in page
    refs = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert refs, "the page has no images or links at all"
    assert all(r.startswith("data:image/png;base64,") or r.startswith("#") for r in refs), refs
    assert "<link" not in page and "<script" not in page  # CSS inline, nothing fetched


def test_report_page_has_every_section_and_the_summary_table(own_report):
    out, summary, page = own_report
    for title in ("summary", "flight: height and horizontal error", "track over the pad", "EKF estimate minus truth",
                  "pad: marker contrast and power", "latency: frame to command"):
        assert f">{title}</h2>" in page, f"section {title!r} missing"
    assert '<table class="summary">' in page and "touchdown error" in page
    assert page.count("data:image/png;base64,") == 5
    for png in ("flight.png", "track.png", "estimate_error.png", "pad.png", "latency.png"):
        assert (out / png).stat().st_size > 5_000, png
    assert summary["plots"] == ["flight.png", "track.png", "estimate_error.png", "pad.png", "latency.png"]


def test_every_axis_label_on_the_page_carries_its_unit(own_report):
    _, _, page = own_report
    captions = re.findall(r'<span class="axes">axes: ([^<]*)</span>', page)
    assert len(captions) == 5
    labels = [label for c in captions for label in c.split("; ")]
    assert all(UNIT_RE.search(label) for label in labels), labels
    for expected in ("height [m]", "horizontal error [cm]", "simulated time [s]", "x (pad north) error [cm]",
                     "wall time since the demo started [s]", "power [W]"):
        assert expected in labels, f"{expected!r} not among {labels}"


def test_a_label_without_a_unit_is_refused(tmp_path):
    plt = pyplot()
    fig, ax = plt.subplots()
    ax.set_xlabel("height m")
    with pytest.raises(ValueError, match="height m"):
        save(fig, tmp_path / "x.png", "x", "")
    assert not (tmp_path / "x.png").exists()


def test_summary_keeps_simulated_and_wall_seconds_apart(own_report):
    _, summary, page = own_report
    rows = summary_rows(summary)
    sim = [r for r in rows if r[0].startswith("simulated time")]
    wall = [r for r in rows if r[0] == "wall-clock time"]
    assert {r[1] for r in sim} >= {"takeoff", "approach", "touchdown"}
    assert {r[1] for r in wall} >= {"pad warm-up", "whole demo"}
    assert not {r[1] for r in sim} & {r[1] for r in wall}
    assert summary["phase_durations_s"]["approach"] == pytest.approx(2.5)
    assert summary["wall_durations_s"]["pad warm-up"] == pytest.approx(3.0)
    assert ">wall-clock time</th>" in page


def test_autopilot_mode_reports_the_landing_target_rate_not_a_setpoint_rate(tmp_path):
    summary = write_report(tmp_path, synthetic_log("autopilot"))
    labels = [r[1] for r in summary_rows(summary)]
    assert "LANDING_TARGET rate" in labels and "frame to LANDING_TARGET p50" in labels
    assert not any("setpoint" in label for label in labels), labels
    # 60 LANDING_TARGETs from the landing's start (7 s) to the simulator's touchdown (11 s)
    assert summary["phase_durations_s"]["precision landing (autopilot)"] == pytest.approx(4.0)
    assert summary["landing_target_rate_hz"] == pytest.approx(15.0)


def test_numbers_never_show_a_negative_zero():
    assert num(-0.04, 1) == "0.0"
    assert num(-0.04, 1, signed=True) == "0.0"
    assert num(-0.06, 1, signed=True) == "-0.1"
    assert num(3.21, 1, signed=True) == "+3.2"
    assert num(float("nan")) == "-" and num(None) == "-"


def test_marker_contrasts_are_named_as_the_pad_names_them():
    info = default_pad_info().model_dump(mode="json")
    names = marker_names(info["markers"])
    assert names == {0: "plate", 1: "blob 1", 2: "blob 2", 3: "blob 3"}
    st = {"markers": [{"marker_id": 0, "contrast_k": -0.01}, {"marker_id": 2, "contrast_k": 7.96}]}
    assert contrast_text(st, names) == "plate 0.0 K, blob 2 +8.0 K"


def test_summary_names_the_marker_contrasts(own_report):
    _, summary, _ = own_report
    labels = [r[1] for r in summary_rows(summary)]
    assert {"plate contrast", "blob 1 contrast", "blob 3 contrast"} <= set(labels)


def test_write_html_escapes_text_and_embeds_images(tmp_path):
    plt = pyplot()
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    ax.set_xlabel("t [s]")
    ax.set_ylabel("h [m]")
    f = save(fig, tmp_path / "a.png", "a <plot>", "caption & more")
    page = write_html(tmp_path / "r.html", "t", figures=[f], text="x < y").read_text()
    assert "a &lt;plot&gt;" in page and "caption &amp; more" in page and "x &lt; y" in page
    assert "axes: t [s]; h [m]" in page


def test_a_run_that_left_no_flight_still_gets_a_page(tmp_path):
    summary = write_report(tmp_path, FlightLog(truth=[], ob_events=[], fc_events=[]))
    assert summary["plots"] == []
    assert ("result", "touchdown error", "no touchdown", "") in summary_rows(summary)
    page = (tmp_path / "report.html").read_text()
    assert '<table class="summary">' in page and "data:image" not in page


def test_a_long_reason_does_not_widen_the_printed_table():
    from sim.report import rows_text

    rows = [("result", "outcome", "failsafe", ""), ("result", "reason", "x" * 80, ""),
            ("result", "touchdown error", "1.5", "cm")]
    lines = rows_text(rows).splitlines()
    assert lines[1].endswith(" failsafe") and len(lines[1]) < 50
    assert lines[3].endswith("1.5 cm") and len(lines[3]) < 50


def test_captured_stdout_keeps_what_it_lets_through(capsys):
    from sim.report import captured_stdout

    with captured_stdout() as kept:
        print("table row 1")
    assert kept.getvalue() == "table row 1\n"
    assert capsys.readouterr().out == "table row 1\n"


def test_the_ekf_is_drawn_up_to_touchdown_and_not_on_the_ground_after_it(tmp_path, monkeypatch):
    # standing on the pad the filter dead-reckons blind; drawn on, the demo's EKF height climbed
    # back to 0.5 m after touchdown, which reads as a second lift-off
    import sim.report

    lines: dict[str, list] = {}
    real_save = sim.report.save

    def keep(fig, path, *a, **kw):
        lines[path.name] = [(ln.get_label(), ln.get_xydata()) for axis in fig.axes for ln in axis.get_lines()]
        return real_save(fig, path, *a, **kw)

    monkeypatch.setattr(sim.report, "save", keep)
    log = synthetic_log("own")
    touchdown_s = log.fc_events[0]["t_s"]
    assert max(e["t_s"] for e in log.ob_events if e["event"] == "ekf") + ONBOARD_TO_SIM_S > touchdown_s + 0.1
    write_report(tmp_path, log)
    ekf = dict(lines["flight.png"])["EKF (first fix to touchdown)"]
    assert ekf[0, 0] < 3.0 and touchdown_s - 0.3 <= ekf[-1, 0] <= touchdown_s + 1e-6
    err = [xy for label, xy in lines["estimate_error.png"] if label == "estimate - truth"]
    assert len(err) == 3 and all(xy[-1, 0] <= touchdown_s + 1e-6 for xy in err)
