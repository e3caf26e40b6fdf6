"""``tland bench abuse``: request handling of a ``tland pad --sim`` while it is being abused.

200 dashboards hold ``/api/live`` open (WebSocket clients in this process that read everything),
a Zenoh session puts malformed phase hints and releases at 300/s on the pad's session keys (not
JSON, JSON that is no signed message, signed by nobody), and malformed HTTP puts arrive at the
same rate on the controls (bad JSON, no token, oversized). Meanwhile ``GET /api/status`` is timed
at 20 Hz:

    status_p50_ms / status_p99_ms / status_max_ms   the latency of one status read
    events_added       rows the event log grew by during the abuse (malformed input must become
                       counters, not events)
    ws_clients         WebSocket clients still connected at the end
    zenoh_puts, http_puts   what was sent

    tland bench abuse [--seconds 15] [--clients 200] [--rate 300] [--json]
"""

from __future__ import annotations

import argparse
import asyncio
import json
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import httpx
import websockets
import zenoh

from protocol import clikit, keys
from sim.testing.pad import start_sim_pad

TIME_SCALE = 50.0
STATUS_PERIOD_S = 0.05
JUNK = (b"not json", b"{}", b'{"schema_version": 1, "pad_id": "x"}', b"\xff" * 64,
        b'{"payload": "' + b"A" * 512 + b'", "sig": "00"}')
BAD_HTTP = ((b"{", {}), (b'{"on": Infinity}', {}), (b"x" * 8192, {}), (b'{"on": true}', {"Authorization": "Bearer nope-nope"}))


def _zenoh(endpoint: str) -> zenoh.Session:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps("client"))
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(cfg)


def _zenoh_flood(endpoint: str, pad_id: str, rate: float, stop: threading.Event, sent: list[int]) -> None:
    z = _zenoh(endpoint)
    try:
        pubs = [keys.pad_session_phase(pad_id, f"s{i}") for i in range(8)] + \
               [keys.pad_session_release(pad_id, f"s{i}") for i in range(8)]
        n = 0
        t0 = time.monotonic()
        while not stop.is_set():
            z.put(pubs[n % len(pubs)], JUNK[n % len(JUNK)])
            n += 1
            time.sleep(max(0.0, t0 + n / rate - time.monotonic()))
        sent.append(n)
    finally:
        z.close()


def _http_flood(url: str, rate: float, stop: threading.Event, sent: list[int]) -> None:
    n = 0
    t0 = time.monotonic()
    with httpx.Client(base_url=url, timeout=5) as c:
        while not stop.is_set():
            body, headers = BAD_HTTP[n % len(BAD_HTTP)]
            try:
                c.post("/api/control/heating", content=body, headers={"Content-Type": "application/json", **headers})
            except httpx.HTTPError:
                pass
            n += 1
            time.sleep(max(0.0, t0 + n / rate - time.monotonic()))
    sent.append(n)


async def _dashboards(url: str, n: int, stop: threading.Event, connected: list[int]) -> None:
    ws_url = url.replace("http://", "ws://") + "/api/live"

    async def one() -> bool:
        try:
            async with websockets.connect(ws_url, max_size=None, open_timeout=20) as ws:
                while not stop.is_set():
                    try:
                        await asyncio.wait_for(ws.recv(), 0.5)
                    except asyncio.TimeoutError:
                        pass
                return True
        except (OSError, websockets.WebSocketException, asyncio.TimeoutError):
            return False

    results = await asyncio.gather(*(one() for _ in range(n)))
    connected.append(sum(results))


def _events_after(c: httpx.Client, after_id: int) -> tuple[int, int]:
    """(how many events have an id above ``after_id``, the last id)."""
    n, last = 0, after_id
    while True:
        page = c.get("/api/events", params={"since": last, "limit": 5000}).json()
        if not page:
            return n, last
        n, last = n + len(page), page[-1]["id"]


def run(seconds: float, clients: int, rate: float, work: Path) -> dict[str, Any]:
    pad = start_sim_pad(work, pad_id="pad-abuse", time_scale=TIME_SCALE)
    stop = threading.Event()
    try:
        c = httpx.Client(base_url=pad.http_url, timeout=30)
        connected: list[int] = []
        ws_thread = threading.Thread(target=lambda: asyncio.run(_dashboards(pad.http_url, clients, stop, connected)),
                                     daemon=True)
        ws_thread.start()
        time.sleep(3.0)  # let the dashboards connect
        _, first_event = _events_after(c, 0)
        zsent: list[int] = []
        hsent: list[int] = []
        floods = [threading.Thread(target=_zenoh_flood, args=(pad.zenoh_endpoint, pad.pad_id, rate, stop, zsent), daemon=True),
                  threading.Thread(target=_http_flood, args=(pad.http_url, rate, stop, hsent), daemon=True)]
        for t in floods:
            t.start()
        lat = []
        t_end = time.monotonic() + seconds
        while time.monotonic() < t_end:
            t0 = time.monotonic()
            c.get("/api/status").raise_for_status()
            lat.append((time.monotonic() - t0) * 1000.0)
            time.sleep(max(0.0, STATUS_PERIOD_S - (time.monotonic() - t0)))
        stop.set()
        for t in floods:
            t.join(10)
        ws_thread.join(15)
        events_added, _ = _events_after(c, first_event)
        trust = c.get("/api/health").json().get("trust", {}).get("refused", {})
        c.close()
    finally:
        stop.set()
        pad.stop()
    lat.sort()
    return {"seconds": seconds, "clients": clients, "rate_per_s": rate,
            "status_p50_ms": round(statistics.median(lat), 1), "status_p99_ms": round(lat[int(0.99 * (len(lat) - 1))], 1),
            "status_max_ms": round(lat[-1], 1), "status_reads": len(lat), "events_added": events_added,
            "ws_clients": connected[0] if connected else 0, "zenoh_puts": zsent[0] if zsent else 0,
            "http_puts": hsent[0] if hsent else 0, "refused": trust}


def main(argv: list[str] | None = None) -> int:
    ap = clikit.parser("tland bench abuse", __doc__.split("\n\n")[0], epilog=__doc__)
    ap.add_argument("--seconds", type=clikit.positive_float, default=15.0, metavar="S", help="length of the abuse, seconds")
    ap.add_argument("--clients", type=clikit.nonneg_int, default=200, metavar="N", help="WebSocket dashboards")
    ap.add_argument("--rate", type=clikit.nonneg_float, default=300.0, metavar="HZ",
                    help="malformed Zenoh puts per second, and as many HTTP ones")
    clikit.add_json(ap, "the figures")
    a = ap.parse_args(argv)
    with clikit.JsonOutput(a.json) as out:
        return _main_body(a, out)


def _main_body(a: argparse.Namespace, out: clikit.JsonOutput) -> int:
    with tempfile.TemporaryDirectory(prefix="tland-bench-abuse-") as tmp:
        r = run(a.seconds, a.clients, a.rate, Path(tmp))
    for k, v in r.items():
        print(f"{k:>16}  {v}")
    out.emit({"bench": "abuse", **r})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
