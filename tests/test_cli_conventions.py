"""Every ``tland`` command line follows the same conventions (issue 17, items 3 and 4).

- every option of every subcommand, experiment and benchmark has help text, and the help shows
  no reStructuredText (``double backticks``) and does not send the reader to a module docstring;
- ``tland --version`` prints the installed version;
- ``--json`` makes stdout exactly one strict JSON document (no NaN or Infinity);
- a bad argument stops the command before anything starts: exit code 2, the option named.

The help is read in-process: each ``main(argv + ["--help"])`` is run and every parser that
prints its help is inspected (its actions, and its subcommands' parsers).
"""

from __future__ import annotations

import argparse
import json
import math
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from protocol import clikit
from tland import cli

REPO = Path(__file__).resolve().parents[1]
TLAND = str(Path(sys.executable).with_name("tland"))

HELP_ARGVS: list[list[str]] = (
    [[name, "--help"] for name in cli.COMMANDS if name not in ("experiment", "bench")]
    + [["pad", "--sim", "--help"], ["pad", "operator", "--help"], ["pad", "operator", "add", "--help"],
       ["registry", "router", "--help"], ["registry", "simpads", "--help"], ["onboard", "check", "--help"],
       ["protocol", "regmap", "--help"]]
    + [["experiment", name, "--help"] for name in cli.EXPERIMENTS]
    + [["bench", name, "--help"] for name in cli.BENCHES]
)


def _parsers_of(p: argparse.ArgumentParser) -> list[argparse.ArgumentParser]:
    out = [p]
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sub in dict.fromkeys(a.choices.values()):  # aliases share a parser
                out += _parsers_of(sub)
    return out


def _help_of(argv: list[str], monkeypatch, capsys) -> tuple[list[argparse.ArgumentParser], str]:
    seen: list[argparse.ArgumentParser] = []
    original = argparse.ArgumentParser.print_help

    def record(self, file=None):
        seen.append(self)
        return original(self, file)

    monkeypatch.setattr(argparse.ArgumentParser, "print_help", record)
    with pytest.raises(SystemExit) as exc:
        cli.main(argv)
    assert exc.value.code in (0, None), f"tland {' '.join(argv)} exited {exc.value.code}"
    assert seen, f"tland {' '.join(argv)} printed no argparse help"
    return [q for p in seen for q in _parsers_of(p)], capsys.readouterr().out


@pytest.mark.parametrize("argv", HELP_ARGVS, ids=[" ".join(a[:-1]) for a in HELP_ARGVS])
def test_every_option_has_help_and_the_help_is_plain_text(argv, monkeypatch, capsys):
    parsers, text = _help_of(argv, monkeypatch, capsys)
    missing = []
    for p in parsers:
        for a in p._actions:
            if isinstance(a, (argparse._HelpAction, argparse._SubParsersAction)):
                continue
            if not a.help or a.help is argparse.SUPPRESS or not str(a.help).strip():
                missing.append(f"{p.prog}: {'/'.join(a.option_strings) or a.dest}")
        rendered = p.format_help()
        assert "``" not in rendered, f"{p.prog} --help shows reStructuredText backticks"
        assert "module docstring" not in rendered, f"{p.prog} --help refers to a module docstring"
        assert ":mod:" not in rendered and ":func:" not in rendered and ":class:" not in rendered, p.prog
    assert not missing, "options without help:\n  " + "\n  ".join(missing)
    assert "usage:" in text


@pytest.mark.parametrize("argv", [["sim-fc", "--help"], ["onboard", "--help"], ["pad", "--help"],
                                  ["registry", "--help"], ["registry", "router", "--help"]])
def test_commands_that_log_share_one_logging_convention(argv, monkeypatch, capsys):
    parsers, _ = _help_of(argv, monkeypatch, capsys)
    options = {o for a in parsers[0]._actions for o in a.option_strings}
    assert {"-v", "--verbose", "-q", "--quiet", "--log-level"} <= options


