"""``tland onboard``'s command line: self-explaining help, and bad input refused before anything connects."""

from __future__ import annotations

import argparse
import io
import json
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

import onboard.cli as cli
from onboard.mission.status import Reporter

REPO = Path(__file__).resolve().parents[2]
TLAND = [sys.executable, "-m", "tland.cli"]
_FLEET_DIR = tempfile.TemporaryDirectory(prefix="tland-test-fleet-")  # removed when the tests end


def _fleet_args() -> list[str]:
    from sim.testing.fleet import make_fleet
    return make_fleet(_FLEET_DIR.name, vehicles=["uav-01"]).args("uav-01", "vehicle")


GOOD = ["--camera", "sim:uav-01", "--radar", "mavlink", "--pad", "pad-01", "--zenoh-connect", "tcp/127.0.0.1:7447",
        *_fleet_args()]


@pytest.fixture
def no_app(monkeypatch):
    """Fails the test if the CLI gets as far as starting the app (opening anything)."""
    started = []

    class Refuse:
        def __init__(self, cfg):
            started.append(cfg)

        def run(self):
            return 0

    monkeypatch.setattr(cli, "OnboardApp", Refuse)
    return started


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_main(argv, capsys):
    rc = cli.main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


# ---------------------------------------------------------------- help
def test_every_option_has_help_with_its_default():
    parser = cli.build_parser()
    fmt = parser._get_formatter()
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        text = fmt._get_help_string(action) % {"default": action.default}
        assert action.help, f"{action.option_strings} has no help"
        if action.nargs != 0:  # flags are off unless given
            assert "default" in text, f"{action.option_strings}: help does not say its default: {text!r}"


def test_help_states_units_and_the_safe_defaults():
    text = cli.build_parser().format_help()
    assert "(default: 15.0)" in text and "mission height, metres" in text
    assert "none (default): estimate and publish only" in text
    assert "(default: udpin:0.0.0.0:14540)" in text


def test_epilog_examples_use_the_right_ports():
    text = cli.build_parser().format_help()
    assert "--mavlink udpin:0.0.0.0:14540" in text  # PX4's companion link
    assert "--mavlink tcp:127.0.0.1:5762" in text   # ArduCopter SITL SERIAL1
    assert "tland onboard check --mavlink" in text
    assert "14550" not in text                      # the ground station's port is not the companion's
    assert "exit codes: 0 landed" in text and "143 SIGTERM" in text


# ---------------------------------------------------------------- bad input, before anything connects
@pytest.mark.parametrize("argv, expected", [
    (["--mavlink", "http://fc"], "expected one of"),
    (["--mavlink", "serial:///dev/ttyACM0"], "needs a baud"),
    (["--mavlink", "/dev/tland-no-such-tty"], "serial device /dev/tland-no-such-tty does not exist"),
    (["--camera", "/dev/video97"], "video device /dev/video97 does not exist"),
    (["--camera", "v4l2:/dev/video97"], "video device /dev/video97 does not exist"),
    (["--camera", "replay:/nonexistent/rec"], "directory /nonexistent/rec does not exist"),
    (["--camera", "webcam"], "expected v4l2:/dev/videoN, /dev/videoN, replay:DIR, zenoh:KEY or sim:VEHICLE_ID"),
    (["--camera", "sim:uav/01"], "forbidden character"),
    (["--radar", "/dev/tland-no-radar"], "serial device /dev/tland-no-radar does not exist"),
    (["--pad", "pad 02"], "whitespace"),
    (["--zenoh-connect", "tcp://127.0.0.1:7447"], "e.g. tcp/127.0.0.1:7447"),
    (["--vehicle-id", "uav-02"], "the key of vehicle uav-01"),
    (["--radar-cfg", "x.cfg"], "go together"),
    (["--landing-yaw", "north"], "expected auto, keep or degrees"),
])
def test_bad_input_is_refused_with_exit_2_before_anything_starts(argv, expected, capsys, no_app):
    rc, out, err = run_main([*GOOD, *argv], capsys)
    assert rc == 2
    assert expected in err and "nothing was started" in err
    assert out == "" and no_app == []


def test_missing_zenoh_connect_says_how_the_pad_is_reached(capsys, no_app, tmp_path):
    from sim.testing.fleet import make_fleet
    keys = make_fleet(tmp_path / "fleet", vehicles=["uav-01"]).args("uav-01", "vehicle")
    rc, out, err = run_main(["--camera", "sim:uav-01", "--mission", "takeoff-land", *keys], capsys)
    assert rc == 2 and no_app == []
    assert "no --zenoh-connect: tland reaches the pad over Zenoh" in err
    assert "--zenoh-connect tcp/127.0.0.1:7447" in err
    assert "--key" not in err


