"""`tland protocol schema` and `tland protocol validate`, run as a user would."""

from __future__ import annotations

import json
import subprocess

from protocol.messages import ALL_MESSAGES, default_pad_info


def run(tland_exe, *args):
    return subprocess.run([tland_exe, *args], capture_output=True, text=True, timeout=60, stdin=subprocess.DEVNULL)


def test_schema_writes_one_schema_per_message(tland_exe, tmp_path):
    r = run(tland_exe, "protocol", "schema", "--out", str(tmp_path))
    assert r.returncode == 0, r.stderr
    files = sorted(p.name for p in tmp_path.glob("*.schema.json"))
    assert files == sorted(f"{name}.schema.json" for name in ALL_MESSAGES)
    pad_schema = json.loads((tmp_path / "PadInfo.schema.json").read_text())
    assert "markers" in pad_schema["properties"]


def test_validate_accepts_the_default_pad(tland_exe, tmp_path):
    f = tmp_path / "pad.json"
    f.write_text(default_pad_info().model_dump_json())
    r = run(tland_exe, "protocol", "validate", str(f))
    assert r.returncode == 0 and "valid PadInfo" in r.stdout


def test_validate_prints_each_error_with_its_path_and_exits_2(tland_exe, tmp_path):
    d = default_pad_info().model_dump(mode="json")
    d["markers"][2]["size_m"] = -0.04
    d["site"]["lat_deg"] = 123.0
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(d))
    r = run(tland_exe, "protocol", "validate", str(f))
    assert r.returncode == 2
    assert "markers[2].size_m" in r.stderr and "site.lat_deg" in r.stderr
    assert str(f) in r.stderr


def test_validate_reports_unreadable_and_non_json_files(tland_exe, tmp_path):
    r = run(tland_exe, "protocol", "validate", str(tmp_path / "missing.json"))
    assert r.returncode == 2 and "cannot read" in r.stderr
    f = tmp_path / "junk.json"
    f.write_text("{not json")
    r = run(tland_exe, "protocol", "validate", str(f))
    assert r.returncode == 2 and "not JSON" in r.stderr


def test_unknown_subcommand_and_help(tland_exe):
    r = run(tland_exe, "no-such-thing")
    assert r.returncode == 2 and "unknown COMMAND" in r.stderr
    r = run(tland_exe, "--help")
    assert r.returncode == 0 and "protocol" in r.stdout and "experiment" in r.stdout
