"""The command line: help texts, option errors, the ready line, clean shutdown, the benchmark."""

from __future__ import annotations

import json
import signal
import subprocess

import httpx
import pytest

from protocol.messages import default_pad_info
from registry.store import SqliteStore
from sim.testing.registry import TLAND, start_registry


@pytest.mark.parametrize("argv, words", [
    (["registry", "--help"], ["liveliness", "--db", "--dsn", "near=LAT,LON", "router", "simpads"]),
    (["registry", "router", "--help"], ["router mode", "--listen", "--connect"]),
    (["registry", "simpads", "--help"], ["--count", "--period-s"]),
    (["bench", "registry", "--help"], ["p50", "--json", "--pads"]),
])
def test_help_explains_itself(argv, words):
    out = subprocess.run([TLAND, *argv], capture_output=True, text=True, timeout=30)
    assert out.returncode == 0
    for w in words:
        assert w in out.stdout, w


@pytest.mark.parametrize("args, message", [
    (["--http", "nohost"], "HOST:PORT"),
    (["--zenoh-connect", "127.0.0.1:7447"], "is not a Zenoh endpoint"),
    (["--dsn", "postgresql://u:pw@127.0.0.1:1/db"], "postgresql://u@127.0.0.1:1/db: cannot connect: "),
    (["--max-status-age-s", "-1"], "--max-status-age-s"),
    (["--dashboard-url", "http://x/"], "{pad_id}"),
])
def test_bad_options_exit_2_with_the_reason(tmp_path, args, message):
    out = subprocess.run([TLAND, "registry", "--db", str(tmp_path / "x.db"), *args] if "--dsn" not in args
                         else [TLAND, "registry", *args], capture_output=True, text=True, timeout=30)
    assert out.returncode == 2
    assert message in out.stderr


def test_sigterm_flushes_and_the_next_start_lists_the_stored_pads(tmp_path):
    db = tmp_path / "reg.db"
    with SqliteStore(db) as st:
        st.upsert_info(default_pad_info("stored-pad"), 1000.0)
    reg = start_registry(tmp_path, db_path=db)
    try:
        assert reg.ready_line.endswith("pads=1")
        body = httpx.get(f"{reg.http_url}/api/pads/stored-pad", timeout=5).json()
        assert body["record"]["online"] is False and body["record"]["first_seen_s"] == 1000.0
    finally:
        reg.proc.send_signal(signal.SIGTERM)
        assert reg.proc.wait(10) == 0
        reg.stop()


def test_benchmark_prints_figures_and_json(tmp_path):
    out = subprocess.run([TLAND, "bench", "registry", "--pads", "20", "--window-s", "1.5", "--queries", "40",
                          "--replicas", "2", "--json"], capture_output=True, text=True, timeout=240)
    assert out.returncode == 0, out.stderr
    runs = json.loads(out.stdout.strip().splitlines()[-1])["runs"]
    assert [(r["backend"], r["replicas"]) for r in runs] == [("sqlite", 1), ("postgresql", 2)]
    for result in runs:
        assert result["pads"] == 20 and result["store_pads"] == 20 and result["store_history_rows"] > 0
        assert result["status_rate_hz"] > 0 and result["status_rejected"] == 0
        assert len(result["registry_cpu_pct"]) == len(result["registry_rss_mb"]) == result["replicas"]
        for kind in ("zenoh_nearest", "zenoh_list_all", "zenoh_pad", "http_nearest"):
            lat = result["latency"][kind]
            assert lat["n"] + result["unanswered"][kind] == 10 and 0 < lat["p50_ms"] <= lat["p99_ms"] <= lat["max_ms"]
    assert "sqlite x1" in out.stderr and "postgresql x2" in out.stderr  # --json: the table goes to stderr


def test_zenoh_config_file_supplies_the_endpoints(tmp_path, fleet_factory):
    from sim.testing.registry import RegistryProcess, free_endpoint

    ep = free_endpoint()
    cfg = tmp_path / "zenoh.json5"
    cfg.write_text('{ // what a TLS deployment would extend with transport/link/tls\n'
                   f'  listen: {{ endpoints: ["{ep}"] }},\n}}\n')
    from sim.testing.fleet import fleet_at
    argv = [TLAND, "registry", "--db", str(tmp_path / "r.db"), "--http", "127.0.0.1:0", "--zenoh-config", str(cfg),
            *fleet_at(tmp_path / "fleet").args("registry", "registry")]
    with RegistryProcess(argv, tmp_path / "reg.log", tmp_path / "r.db", ep) as reg:
        fleet = fleet_factory(ep, count=2)
        from .conftest import wait_until

        wait_until(lambda: httpx.get(f"{reg.http_url}/api/health", timeout=5).json()["online"] == 2,
                   what="pads connected through the endpoint from the file")
        assert len(fleet.pad_ids) == 2


def test_missing_zenoh_config_file_is_exit_2(tmp_path):
    out = subprocess.run([TLAND, "registry", "--db", str(tmp_path / "x.db"), "--zenoh-config", str(tmp_path / "nope.json5")],
                         capture_output=True, text=True, timeout=30)
    assert out.returncode == 2 and "does not exist" in out.stderr