def test_no_key_is_a_clear_startup_error_that_says_how_to_make_one(capsys, no_app, tmp_path):
    rc, _, err = run_main(["--camera", "sim:uav-01", "--zenoh-connect", "tcp/127.0.0.1:7447"], capsys)
    assert rc == 2 and no_app == []
    assert "no --key FILE and --trust FILE" in err and "tland keys new --role ROLE" in err
    from sim.testing.fleet import make_fleet
    f = make_fleet(tmp_path / "fleet", pads=["pad-01"])
    rc, _, err = run_main(["--camera", "sim:uav-01", "--zenoh-connect", "tcp/127.0.0.1:7447", *f.args("pad-01")], capsys)
    assert rc == 2 and "a vehicle key is needed" in err  # a pad's key cannot fly a vehicle


def test_all_problems_are_listed_at_once(capsys, no_app):
    rc, _, err = run_main(["--mavlink", "bogus", "--camera", "/dev/video97", "--radar", "/dev/nope"], capsys)
    assert rc == 2
    assert "--mavlink" in err and "/dev/video97" in err and "/dev/nope" in err and "--zenoh-connect" in err


@pytest.mark.parametrize("opt, value", [("--speed", "0"), ("--takeoff-height", "-1"), ("--hover-s", "nan"),
                                        ("--max-height", "0"), ("--ready-timeout", "x")])
def test_numbers_are_checked(opt, value, capsys, no_app):
    with pytest.raises(SystemExit) as exc:
        cli.main([*GOOD, opt, value])
    assert exc.value.code == 2 and no_app == []
    assert opt in capsys.readouterr().err


def test_listening_port_in_use_is_refused(capsys, no_app):
    port = _free_udp_port()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as holder:
        holder.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as pymavlink binds
        holder.bind(("0.0.0.0", port))
        rc, _, err = run_main([*GOOD, "--mavlink", f"udpin:0.0.0.0:{port}"], capsys)
    assert rc == 2 and no_app == []
    assert f"UDP port {port} is already in use by another process: another tland onboard or a ground station?" in err


def test_mavsdk_url_and_a_good_command_line_start_the_app(capsys, no_app, tmp_path):
    port = _free_udp_port()
    rc, _, err = run_main([*GOOD, "--mavlink", f"udpin://0.0.0.0:{port}", "--camera", f"replay:{tmp_path}"], capsys)
    assert rc == 0 and err == ""
    (cfg,) = no_app
    assert cfg.mavlink_url == f"udpin://0.0.0.0:{port}" and cfg.camera == f"replay:{tmp_path}"


def test_check_subcommand_is_dispatched_without_breaking_the_options(capsys, no_app):
    with pytest.raises(SystemExit) as exc:
        cli.main(["check", "--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    assert "tland onboard check" in text and "--mode" in text and "(default: own)" in text
    assert cli.main(["check", "--mavlink", "ftp://x"]) == 2
    assert "expected one of" in capsys.readouterr().err
    assert no_app == []


# ---------------------------------------------------------------- the real process
def test_the_process_refuses_bad_input_readably_and_fast():
    t0 = time.monotonic()
    p = subprocess.run([*TLAND, "onboard", *GOOD, "--mavlink", "udpin://0.0.0.0:99999"], capture_output=True,
                       text=True, timeout=60, cwd=REPO)
    assert p.returncode == 2
    assert p.stdout == ""
    assert "tland onboard: --mavlink: MAVLink URL 'udpin://0.0.0.0:99999'" in p.stderr
    assert "Traceback" not in p.stderr
    assert time.monotonic() - t0 < 30


# ---------------------------------------------------------------- errors readable on stderr, JSON on stdout
def test_reporter_writes_errors_readably_to_stderr_and_valid_json_to_stdout():
    out, err = io.StringIO(), io.StringIO()
    rep = Reporter(out, lambda: 1.0, err=err)
    rep.emit("link", state="up")
    rep.emit("error", message="no HEARTBEAT from an autopilot on udpin:0.0.0.0:14540 within 20 s")
    rep.emit("warning", message="waiting for a healthy estimate", height_m=float("nan"))
    rep.emit("result", outcome="error", reason="no HEARTBEAT from an autopilot on udpin:0.0.0.0:14540 within 20 s")
    rep.emit("result", outcome="failsafe", reason="estimate unhealthy for 30 s")
    rep.emit("result", outcome="landed", reason="landed and disarmed")
    lines = [json.loads(line) for line in out.getvalue().splitlines()]  # every line parses
    assert [r["event"] for r in lines] == ["link", "error", "warning", "result", "result", "result"]
    assert lines[2]["height_m"] is None
    assert err.getvalue().splitlines() == [
        "tland onboard: error: no HEARTBEAT from an autopilot on udpin:0.0.0.0:14540 within 20 s",
        "tland onboard: warning: waiting for a healthy estimate",
        "tland onboard: failsafe: estimate unhealthy for 30 s",
    ]
