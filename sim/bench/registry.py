"""``tland bench registry``: the registry under a fleet of simulated pads.

Three real processes on loopback: ``tland registry simpads`` (N pads, each with liveliness token,
info and status queryables, status published every period), ``tland registry`` (SQLite store in
a temporary directory), and this one as the client. Figures:

- discovery: seconds from the registry's start until it holds every pad's info and token
  (the pads were up first, so this is liveliness history + N info/status fetches),
- keeping up: status messages the registry took per second against N / period, and the age of
  each pad's last status as the registry holds it (pad stamp vs. now; same host, same clock)
  sampled during the window: if the registry fell behind, ages would grow past one period,
- query latency p50 / p99 / max over Zenoh (nearest ready within a radius, the full list, one
  pad's record + history) and over HTTP (nearest), measured one query at a time,
- the registry process's CPU share and resident memory over the window.

With ``--json`` stdout is one JSON object (the table goes to stderr).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

from protocol import clikit, keys
from protocol.messages import RegistryAnswer, parse
from registry.zenoh_config import ZenohSettings, open_session
from sim.testing.registry import TLAND, free_endpoint, start_registry

CENTER = (48.0803, 11.6380)


def _pct(xs: list[float], q: float) -> float:
    if not xs:
        return float("nan")
    s = sorted(xs)
    k = min(len(s) - 1, max(0, int(round(q / 100.0 * (len(s) - 1)))))
    return s[k]


def _summary_ms(xs_s: list[float]) -> dict[str, float]:
    ms = [x * 1000.0 for x in xs_s]
    return {"n": len(ms), "p50_ms": _pct(ms, 50), "p99_ms": _pct(ms, 99), "max_ms": max(ms) if ms else float("nan"),
            "mean_ms": statistics.fmean(ms) if ms else float("nan")}


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def _zget(session: Any, selector: str) -> tuple[float, bytes]:
    t0 = time.perf_counter()
    payload = b""
    for r in session.get(selector, timeout=5.0):
        if r.ok is None:
            raise RuntimeError(f"{selector}: {r.err.payload.to_bytes()[:200]!r}")
        payload = r.ok.payload.to_bytes()
    dt = time.perf_counter() - t0
    if not payload:
        raise RuntimeError(f"{selector}: no reply")
    return dt, payload


def run(pads: int, period_s: float, window_s: float, queries: int, seed: int) -> dict[str, Any]:
    with tempfile.TemporaryDirectory(prefix="tland-bench-registry-") as tmp:
        tmp_path = Path(tmp)
        sim_ep = free_endpoint()
        sim_log = open(tmp_path / "simpads.log", "wb")
        sim = subprocess.Popen(
            [TLAND, "registry", "simpads", "--count", str(pads), "--period-s", str(period_s), "--seed", str(seed),
             "--site", f"{CENTER[0]},{CENTER[1]}", "--spread-m", "20000", "--zenoh-listen", sim_ep,
             "--fleet", str(tmp_path / "fleet")],
            stdout=subprocess.PIPE, stderr=sim_log, text=True)
        try:
            line = sim.stdout.readline() if sim.stdout else ""
            if not line.startswith("tland-simpads ready"):
                raise RuntimeError(f"simpads did not start: {line!r}; see {tmp_path / 'simpads.log'}")
            t_start = time.monotonic()
            with start_registry(tmp_path, connect=[sim_ep], extra_args=["--log-level", "warning"]) as reg, \
                    httpx.Client(base_url=reg.http_url, timeout=10.0) as http:
                # 1. discovery
                while True:
                    h = http.get("/api/health").json()
                    if h["pads"] >= pads and h["online"] >= pads:
                        break
                    if time.monotonic() - t_start > 60.0:
                        raise RuntimeError(f"registry found only {h['pads']}/{pads} pads in 60 s")
                    time.sleep(0.02)
                discovery_s = time.monotonic() - t_start
                ready_pads = h["ready"]

                client = open_session(ZenohSettings(connect=(reg.zenoh_endpoint,)))
                try:
                    # 2. keeping up, while 3. queries run
                    h0, cpu0, t0 = http.get("/api/health").json(), _cpu_s(reg.pid), time.monotonic()
                    ages: list[float] = []
                    lat: dict[str, list[float]] = {"zenoh_nearest": [], "zenoh_list_all": [], "zenoh_pad": [], "http_nearest": []}
                    near = f"near={CENTER[0]},{CENTER[1]};radius_m=10000;ready=true;limit=5"
                    all_ = "limit=1000"
                    i = 0
                    next_age_sample = t0
                    while time.monotonic() - t0 < window_s or i < queries:
                        now = time.monotonic()
                        if now >= next_age_sample:
                            _, raw = _zget(client, f"{keys.REGISTRY_PADS}?{all_}")
                            wall = time.time()
                            ans = reg.fleet.read(RegistryAnswer, raw, role="registry")
                            ages += [wall - r.last_status.stamp_s for r in ans.pads if r.last_status is not None and r.online]
                            next_age_sample = now + 1.0
                        if i < queries:
                            kind = i % 4
                            if kind == 0:
                                dt, _ = _zget(client, f"{keys.REGISTRY_PADS}?{near}")
                                lat["zenoh_nearest"].append(dt)
                            elif kind == 1:
                                dt, _ = _zget(client, f"{keys.REGISTRY_PADS}?{all_}")
                                lat["zenoh_list_all"].append(dt)
                            elif kind == 2:
                                dt, _ = _zget(client, keys.registry_pad(f"sim-{i % pads:03d}") + "?limit=20")
                                lat["zenoh_pad"].append(dt)
                            else:
                                t = time.perf_counter()
                                r = http.get("/api/pads/nearest", params={"near": f"{CENTER[0]},{CENTER[1]}",
                                                                          "radius_m": 10000, "limit": 5})
                                r.raise_for_status()
                                lat["http_nearest"].append(time.perf_counter() - t)
                            i += 1
                        else:
                            time.sleep(0.05)
                    elapsed = time.monotonic() - t0
                    h1, cpu1 = http.get("/api/health").json(), _cpu_s(reg.pid)
                    rss = _rss_mb(reg.pid)
                finally:
                    client.close()
        finally:
            sim.terminate()
            try:
                sim.wait(10)
            except subprocess.TimeoutExpired:
                sim.kill()
                sim.wait()
            if sim.stdout:
                sim.stdout.close()
            sim_log.close()
    rate = (h1["status_received"] - h0["status_received"]) / elapsed
    return {
        "pads": pads,
        "period_s": period_s,
        "window_s": round(elapsed, 2),
        "discovery_s": round(discovery_s, 3),
        "ready_pads": ready_pads,
        "status_rate_hz": round(rate, 1),
        "status_rate_expected_hz": round(pads / period_s, 1),
        "status_age_p50_s": round(_pct(ages, 50), 3),
        "status_age_p99_s": round(_pct(ages, 99), 3),
        "status_age_max_s": round(max(ages), 3) if ages else None,
        "status_rejected": h1["status_rejected"],
        "write_queue_end": h1["write_queue"],
        "registry_cpu_pct": round(100.0 * (cpu1 - cpu0) / elapsed, 1),
        "registry_rss_mb": round(rss, 1),
        "latency": {k: {kk: round(vv, 3) for kk, vv in _summary_ms(v).items()} for k, v in lat.items()},
    }


def _table(r: dict[str, Any]) -> str:
    lines = [
        f"registry under {r['pads']} simulated pads (status every {r['period_s']:g} s), window {r['window_s']} s",
        "",
        f"  discovery (all pads with info, tokens from history)  {r['discovery_s']:8.3f} s",
        f"  ready pads                                            {r['ready_pads']:8d}",
        f"  status taken by the registry                          {r['status_rate_hz']:8.1f} /s"
        f"   (published: {r['status_rate_expected_hz']:.1f} /s)",
        f"  age of last status held  p50 / p99 / max              {r['status_age_p50_s']:.3f} / "
        f"{r['status_age_p99_s']:.3f} / {r['status_age_max_s']:.3f} s   (bound: one period)",
        f"  rejected statuses, writes queued at end               {r['status_rejected']}, {r['write_queue_end']}",
        f"  registry CPU, RSS                                     {r['registry_cpu_pct']:.1f} %, {r['registry_rss_mb']:.1f} MB",
        "",
        f"  {'query':<44} {'n':>5} {'p50 ms':>8} {'p99 ms':>8} {'max ms':>8}",
    ]
    names = {
        "zenoh_nearest": "zenoh  pads?near;radius_m=10km;ready;limit=5",
        "zenoh_list_all": "zenoh  pads?limit=1000 (every record)",
        "zenoh_pad": "zenoh  pad/{id}?limit=20 (record + history)",
        "http_nearest": "http   /api/pads/nearest (10 km, limit 5)",
    }
    for k, v in r["latency"].items():
        lines.append(f"  {names[k]:<44} {v['n']:>5} {v['p50_ms']:>8.2f} {v['p99_ms']:>8.2f} {v['max_ms']:>8.2f}")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    p = clikit.parser("tland bench registry", __doc__)
    p.add_argument("--pads", type=clikit.positive_int, default=200, metavar="N", help="simulated pads")
    p.add_argument("--period-s", type=clikit.positive_float, default=1.0, metavar="S",
                   help="status period of each pad, seconds")
    p.add_argument("--window-s", type=clikit.positive_float, default=10.0, metavar="S",
                   help="measurement window, seconds")
    p.add_argument("--queries", type=clikit.positive_int, default=800, metavar="N",
                   help="queries in total, four kinds in turn (at least 4)")
    p.add_argument("--seed", type=int, default=0, help="seed of the simulated pads")
    clikit.add_json(p, "the figures")
    args = p.parse_args(argv)
    if args.queries < 4:
        p.error(f"argument --queries: must be >= 4 (one of each kind), got {args.queries}")
    with clikit.JsonOutput(args.json) as out:
        return _main_body(args, out)


def _main_body(args: argparse.Namespace, out: clikit.JsonOutput) -> int:
    try:
        result = run(args.pads, args.period_s, args.window_s, args.queries, args.seed)
    except RuntimeError as exc:
        print(f"tland bench registry: {exc}", file=sys.stderr)
        return 1
    print(_table(result))
    out.emit(result)
    return 0
