"""``tland demo --autopilot arducopter-sitl``: the demo's whole flight on the real autopilot."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

TLAND = str(Path(sys.executable).with_name("tland"))


@pytest.mark.slow
def test_the_demo_flies_arducopter_sitl_and_lands_on_the_pad(tmp_path, arducopter_sitl):
    out = tmp_path / "demo"
    p = subprocess.run([TLAND, "demo", "--autopilot", "arducopter-sitl", "--height", "4", "--hover-s", "1",
                        "--out", str(out)], capture_output=True, text=True, timeout=600, stdin=subprocess.DEVNULL)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-2000:]
    report = json.loads((out / "summary.json").read_text())
    assert report["landed"] and report["touchdown_error_m"] <= 0.05, p.stdout[-3000:]
    assert "Arming motors" in [s["text"] for s in report["statustexts"]]  # the autopilot's own words are kept


def test_the_demo_refuses_an_autopilot_it_does_not_know(tmp_path):
    p = subprocess.run([TLAND, "demo", "--autopilot", str(tmp_path / "no-such-binary")], capture_output=True,
                       text=True, timeout=60, stdin=subprocess.DEVNULL)
    assert p.returncode == 2 and "arducopter" in p.stderr