def test_logging_rule_info_by_default_v_debug_q_warning_log_level_wins():
    p = argparse.ArgumentParser()
    clikit.add_logging(p)
    level = lambda *a: clikit.log_level(p.parse_args(list(a)))  # noqa: E731
    assert level() == 20 and level("-v") == 10 and level("-q") == 30
    assert level("-v", "--log-level", "ERROR") == 40
    with pytest.raises(SystemExit):
        p.parse_args(["-v", "-q"])


def test_setup_logging_writes_records_at_that_level_to_stderr(capsys):
    import logging

    p = argparse.ArgumentParser()
    clikit.add_logging(p)
    root = logging.getLogger()
    level = root.level
    try:
        clikit.setup_logging(p.parse_args(["-q"]))
        logging.getLogger("tland.test").info("not shown")
        logging.getLogger("tland.test").warning("shown")
        clikit.setup_logging(p.parse_args(["-q"]))  # again: still one handler of ours
        assert sum(getattr(h, "tland_clikit", False) for h in root.handlers) == 1
    finally:
        for h in [h for h in root.handlers if getattr(h, "tland_clikit", False)]:
            root.removeHandler(h)
        root.setLevel(level)
    out, err = capsys.readouterr()
    assert "shown" in err and "not shown" not in err and out == ""


def test_logging_follows_stderr_after_the_stream_it_was_set_up_with_is_closed(monkeypatch):
    # a command run in-process under a capture that has ended, then a thread logging later
    import io
    import logging

    p = argparse.ArgumentParser()
    clikit.add_logging(p)
    root = logging.getLogger()
    level = root.level
    first, later = io.StringIO(), io.StringIO()
    errors: list[BaseException] = []
    monkeypatch.setattr(logging, "raiseExceptions", True)
    try:
        monkeypatch.setattr(sys, "stderr", first)
        clikit.setup_logging(p.parse_args([]))
        first.close()
        monkeypatch.setattr(sys, "stderr", later)
        handler = next(h for h in root.handlers if getattr(h, "tland_clikit", False))
        monkeypatch.setattr(handler, "handleError", lambda record: errors.append(sys.exc_info()[1]))
        logging.getLogger("tland.test").warning("after the first stream closed")
    finally:
        for h in [h for h in root.handlers if getattr(h, "tland_clikit", False)]:
            root.removeHandler(h)
        root.setLevel(level)
    assert errors == [] and "after the first stream closed" in later.getvalue()


