"""``tland pad`` on the command line: help, bad configuration refused at start, overrides."""

from __future__ import annotations

import json
import subprocess

from sim.testing.pad import tland_command


def run(*args: str, timeout_s: float = 30.0) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*tland_command(), "pad", *args], capture_output=True, text=True, timeout=timeout_s)


def test_help_explains_itself():
    r = run("--help")
    assert r.returncode == 0
    for flag in ("--sim", "--config", "--pad-id", "--zenoh-listen", "--http", "--time-scale", "--key", "--trust"):
        assert flag in r.stdout


def test_neither_sim_nor_config_is_refused():
    r = run()
    assert r.returncode == 2 and "--config" in r.stderr


def test_bad_config_is_rejected_with_file_field_and_reason(tmp_path):
    cfg = tmp_path / "pad.toml"
    cfg.write_text("[firmware]\nbaudrate = 1234\n")
    r = run("--sim", "--config", str(cfg))
    assert r.returncode == 2
    assert f"{cfg}: firmware.baudrate must be one of" in r.stderr


def test_bad_overrides_are_rejected():
    assert "--site" in run("--sim", "--site", "91,0", "--print-config").stderr
    assert "pad id" in run("--sim", "--pad-id", "a/b", "--print-config").stderr
    assert "--http" in run("--sim", "--http", "nohost", "--print-config").stderr
    assert "--zenoh-connect" in run("--sim", "--zenoh-mode", "client", "--print-config").stderr
    assert "only apply with --sim" in run("--config", "pad_service/examples/pad.toml", "--time-scale", "5").stderr


def test_overrides_reach_the_configuration(tmp_path):
    r = run("--sim", "--pad-id", "pad-x", "--name", "Roof", "--site", "47.5,8.25", "--zenoh-listen", "tcp/127.0.0.1:7999",
            "--zenoh-connect", "tcp/127.0.0.1:7000", "--http", "127.0.0.1:0", "--data-dir", str(tmp_path / "d"),
            "--time-scale", "7", "--ambient-c", "31", "--operator-token", "secret-token-1",
            "--print-config")
    assert r.returncode == 0, r.stderr
    cfg = json.loads(r.stdout)
    assert cfg["pad"]["pad_id"] == "pad-x" and cfg["pad"]["name"] == "Roof"
    assert cfg["pad"]["site"]["lat_deg"] == 47.5 and cfg["pad"]["site"]["lon_deg"] == 8.25
    assert cfg["zenoh"]["listen"] == ["tcp/127.0.0.1:7999"] and cfg["zenoh"]["connect"] == ["tcp/127.0.0.1:7000"]
    assert cfg["http"]["port"] == 0 and cfg["http"]["operator_token"] == "<redacted>"
    assert cfg["sim"]["time_scale"] == 7 and cfg["sim"]["ambient_c"] == 31
    assert "tland-sim-fleet-" in cfg["key_file"] and cfg["trust_file"].endswith("trust.toml")  # a throw-away fleet
    assert "generated a throw-away fleet" in r.stderr


def test_keys_from_the_command_line_and_a_missing_key_says_how_to_make_one(tmp_path):
    from protocol.trust import make_fleet
    f = make_fleet(tmp_path / "fleet", pads=["pad-x"])
    r = run("--sim", "--pad-id", "pad-x", "--key", str(f["pad-x"]), "--trust", str(f["trust"]), "--print-config")
    assert r.returncode == 0 and json.loads(r.stdout)["key_file"] == str(f["pad-x"])
    cfg = tmp_path / "pad.toml"
    cfg.write_text('[store]\ndata_dir = "data"\n')
    r = run("--config", str(cfg), "--print-config")
    assert r.returncode == 2 and "tland keys" in r.stderr


def test_pad_file_sets_the_geometry(tmp_path):
    from protocol.messages import Marker, MarkerKind, default_pad_info
    info = default_pad_info(pad_id="from-file").model_copy(update={"markers": [
        Marker(marker_id=0, kind=MarkerKind.ARUCO, x_m=0.0, y_m=0.0, size_m=0.2, aruco_dictionary="DICT_5X5_50", aruco_id=7),
        Marker(marker_id=1, kind=MarkerKind.BLOB, x_m=0.4, y_m=0.4, size_m=0.05)]})
    f = tmp_path / "pad.json"
    f.write_text(info.to_json())
    cfg = json.loads(run("--sim", "--pad", str(f), "--print-config").stdout)
    assert cfg["pad"]["pad_id"] == "from-file"
    assert [m["aruco_id"] for m in cfg["pad"]["markers"]] == [7, None]
    f.write_text('{"schema_version": 1, "pad_id": "x"}')
    r = run("--sim", "--pad", str(f), "--print-config")
    assert r.returncode == 2 and str(f) in r.stderr


def test_hardware_mode_without_hardware_keeps_serving_stale(tmp_path):
    import re
    import time

    import httpx

    from tests.conftest import free_tcp_port
    from protocol.trust import make_fleet
    make_fleet(tmp_path / "fleet", pads=["pad-01"])
    cfg = tmp_path / "pad.toml"
    cfg.write_text(f'[firmware]\nport = "{tmp_path}/no-such-tty"\n[i2c]\nbus = 250\n'
                   f'[trust]\nkey_file = "fleet/pad-01.key"\ntrust_file = "fleet/trust.toml"\n[store]\ndata_dir = "data"\n')
    proc = subprocess.Popen([*tland_command(), "pad", "--config", str(cfg), "--http", "127.0.0.1:0",
                             "--zenoh-listen", f"tcp/127.0.0.1:{free_tcp_port()}"],
                            stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = proc.stdout.readline()
        url = re.search(r"http=(\S+)", line).group(1)
        time.sleep(2.5)
        assert proc.poll() is None, "the service ended without its hardware"
        st = httpx.get(url + "/api/status", timeout=5).json()
        assert st["state"] == "STALE" and not st["ready"]
        assert any("no-such-tty" in r for r in st["reasons"])
        health = httpx.get(url + "/api/health", timeout=5).json()
        assert any("I2C bus 250" in p for p in health["sensors"]["problems"])
        assert health["link"]["reconnects"] >= 2  # it keeps trying, with backoff
    finally:
        proc.terminate()
        proc.wait(10)
