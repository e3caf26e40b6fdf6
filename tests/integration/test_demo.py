"""``tland demo``: a short run end to end, Ctrl-C, and a part that fails."""

from __future__ import annotations

import json
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import httpx

TLAND = str(Path(sys.executable).with_name("tland"))


def run_demo(args: list[str], out: Path) -> subprocess.Popen:
    return subprocess.Popen([TLAND, "demo", "--out", str(out), *args], stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)


def test_short_demo_lands_and_writes_the_report(tmp_path):
    out = tmp_path / "report"
    p = run_demo(["--height", "3", "--hover-s", "1", "--speed", "2", "--pad-time-scale", "30"], out)
    text, _ = p.communicate(timeout=150)
    assert p.returncode == 0, text
    for step in ("dashboard: http://", "warm-up", "granted", "takeoff complete", "hovering", "TOUCHDOWN", "summary"):
        assert step in text, f"{step!r} missing from the demo output:\n{text}"
    s = json.loads((out / "summary.json").read_text())
    assert s["outcome"] == "landed" and s["touchdown_error_cm"] < 10.0
    assert 2.5 < s["max_height_m"] < 3.6
    assert {"takeoff", "approach", "touchdown"} <= set(s["phase_durations_s"])
    for png in ("flight.png", "track.png", "estimate_error.png", "pad.png", "latency.png"):
        assert (out / png).stat().st_size > 10_000, png
    page = (out / "report.html").read_text()
    assert "https://" not in page and "http://" not in page and page.count("data:image/png;base64,") == 5
    assert "wall-clock time" in page and "simulated time" in page and "plate contrast" in page
    assert f"report directory {out}" in text.splitlines()[0], "the report's path is not said at the start"
    assert "-0.0 K" not in text
    assert (out / "truth.jsonl").exists() and (out / "onboard.events.jsonl").exists()


def test_ctrl_c_stops_every_process(tmp_path):
    p = run_demo(["--height", "3", "--speed", "2"], tmp_path / "r")
    url = None
    t_end = time.monotonic() + 60
    while time.monotonic() < t_end:
        line = p.stdout.readline()
        if "dashboard: " in line:
            url = line.split("dashboard: ")[1].split()[0]
            break
    assert url, "the demo never printed the dashboard URL"
    assert httpx.get(url + "api/status", timeout=5).status_code == 200
    time.sleep(1.0)
    p.send_signal(signal.SIGINT)
    rest, _ = p.communicate(timeout=30)
    assert p.returncode == 130, rest
    assert "stopped" in rest
    try:
        httpx.get(url + "api/status", timeout=2)
        alive = True
    except httpx.HTTPError:
        alive = False
    assert not alive, "the pad service outlived the demo"


def test_a_failing_part_stops_the_demo_with_the_reason(tmp_path):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen(1)
        port = busy.getsockname()[1]
        p = run_demo(["--http", f"127.0.0.1:{port}"], tmp_path / "r")
        text, _ = p.communicate(timeout=90)
    assert p.returncode == 1
    assert "DEMO FAILED" in text and "pad" in text
