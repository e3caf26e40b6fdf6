"""``tland demo``'s command line: every option checked before anything starts, each explained."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from sim.demo import build_parser

TLAND = str(Path(sys.executable).with_name("tland"))


@pytest.mark.parametrize("value", ["0", "-1"])
def test_demo_rejects_a_speed_that_is_not_positive_before_starting(tmp_path, value):
    out = tmp_path / "report"
    p = subprocess.run([TLAND, "demo", "--speed", value, "--out", str(out)], capture_output=True, text=True,
                       timeout=60, stdin=subprocess.DEVNULL)
    assert p.returncode == 2, p.stdout + p.stderr
    assert "--speed" in p.stderr and "must be > 0" in p.stderr
    assert not out.exists(), "the demo created its report directory before checking its options"
    assert "warm-up" not in p.stdout and "starting" not in p.stdout


@pytest.mark.parametrize("argv, option", [
    (["--height", "0.1"], "--height"), (["--hover-s", "-1"], "--hover-s"), (["--speed", "nan"], "--speed"),
    (["--pad-time-scale", "0"], "--pad-time-scale"), (["--ambient-c", "90"], "--ambient-c"),
    (["--wind", "1"], "--wind"), (["--gust-std", "-0.1"], "--gust-std"), (["--seed", "x"], "--seed"),
    (["--pad-id", "a/b"], "--pad-id"), (["--http", "nohost"], "--http"), (["--autopilot", "no-such"], "--autopilot"),
])
def test_demo_names_the_option_it_rejects(argv, option, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(argv)
    assert exc.value.code == 2
    assert f"argument {option}" in capsys.readouterr().err


def test_every_demo_option_says_its_default():
    p = build_parser()
    for action in p._actions:
        if action.dest in ("help",):
            continue
        assert action.help, f"{action.option_strings} has no help"
        assert "default" in action.help, f"{action.option_strings}: help does not say the default"


def test_demo_parses_its_defaults():
    a = build_parser().parse_args([])
    assert a.speed == 1.0 and a.wind == (1.0, 0.5) and a.height == 15.0 and a.out is None
