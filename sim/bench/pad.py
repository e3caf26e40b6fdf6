"""``tland bench pad``: the pad service's figures, measured on real processes over loopback.

1. Cold start to READY, in simulated seconds (padfw-sim's clock, read from the PlantState the
   sim pad publishes), at 20 C ambient, at 35 C ambient, and at 35 C air over 50 C sun-heated
   ground (where the budget policy flips the markers to COLD). READY includes the readiness
   hold time (``hold_s``, 3 s by default).
2. Zenoh latency from another process (this one) to a running ``tland pad --sim``: info query
   round trip and session grant (signed reserve; each is released again), p50 and p99.
3. Status publish-to-receive latency p50 (PadStatus.stamp_s is the pad's wall clock when it
   built the status; both processes share the machine's clock).
"""

from __future__ import annotations

import argparse
import json
import statistics
import tempfile
import threading
import time
import uuid
from pathlib import Path
from typing import Any

from protocol import clikit, keys
from protocol.messages import Intent, PadState, PadStatus, PlantState, SessionAction, parse
from protocol.trust import Role, TrustError, TrustStore, Verifier
from sim.testing.pad import start_sim_pad


def _status_reader(pad):
    """PadStatus from the pad's signed samples (verified against its fleet; others are None)."""
    v = Verifier(TrustStore.load(pad.fleet.trust), name="bench")

    def read(raw: bytes) -> PadStatus | None:
        try:
            return v.verify(raw, PadStatus, key_expr=keys.pad_status(pad.pad_id), role=Role.PAD, id=pad.pad_id).message
        except TrustError:
            return None
    return read


def trust_cost(n: int = 2000) -> dict[str, Any]:
    """Signing and verifying one PadStatus (µs): the cost every status publication now carries."""
    from protocol.trust import Certificate, DeviceKey, Signer
    root, k = DeviceKey.generate(Role.ROOT, "bench"), DeviceKey.generate(Role.PAD, "pad-bench")
    signer = Signer(k, Certificate.issue(root, "bench", k.identity))
    v = Verifier(TrustStore("bench", root.public_key), name="bench")
    st = PadStatus(pad_id="pad-bench", seq=1, stamp_s=time.time(), state=PadState.READY, ready=True)
    key = keys.pad_status("pad-bench")
    sign_us, verify_us = [], []
    for _ in range(n):
        t = time.perf_counter()
        raw = signer.sign_message(st, key)
        sign_us.append((time.perf_counter() - t) * 1e6)
        t = time.perf_counter()
        v.verify(raw, PadStatus, key_expr=key, role=Role.PAD, id="pad-bench")
        verify_us.append((time.perf_counter() - t) * 1e6)
    return {"sign_us_p50": round(statistics.median(sign_us), 1), "verify_us_p50": round(statistics.median(verify_us), 1),
            "signed_bytes": len(raw), "plain_bytes": len(st.to_bytes())}

WARM_TIMEOUT_S = 120.0


def _client(endpoint: str):
    import zenoh
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"client"')
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(cfg)


def _pct(values: list[float], q: float) -> float:
    s = sorted(values)
    return s[min(len(s) - 1, max(0, int(round(q / 100 * (len(s) - 1)))))]


