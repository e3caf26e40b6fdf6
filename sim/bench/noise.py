"""``tland bench noise``: the pad service on a serial line that corrupts bytes.

A real ``tland pad --sim`` attaches (``--firmware-port``) to a padfw-sim through a pty proxy
(:class:`sim.testing.ptyproxy.PtyProxy`) that flips one bit in each byte with probability
``p``, both directions. After READY on a clean line, the line turns noisy for ``--seconds``
and ``/api/status`` is sampled every 100 ms:

    fresh    fraction of samples whose state is not STALE (a status read within the stale bound)
    stale_s  seconds of the noisy period spent STALE (samples x 0.1 s)
    wrong    samples showing a value the firmware cannot have sent: a face temperature outside
             -40..125 C, a jump of more than 20 K between consecutive fresh samples, total power
             above 10.5 W, an unknown firmware state; plus "firmware restarted" events (a
             corrupted uptime) - all of these would mean a corrupted frame was accepted
    reconnects, crc_errors, timeouts, retries, missed_polls   from ``/api/health``

    tland bench noise [--fractions 0.001,0.005,0.01,0.05] [--seconds 15] [--json]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path
from typing import Any

import httpx

from protocol import clikit
from sim.padfw import PadfwSim
from sim.testing.pad import start_sim_pad
from sim.testing.ptyproxy import PtyProxy

TIME_SCALE = 50.0
SAMPLE_PERIOD_S = 0.1
FACE_RANGE_C = (-40.0, 125.0)
MAX_JUMP_K = 20.0
MAX_POWER_W = 10.5


def _wait(pred, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < deadline:
        try:
            last = pred()
            if last:
                return
        except httpx.HTTPError as exc:
            last = exc
        time.sleep(0.1)
    raise RuntimeError(f"waited {timeout_s:g} s for {what}; last {last!r}")


def run_one(fraction: float, seconds: float, work: Path, seed: int = 1) -> dict[str, Any]:
    with PadfwSim(time_scale=TIME_SCALE) as fw:
        proxy = PtyProxy(os.path.realpath(fw.port), seed=seed, corrupt_fraction=fraction)
        pad = start_sim_pad(work, pad_id=f"pad-noise-{int(fraction * 10000)}", time_scale=TIME_SCALE,
                            extra_args=["--firmware-port", proxy.path])
        try:
            client = httpx.Client(base_url=pad.http_url, timeout=5)
            _wait(lambda: client.get("/api/status").json()["state"] == "READY", 60, "READY on a clean line")
            h0 = client.get("/api/health").json()["link"]
            proxy.mode = "corrupt"
            samples, wrong, prev_face = [], 0, {}
            t_end = time.monotonic() + seconds
            while time.monotonic() < t_end:
                t0 = time.monotonic()
                st = client.get("/api/status").json()
                samples.append(st["state"])
                if st["state"] != "STALE":
                    bad = st["total_power_w"] > MAX_POWER_W
                    for m in st["markers"]:
                        f = m["face_temp_c"]
                        if f is None:
                            continue
                        bad |= not FACE_RANGE_C[0] <= f <= FACE_RANGE_C[1]
                        p = prev_face.get(m["marker_id"])
                        bad |= p is not None and abs(f - p) > MAX_JUMP_K
                        prev_face[m["marker_id"]] = f
                    bad |= any("unknown(" in r for r in st["reasons"])
                    wrong += bool(bad)
                time.sleep(max(0.0, SAMPLE_PERIOD_S - (time.monotonic() - t0)))
            proxy.mode = "pass"
            h1 = client.get("/api/health").json()["link"]
            restarts = [e for e in client.get("/api/events", params={"kind": "firmware"}).json()
                        if "restarted" in e["message"]]
            client.close()
        finally:
            pad.stop()
            proxy.close()
    c0, c1 = h0, h1
    fresh = sum(s != "STALE" for s in samples) / max(1, len(samples))
    return {"corrupt_fraction": fraction, "samples": len(samples), "fresh": round(fresh, 3),
            "stale_s": round(sum(s == "STALE" for s in samples) * SAMPLE_PERIOD_S, 1),
            "wrong": wrong + len(restarts), "bytes_altered": proxy.bytes_altered,
            "reconnects": h1["reconnects"] - h0["reconnects"],
            **{k: c1.get(k, 0) - c0.get(k, 0) for k in ("crc_errors", "timeouts", "retries")},
            "missed_polls": h1.get("missed_polls", 0) - h0.get("missed_polls", 0)}


def _fractions(text: str) -> tuple[float, ...]:
    return tuple(clikit.fraction(x) for x in text.split(","))


def main(argv: list[str] | None = None) -> int:
    ap = clikit.parser("tland bench noise", __doc__.split("\n\n")[0], epilog=__doc__)
    ap.add_argument("--fractions", type=_fractions, default="0.001,0.005,0.01,0.05", metavar="F,F,...",
                    help="byte corruption probabilities (0..1), comma-separated")
    ap.add_argument("--seconds", type=clikit.positive_float, default=15.0, metavar="S",
                    help="noisy period per fraction, seconds")
    clikit.add_json(ap, "the rows")
    a = ap.parse_args(argv)
    with clikit.JsonOutput(a.json) as out:
        return _main_body(a, out)


def _main_body(a: argparse.Namespace, out: clikit.JsonOutput) -> int:
    rows = []
    with tempfile.TemporaryDirectory(prefix="tland-bench-noise-") as tmp:
        for i, frac in enumerate(a.fractions):
            rows.append(run_one(frac, a.seconds, Path(tmp) / str(i), seed=i + 1))
    cols = ("corrupt_fraction", "fresh", "stale_s", "wrong", "reconnects", "crc_errors", "timeouts", "retries",
            "missed_polls", "samples")
    print("  ".join(f"{c:>16}" for c in cols))
    for r in rows:
        print("  ".join(f"{r[c]:>16}" for c in cols))
    out.emit({"bench": "noise", "seconds": a.seconds, "rows": rows})
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
