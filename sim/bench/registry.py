"""``tland bench registry``: the registry under a fleet of simulated pads.

Real processes on loopback: ``tland registry simpads`` (N pads, each with liveliness token,
info and status queryables, status published every period), K ``tland registry`` replicas
sharing one store, and this one as the client. The same run is made once per backend and the
figures printed side by side: SQLite (a file in a temporary directory; one replica) and
PostgreSQL (``--dsn``, or a throw-away durable server from Debian's binaries, a fresh database
per run; ``--replicas`` K). Figures:

- discovery: seconds from the first registry's start until every replica holds every pad's
  info and token (the pads were up first, so this is liveliness history + N info/status fetches),
- keeping up: status messages the registry took per second against N / period, and the age of
  each pad's last status as the registry holds it (pad stamp vs. now; same host, same clock)
  sampled during the window: if the registry fell behind, ages would grow past one period,
- query latency p50 / p99 / max over Zenoh (nearest ready within a radius, the full list, one
  pad's record + history; with K replicas, the time to the *first* answer, which is what the
  divert client takes) and over HTTP (nearest, from the first replica), one query at a time,
- each replica's CPU share and resident memory over the window,
- the store afterwards: pad rows, history rows, bytes on disk (RecordStore.size()).

With ``--json`` stdout is one JSON object (the table goes to stderr).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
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
from registry.backends import open_store
from sim.testing.postgres import PostgresUnavailable, start_postgres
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
    """Seconds to the first reply (several replicas may answer) and its payload."""
    import zenoh

    t0 = time.perf_counter()
    for r in session.get(selector, timeout=5.0, consolidation=zenoh.ConsolidationMode.NONE):
        if r.ok is None:
            raise RuntimeError(f"{selector}: {r.err.payload.to_bytes()[:200]!r}")
        return time.perf_counter() - t0, r.ok.payload.to_bytes()
    raise RuntimeError(f"{selector}: no reply")


def run(pads: int, period_s: float, window_s: float, queries: int, seed: int, dsn: str | None = None,
        replicas: int = 1) -> dict[str, Any]:
    """One run; ``dsn`` None: SQLite in the temporary directory (then ``replicas`` must be 1)."""
    if dsn is None and replicas != 1:
        raise RuntimeError("SQLite serves one registry process; replicas need --dsn postgresql://...")
    with tempfile.TemporaryDirectory(prefix="tland-bench-registry-") as tmp, contextlib.ExitStack() as stack:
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
            regs = [stack.enter_context(start_registry(tmp_path, connect=[sim_ep], dsn=dsn, name=f"registry-{k}",
                                                       extra_args=["--log-level", "warning"]))
                    for k in range(replicas)]
            reg = regs[0]
            with httpx.Client(base_url=reg.http_url, timeout=10.0) as http:
                # 1. discovery
                for r in regs:
                    while True:
                        h = httpx.get(f"{r.http_url}/api/health", timeout=10.0).json()
                        if h["pads"] >= pads and h["online"] >= pads:
                            break
                        if time.monotonic() - t_start > 120.0:
                            raise RuntimeError(f"a registry found only {h['pads']}/{pads} pads in 120 s")
                        time.sleep(0.02)
                discovery_s = time.monotonic() - t_start
                ready_pads = h["ready"]

                client = open_session(ZenohSettings(connect=(reg.zenoh_endpoint,)))
                try:
                    # 2. keeping up, while 3. queries run
                    h0, t0 = http.get("/api/health").json(), time.monotonic()
                    cpu0 = [_cpu_s(r.pid) for r in regs]
                    ages: list[float] = []
                    lat: dict[str, list[float]] = {"zenoh_nearest": [], "zenoh_list_all": [], "zenoh_pad": [], "http_nearest": []}
                    unanswered = dict.fromkeys(lat, 0)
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
                            if kind < 3:
                                name, selector = [("zenoh_nearest", f"{keys.REGISTRY_PADS}?{near}"),
                                                  ("zenoh_list_all", f"{keys.REGISTRY_PADS}?{all_}"),
                                                  ("zenoh_pad", keys.registry_pad(f"sim-{i % pads:03d}") + "?limit=20")][kind]
                                try:
                                    lat[name].append(_zget(client, selector)[0])
                                except RuntimeError:  # no good answer within the 5 s timeout
                                    unanswered[name] += 1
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
                    h1, cpu1 = http.get("/api/health").json(), [_cpu_s(r.pid) for r in regs]
                    rss = [_rss_mb(r.pid) for r in regs]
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
        stack.close()  # the replicas flush their writes and exit
        with open_store(db=None if dsn else regs[0].db_path, dsn=dsn) as st:
            size = st.size()
    rate = (h1["status_received"] - h0["status_received"]) / elapsed
    return {
        "backend": "postgresql" if dsn else "sqlite",
        "replicas": replicas,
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
        "registry_cpu_pct": [round(100.0 * (c1 - c0) / elapsed, 1) for c0, c1 in zip(cpu0, cpu1)],
        "registry_rss_mb": [round(x, 1) for x in rss],
        "store_pads": size.pads,
        "store_history_rows": size.history_rows,
        "store_mb": round(size.bytes / 1e6, 2),
        "latency": {k: {kk: round(vv, 3) for kk, vv in _summary_ms(v).items()} for k, v in lat.items()},
        "unanswered": unanswered,
    }


_QUERY_NAMES = {
    "zenoh_nearest": "zenoh pads?near 10 km;ready;limit=5",
    "zenoh_list_all": "zenoh pads?limit=1000 (all records)",
    "zenoh_pad": "zenoh pad/{id}?limit=20 (+history)",
    "http_nearest": "http /api/pads/nearest 10 km",
}


def _table(results: list[dict[str, Any]]) -> str:
    """The runs side by side, one column each."""
    def cols(f) -> str:  # type: ignore[no-untyped-def]
        return "".join(f"{f(r):>22}" for r in results)

    r0 = results[0]
    lines = [
        f"registry under {r0['pads']} simulated pads (status every {r0['period_s']:g} s), window {r0['window_s']} s",
        "",
        f"  {'':<44}" + cols(lambda r: f"{r['backend']} x{r['replicas']}"),
        f"  {'discovery (all replicas: every pad), s':<44}" + cols(lambda r: f"{r['discovery_s']:.3f}"),
        f"  {'ready pads':<44}" + cols(lambda r: r["ready_pads"]),
        f"  {'statuses taken / published per s (one)':<44}"
        + cols(lambda r: f"{r['status_rate_hz']:.0f} / {r['status_rate_expected_hz']:.0f}"),
        f"  {'age of last status p50 / p99, s':<44}"
        + cols(lambda r: f"{r['status_age_p50_s']:.2f} / {r['status_age_p99_s']:.2f}"),
        f"  {'rejected statuses, writes queued at end':<44}"
        + cols(lambda r: f"{r['status_rejected']}, {r['write_queue_end']}"),
        f"  {'CPU per replica, %':<44}" + cols(lambda r: " ".join(f"{c:.0f}" for c in r["registry_cpu_pct"])),
        f"  {'RSS per replica, MB':<44}" + cols(lambda r: " ".join(f"{m:.0f}" for m in r["registry_rss_mb"])),
        f"  {'store: pads, history rows':<44}" + cols(lambda r: f"{r['store_pads']}, {r['store_history_rows']}"),
        f"  {'store on disk, MB':<44}" + cols(lambda r: f"{r['store_mb']:.2f}"),
        f"  {'Zenoh queries unanswered in 5 s':<44}" + cols(lambda r: sum(r["unanswered"].values())),
        "",
        f"  {'query latency p50 / p99, ms':<44}" + cols(lambda r: ""),
    ]
    for k, name in _QUERY_NAMES.items():
        lines.append(f"  {name:<44}" + cols(lambda r, k=k: f"{r['latency'][k]['p50_ms']:.2f} / {r['latency'][k]['p99_ms']:.2f}"))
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
    p.add_argument("--backends", default="sqlite,postgresql", metavar="LIST",
                   help="comma-separated, run in this order and printed side by side (default: sqlite,postgresql)")
    p.add_argument("--dsn", metavar="URL", default=None,
                   help="PostgreSQL database for the postgresql runs (its tables are used as they are; default: a "
                        "throw-away durable server from Debian's postgresql package, a fresh database per run)")
    p.add_argument("--replicas", type=clikit.positive_int, default=1, metavar="K",
                   help="registry processes sharing the PostgreSQL store (SQLite runs always use one)")
    clikit.add_json(p, "the figures")
    args = p.parse_args(argv)
    if args.queries < 4:
        p.error(f"argument --queries: must be >= 4 (one of each kind), got {args.queries}")
    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    if not backends or any(b not in ("sqlite", "postgresql") for b in backends):
        p.error(f"argument --backends: sqlite and/or postgresql, got {args.backends!r}")
    # SIGTERM unwinds like an exception, so the simulated pads, replicas and server are stopped
    signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))
    with clikit.JsonOutput(args.json) as out:
        return _main_body(args, backends, out)


def _main_body(args: argparse.Namespace, backends: list[str], out: clikit.JsonOutput) -> int:
    results = []
    try:
        with contextlib.ExitStack() as stack:
            server = None
            for n, backend in enumerate(backends):
                dsn = None
                if backend == "postgresql":
                    dsn = args.dsn
                    if dsn is None:
                        if server is None:
                            server = stack.enter_context(start_postgres(durable=True))
                        dsn = server.create_database(f"bench{n}")
                results.append(run(args.pads, args.period_s, args.window_s, args.queries, args.seed, dsn=dsn,
                                   replicas=args.replicas if dsn else 1))
    except (RuntimeError, PostgresUnavailable) as exc:
        print(f"tland bench registry: {exc}", file=sys.stderr)
        return 1
    print(_table(results))
    out.emit({"runs": results})
    return 0