def cold_start(tmp: Path, *, ambient_c: float, background_c: float | None, time_scale: float) -> dict[str, Any]:
    extra = ["--background-c", f"{background_c:g}"] if background_c is not None else []
    pad = start_sim_pad(tmp, pad_id=f"bench-{uuid.uuid4().hex[:6]}", time_scale=time_scale, ambient_c=ambient_c, extra_args=extra)
    z = _client(pad.zenoh_endpoint)
    lock = threading.Lock()
    plant: dict[str, float] = {}
    result: dict[str, Any] = {}
    first_status: dict[str, float] = {}
    etas: list[tuple[float, float]] = []  # (sim time, estimated seconds to READY) while warming

    def on_plant(sample):
        p = parse(PlantState, sample.payload.to_bytes())  # simulation-only topic, unsigned
        with lock:
            plant["t"] = p.sim_time_s

    read = _status_reader(pad)

    def on_status(sample):
        st = read(sample.payload.to_bytes())
        if st is None:
            return
        with lock:
            if "t" in plant and st.state is not PadState.STALE and "t" not in first_status:
                first_status["t"] = plant["t"]  # the service's first good poll: heating starts here
            if st.ready and "ready_sim_s" not in result and "t" in plant:
                result["ready_sim_s"] = plant["t"]
                result["polarity"] = st.markers[0].polarity.value
                result["total_power_w"] = st.total_power_w
                result["contrast_k"] = [round(m.contrast_k, 2) for m in st.markers if m.contrast_k is not None]
            if st.time_to_ready_s is not None and "t" in plant and "ready_sim_s" not in result:
                etas.append((plant["t"], st.time_to_ready_s * time_scale))  # status ETA is in real seconds
            result["max_total_power_w"] = max(result.get("max_total_power_w", 0.0), st.total_power_w)

    subs = [z.declare_subscriber(keys.sim_pad_plant(pad.pad_id), on_plant),
            z.declare_subscriber(keys.pad_status(pad.pad_id), on_status)]
    t0 = time.monotonic()
    try:
        while time.monotonic() - t0 < WARM_TIMEOUT_S:
            with lock:
                if "ready_sim_s" in result:
                    break
            time.sleep(0.05)
    finally:
        for s in subs:
            s.undeclare()
        z.close()
        pad.stop()
    result.update(ambient_c=ambient_c, background_c=ambient_c if background_c is None else background_c,
                  wall_s=round(time.monotonic() - t0, 2), time_scale=time_scale)
    if "ready_sim_s" not in result:
        result["ready_sim_s"] = None
    if result["ready_sim_s"] is not None and etas:
        errs = [eta - (result["ready_sim_s"] - t) for t, eta in etas]
        result["eta_error_median_s"] = round(statistics.median(errs), 2)
        half = [e for (t, _), e in zip(etas, errs) if t >= (first_status.get("t", 0.0) + result["ready_sim_s"]) / 2]
        result["eta_error_halfway_s"] = round(half[0], 2) if half else None
    result["first_poll_sim_s"] = first_status.get("t")
    result["ready_from_first_poll_s"] = (None if result["ready_sim_s"] is None or "t" not in first_status
                                         else round(result["ready_sim_s"] - first_status["t"], 2))
    return result


def kill_and_recover(pad, z) -> tuple[float | None, float | None]:
    """SIGKILL padfw-sim: seconds until a STALE status arrives, and from the supervised restart
    until READY again (real seconds)."""
    import os
    import signal
    seen: list[tuple[float, PadStatus]] = []
    read = _status_reader(pad)

    def on_status(s):
        st = read(s.payload.to_bytes())
        if st is not None:
            seen.append((time.monotonic(), st))
    sub = z.declare_subscriber(keys.pad_status(pad.pad_id), on_status)
    try:
        t0 = time.monotonic()
        while time.monotonic() - t0 < 30 and not (seen and seen[-1][1].ready):
            time.sleep(0.05)
        pid_path = pad.data_dir / "padfw-sim.pid"
        pid = int(pid_path.read_text())
        t_kill = time.monotonic()
        os.kill(pid, signal.SIGKILL)
        stale = restart = ready = None
        while time.monotonic() - t_kill < 30 and ready is None:
            if stale is None:
                stale = next((t for t, s in list(seen) if t >= t_kill and s.state is PadState.STALE), None)
            if restart is None:
                try:
                    if int(pid_path.read_text()) != pid:
                        restart = time.monotonic()
                except (OSError, ValueError):
                    pass
            if restart is not None:
                ready = next((t for t, s in list(seen) if t >= restart and s.ready), None)
            time.sleep(0.02)
    finally:
        sub.undeclare()
    return (None if stale is None else round(stale - t_kill, 3),
            None if ready is None or restart is None else round(ready - restart, 3))


def latencies(tmp: Path, *, n: int, time_scale: float) -> dict[str, Any]:
    pad = start_sim_pad(tmp, pad_id="bench-lat", time_scale=time_scale)
    z = _client(pad.zenoh_endpoint)
    try:
        for _ in range(10):  # warm the route
            list(z.get(keys.pad_info(pad.pad_id), timeout=5))
        info_ms = []
        for _ in range(n):
            t = time.perf_counter()
            replies = list(z.get(keys.pad_info(pad.pad_id), timeout=5))
            info_ms.append((time.perf_counter() - t) * 1e3)
            assert replies and replies[0].ok is not None
        from onboard.pad.client import PadClient
        grant_ms = []
        for i in range(n):
            # the whole handshake a vehicle makes: signed request, signed reply verified
            c = PadClient(z, pad_id=pad.pad_id, vehicle_id=f"bench-uav-{i % 8}", credentials=pad.vehicle(f"bench-uav-{i % 8}"))
            t = time.perf_counter()
            c.reserve(Intent.LANDING)
            grant_ms.append((time.perf_counter() - t) * 1e3)
            c._request(SessionAction.RELEASE, Intent.LANDING, c.grant.session_id)
        pub_ms: list[float] = []
        read = _status_reader(pad)

        def on_status(sample):
            st = read(sample.payload.to_bytes())
            if st is not None:
                pub_ms.append((time.time() - st.stamp_s) * 1e3)

        sub = z.declare_subscriber(keys.pad_status(pad.pad_id), on_status)
        time.sleep(max(3.0, n / 50))
        sub.undeclare()
        import httpx
        link = httpx.get(pad.http_url + "/api/health", timeout=5).json()["link"]
        stale_s, recover_s = kill_and_recover(pad, z)
    finally:
        z.close()
        pad.stop()
    return {
        "info_query_ms": {"n": len(info_ms), "p50": round(statistics.median(info_ms), 3), "p99": round(_pct(info_ms, 99), 3)},
        "session_grant_ms": {"n": len(grant_ms), "p50": round(statistics.median(grant_ms), 3), "p99": round(_pct(grant_ms, 99), 3)},
        "modbus_poll_rate_hz": link["poll_rate_hz"],
        "kill_to_stale_s": stale_s,
        "restart_to_ready_s": recover_s,
        "status_publish_ms": {"n": len(pub_ms), "p50": round(statistics.median(pub_ms), 3) if pub_ms else None,
                              "p99": round(_pct(pub_ms, 99), 3) if pub_ms else None},
    }