def test_version_is_the_installed_distributions():
    from importlib import metadata

    r = subprocess.run([TLAND, "--version"], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == f"tland {metadata.version('tland')}"


# -- --json: one strict JSON document on stdout ------------------------------------------------

def _strict(text: str) -> object:
    def no_constants(name: str) -> object:
        raise AssertionError(f"stdout has {name}, which is not JSON")
    return json.loads(text, parse_constant=no_constants)


def test_json_dumps_writes_null_for_non_finite_numbers():
    doc = clikit.dumps({"a": math.nan, "b": [math.inf, 1.5], "c": (-math.inf,)})
    assert _strict(doc) == {"a": None, "b": [None, 1.5], "c": [None]}


def _json_run(argv: list[str], tmp_path: Path, timeout: float = 300) -> object:
    r = subprocess.run([TLAND, *argv], capture_output=True, text=True, timeout=timeout, cwd=tmp_path)
    assert r.returncode in (0, 1), f"exit {r.returncode}: {r.stderr[-2000:]}"
    assert r.stdout.strip(), f"nothing on stdout; stderr: {r.stderr[-2000:]}"
    assert r.stdout.count("\n") == 1 and r.stdout.endswith("\n"), f"stdout is not one line:\n{r.stdout[:2000]}"
    return _strict(r.stdout)


def _free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _recording(tmp_path: Path) -> Path:
    out = tmp_path / "rec"
    r = subprocess.run([TLAND, "render-sequence", "--scenario", "hover", "--out", str(out), "--max-frames", "3"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    return out


JSON_COMMANDS = {
    "experiment step-takeoff": ["experiment", "step-takeoff", "--geometric", "--max-m", "2", "--step-s", "1"],
    "experiment hover-mocap": ["experiment", "hover-mocap", "--geometric", "--duration-s", "2"],
    "experiment circle": ["experiment", "circle", "--geometric", "--laps", "0.1"],
    "experiment takeoff-landing": ["experiment", "takeoff-landing", "--geometric", "--height-m", "2"],
    "experiment landing-mc": ["experiment", "landing-mc", "--geometric", "--runs", "2", "--jobs", "1",
                              "--height-m", "3"],
    "experiment faults": ["experiment", "faults", "--geometric", "--runs", "1", "--only", "outliers"],
    "render-sequence": ["render-sequence", "--scenario", "hover", "--max-frames", "2"],
    "replay": ["replay", "REC"],
    "onboard check": ["onboard", "check", "--mavlink", "udpin:127.0.0.1:UDP_PORT", "--timeout", "0.3"],
    "experiment perception": ["experiment", "perception", "--scenario", "ffc"],
    "bench registry": ["bench", "registry", "--pads", "5", "--window-s", "1", "--queries", "8"],
    "bench firmware": ["bench", "firmware", "--hours", "0.01", "--rtt-samples", "3"],
    "bench perception": ["bench", "perception", "--frames", "3", "--replay-frames", "0"],
    "bench pad": ["bench", "pad", "--no-cold-start", "-n", "5"],
    "bench noise": ["bench", "noise", "--fractions", "0.01", "--seconds", "1"],
    "bench abuse": ["bench", "abuse", "--seconds", "1", "--clients", "2", "--rate", "10"],
}
# Not here, because they fly for minutes against real time or real autopilots: bench latency,
# experiment sitl-flights (their --json goes through the same clikit.JsonOutput / clikit.dumps).


@pytest.mark.parametrize("name", JSON_COMMANDS)
def test_json_makes_stdout_one_strict_json_document(name, tmp_path):
    argv = list(JSON_COMMANDS[name])
    argv = [a.replace("UDP_PORT", str(_free_udp_port())) for a in argv]
    if "REC" in argv:
        argv[argv.index("REC")] = str(_recording(tmp_path))
        argv += ["--out", str(tmp_path / "est.csv")]
    elif argv[0] in ("experiment", "render-sequence"):
        argv += ["--out", str(tmp_path / "out")]
    doc = _json_run([*argv, "--json"], tmp_path)
    assert isinstance(doc, dict) and doc


# -- bad arguments stop before anything starts -------------------------------------------------

BAD_ARGS = [
    (["sim-fc", "--speed", "-1"], "--speed"),
    (["sim-fc", "--gust-std", "-0.5"], "--gust-std"),
    (["sim-fc", "--camera-hz", "0"], "--camera-hz"),
    (["sim-fc", "--wind", "1,x"], "--wind"),
    (["onboard", "--speed", "0"], "--speed"),
    (["firmware-sim", "--time-scale", "0"], "--time-scale"),
    (["firmware-sim", "--ambient-c", "500"], "--ambient-c"),
    (["pad", "--sim", "--time-scale", "-3"], "--time-scale"),
    (["pad", "--sim", "--lease-s", "0"], "--lease-s"),
    (["registry", "--max-status-age-s", "-1"], "--max-status-age-s"),
    (["registry", "simpads", "--count", "0", "--fleet", "."], "--count"),
    (["registry", "simpads", "--ready-fraction", "2", "--fleet", "."], "--ready-fraction"),
    (["experiment", "step-takeoff", "--step-m", "0"], "--step-m"),
    (["experiment", "circle", "--speed-mps", "-1"], "--speed-mps"),
    (["experiment", "landing-mc", "--runs", "0"], "--runs"),
    (["experiment", "landing-mc", "--jobs", "0"], "--jobs"),
    (["experiment", "hover-mocap", "--latency-s", "-0.1"], "--latency-s"),
    (["experiment", "takeoff-landing", "--gust-mps", "-1"], "--gust-mps"),
    (["experiment", "perception", "--scenario", "hover", "--frames", "0"], "--frames"),
    (["bench", "latency", "--speed", "0"], "--speed"),
    (["bench", "registry", "--pads", "0"], "--pads"),
    (["bench", "firmware", "--hours", "-1"], "--hours"),
    (["bench", "pad", "--time-scale", "0"], "--time-scale"),
    (["bench", "abuse", "--clients", "-1"], "--clients"),
    (["bench", "noise", "--fractions", "0.1,2"], "--fractions"),
    (["bench", "perception", "--frames", "0"], "--frames"),
    (["render-sequence", "--scenario", "hover", "--out", "x", "--every", "0"], "--every"),
]


@pytest.mark.parametrize("argv, option", BAD_ARGS, ids=[" ".join(a) for a, _ in BAD_ARGS])
def test_a_bad_argument_fails_before_anything_starts(argv, option, tmp_path):
    r = subprocess.run([TLAND, *argv], capture_output=True, text=True, timeout=60, cwd=tmp_path)
    assert r.returncode == 2, f"exit {r.returncode}; stderr: {r.stderr[-1000:]}"
    assert option in r.stderr, r.stderr
    assert not r.stdout.strip(), f"it printed on stdout: {r.stdout[:500]}"
    assert not any(tmp_path.iterdir()), f"it wrote {sorted(p.name for p in tmp_path.iterdir())}"


def test_a_zenoh_port_in_use_is_one_line_naming_the_endpoint():
    from protocol.zenoh_config import open_error

    exc = RuntimeError("Can not create a new TCP listener bound to tcp/127.0.0.1:7599: [127.0.0.1:7599: Address "
                       "already in use (os error 98) at /root/.cargo/git/checkouts/zenoh/io/zenoh-link-commons/src/"
                       "tcp.rs:61.] at /root/.cargo/git/checkouts/zenoh/io/zenoh-links/zenoh-link-tcp/src/unicast.rs:338.")
    text = open_error(exc, listen=["tcp/127.0.0.1:7599"])
    assert "tcp/127.0.0.1:7599" in text and "in use" in text
    assert ".rs" not in text and "\n" not in text and "cargo" not in text


UNIT_WORDS = {  # an option named for its unit says that unit in its help
    "-s": ("second", " s", "s)", "[s]"), "-m": ("metre", " m", "m)", "[m]"), "-c": ("degc", "deg c", "°c", "[c]"),
    "-mps": ("m/s",), "-deg": ("deg",), "-hz": ("hz", "frames per"), "-days": ("day",),
}


@pytest.mark.parametrize("argv", HELP_ARGVS, ids=[" ".join(a[:-1]) for a in HELP_ARGVS])
def test_an_option_named_for_its_unit_says_the_unit(argv, monkeypatch, capsys):
    parsers, _ = _help_of(argv, monkeypatch, capsys)
    bad = []
    for p in parsers:
        for a in p._actions:
            for opt in a.option_strings:
                suffix = next((s for s in UNIT_WORDS if opt.endswith(s) and opt.count("-") > 2), None)
                if suffix and not any(w in f" {(a.help or '').lower()} " for w in UNIT_WORDS[suffix]):
                    bad.append(f"{p.prog} {opt}: {a.help!r}")
    assert not bad, "help without the unit its name promises:\n  " + "\n  ".join(bad)


@pytest.mark.parametrize("argv", HELP_ARGVS, ids=[" ".join(a[:-1]) for a in HELP_ARGVS])
def test_an_option_with_a_default_shows_it(argv, monkeypatch, capsys):
    parsers, _ = _help_of(argv, monkeypatch, capsys)
    bad = []
    for p in parsers:
        fmt = p._get_formatter()
        for a in p._actions:
            if a.nargs == 0 or a.default in (None, argparse.SUPPRESS, []) or not a.option_strings:
                continue
            if "default" not in fmt._get_help_string(a):
                bad.append(f"{p.prog} {'/'.join(a.option_strings)}")
    assert not bad, "options whose help does not show their default:\n  " + "\n  ".join(bad)