def main(argv: list[str]) -> int:
    p = clikit.parser("tland bench pad", __doc__)
    p.add_argument("--time-scale", type=clikit.float_in(0.1, 1000), default=10.0, metavar="N",
                   help="padfw-sim time scale for the warm-ups, 0.1..1000 (default 10: at 10 polls/s the READY time "
                        "resolves to ~1 simulated s)")
    p.add_argument("-n", type=clikit.positive_int, default=200, metavar="N", help="queries per latency figure")
    clikit.add_json(p, "the figures")
    p.add_argument("--no-cold-start", action="store_true", help="skip the three warm-ups (latencies and trust cost only)")
    args = p.parse_args(argv)
    with clikit.JsonOutput(args.json) as out:
        return _main_body(args, out)


def _main_body(args: argparse.Namespace, json_out: clikit.JsonOutput) -> int:
    out: dict[str, Any] = {"cold_start": [], "trust": trust_cost()}
    with tempfile.TemporaryDirectory(prefix="tland-bench-pad-") as d:
        tmp = Path(d)
        for amb, bg in (() if args.no_cold_start else ((20.0, None), (35.0, None), (35.0, 50.0))):
            out["cold_start"].append(cold_start(tmp / f"cold-{amb:g}-{bg}", ambient_c=amb, background_c=bg, time_scale=args.time_scale))
        out.update(latencies(tmp / "lat", n=args.n, time_scale=args.time_scale))
    print("tland bench pad")
    print("  cold start to READY in simulated seconds (includes the 3 s hold; padfw-sim time scale "
          f"{args.time_scale:g}):")
    print("  'READY s' counts from the service's first good poll (when heating starts), 'since boot' from padfw-sim's start")
    print("  'ETA err' = estimated minus actual time to READY: median over the warm-up / at half way")
    print(f"  {'ambient C':>9} {'ground C':>8} {'polarity':>8} {'READY s':>8} {'since boot':>10} {'ETA err s':>12} {'max W':>6}")
    for r in out["cold_start"]:
        ready = "never" if r["ready_from_first_poll_s"] is None else f"{r['ready_from_first_poll_s']:.1f}"
        boot = "never" if r["ready_sim_s"] is None else f"{r['ready_sim_s']:.1f}"
        med, half = r.get("eta_error_median_s"), r.get("eta_error_halfway_s")
        eta = "-" if med is None else f"{med:+.1f} / {'-' if half is None else f'{half:+.1f}'}"
        print(f"  {r['ambient_c']:>9.1f} {r['background_c']:>8.1f} {r.get('polarity', '-'):>8} {ready:>8} {boot:>10} "
              f"{eta:>12} {r.get('max_total_power_w', 0):>6.2f}")
    for name, label in (("info_query_ms", "Zenoh info query"), ("session_grant_ms", "handshake (signed grant)"),
                        ("status_publish_ms", "status publish -> receive")):
        f = out[name]
        print(f"  {label:<28} p50 {f['p50']} ms   p99 {f['p99']} ms   (n={f['n']})")
    t = out["trust"]
    print(f"  {'sign / verify a PadStatus':<28} p50 {t['sign_us_p50']} / {t['verify_us_p50']} us   "
          f"({t['plain_bytes']} -> {t['signed_bytes']} bytes signed, certificate included)")
    print(f"  {'Modbus status poll rate':<28} {out['modbus_poll_rate_hz']} Hz (target >= 5 Hz)")
    print(f"  {'padfw-sim killed -> STALE':<28} {out['kill_to_stale_s']} s (target <= 1 s)")
    print(f"  {'padfw-sim restart -> READY':<28} {out['restart_to_ready_s']} s real (time scale {args.time_scale:g})")
    json_out.emit(out)
    return 0
