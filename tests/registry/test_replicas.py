"""Two registry processes on one PostgreSQL database behind one site router: they list the same
pads, store each status's history sample once, and when one is killed mid-load the vehicles'
divert queries are still answered (after the Zenoh timeout at most) and no history is lost."""

from __future__ import annotations

import threading
import time

import httpx
import psycopg

from onboard.pad.divert import DivertError, nearest_ready_pads
from protocol.messages import PadState
from protocol.trust import TrustStore
from sim.testing.registry import start_registry, start_router

from .conftest import HOME, wait_until

N_PADS = 40
PERIOD_S = 0.2
HISTORY_INTERVAL_S = 1.0
QUERY_TIMEOUT_S = 1.0
RADIUS_M = 50_000.0
N_FAULTED = 5


def _health(url: str) -> dict:
    return httpx.get(f"{url}/api/health", timeout=5.0).json()


def _answered(session, trust) -> bool:
    try:
        return bool(nearest_ready_pads(session, *HOME, RADIUS_M, limit=5, trust=trust, timeout_s=QUERY_TIMEOUT_S))
    except DivertError:
        return False


def test_two_replicas_share_the_database_and_one_can_die(tmp_path, pg_dsn, fleet, fleet_factory, client_factory):
    router = start_router(tmp_path)
    try:
        pads = fleet_factory(router.zenoh_endpoint, count=N_PADS, period_s=PERIOD_S, spread_m=10_000.0)
        args = ["--history-interval-s", str(HISTORY_INTERVAL_S), "--log-level", "warning"]
        a = start_registry(tmp_path, connect=[router.zenoh_endpoint], dsn=pg_dsn, name="registry-a", extra_args=args)
        b = start_registry(tmp_path, connect=[router.zenoh_endpoint], dsn=pg_dsn, name="registry-b", extra_args=args)
        try:
            for r in (a, b):
                wait_until(lambda r=r: _health(r.http_url)["ready"] >= 0.5 * N_PADS and _health(r.http_url)["online"] == N_PADS,
                           timeout_s=20.0, what=f"{r.log_path.stem} to find the pads")
            listed = [{p["pad_id"] for p in httpx.get(f"{r.http_url}/api/pads", timeout=5.0).json()["pads"]}
                      for r in (a, b)]
            assert listed[0] == listed[1] == set(pads.pad_ids)

            trust = TrustStore.load(fleet.trust)
            session = client_factory(router.zenoh_endpoint)
            # the vehicle's fresh session first learns the replicas' queryables from the router
            wait_until(lambda: _answered(session, trust), what="a first answer to the vehicle")
            t_steady_wall = time.time()
            outcomes: list[tuple[float, bool]] = []
            errors: list[str] = []
            stop = threading.Event()

            def vehicle() -> None:
                while not stop.is_set():
                    t = time.monotonic()
                    try:
                        ok = len(nearest_ready_pads(session, *HOME, RADIUS_M, limit=5, trust=trust,
                                                    timeout_s=QUERY_TIMEOUT_S)) > 0
                    except DivertError as exc:
                        ok = False
                        errors.append(f"{t - t0:.2f} s: {exc}")
                    outcomes.append((t, ok))
                    time.sleep(0.02)

            t0 = time.monotonic()
            th = threading.Thread(target=vehicle)
            th.start()
            try:
                time.sleep(2.0)
                a.kill()  # SIGKILL mid-load: its queued writes die with it (b.stop() below drains b's)
                t_kill, t_kill_wall = time.monotonic(), time.time()
                time.sleep(1.0)
                faulted = pads.pad_ids[:N_FAULTED]
                for pid in faulted:
                    pads.set_state(pid, PadState.FAULT)
                time.sleep(3.0)
            finally:
                stop.set()
                th.join()
        finally:
            a.stop()
            b.stop()
    finally:
        router.stop()

    # no answers lost once the Zenoh timeout of the queries in flight at the kill has passed
    after = [ok for t, ok in outcomes if t >= t_kill + QUERY_TIMEOUT_S]
    window = [ok for t, ok in outcomes if t_kill <= t < t_kill + QUERY_TIMEOUT_S]
    print(f"replica kill: {len(outcomes)} divert queries, {window.count(False)} of {len(window)} unanswered "
          f"within the timeout after the kill, {after.count(False)} of {len(after)} after it")
    assert len(after) >= 20 and all(after), f"{after.count(False)} of {len(after)} queries unanswered after the kill"
    assert all(ok for t, ok in outcomes if t < t_kill), errors

    with psycopg.connect(pg_dsn) as con:
        rows = con.execute("SELECT pad_id, stamp_s, state, epoch FROM history ORDER BY pad_id, stamp_s").fetchall()
        dup = con.execute("SELECT count(*) FROM (SELECT 1 FROM history GROUP BY pad_id, epoch, seq, online "
                          "HAVING count(*) > 1) d").fetchone()[0]
        last = dict(con.execute("SELECT pad_id, last_status_json::json->>'state' FROM pads").fetchall())
    assert dup == 0 and all(epoch is not None for *_, epoch in rows)
    by_pad: dict[str, list[tuple[float, str]]] = {}
    for pid, stamp, state, _ in rows:
        by_pad.setdefault(pid, []).append((stamp, state))
    assert set(by_pad) == set(pads.pad_ids)
    for pid, samples in by_pad.items():
        stamps = [s for s, _ in samples]
        # while both ran: one sample per interval slot of the pad's clock, written by whichever
        # replica came first, not one per replica (twice as many)
        steady = [s for s in stamps if t_steady_wall <= s < t_kill_wall]
        span_s = t_kill_wall - t_steady_wall
        assert len(steady) <= span_s / HISTORY_INTERVAL_S + 2, f"{pid}: {len(steady)} samples in {span_s:.1f} s"
        gaps = [y - x for x, y in zip(stamps, stamps[1:])]
        assert max(gaps) <= 2 * HISTORY_INTERVAL_S + PERIOD_S + 0.5, f"{pid}: a {max(gaps):.2f} s hole in its history"
        if pid in faulted:
            assert any(st == "FAULT" and s > t_kill_wall for s, st in samples), f"{pid}: FAULT after the kill not stored"
            assert last[pid] == "FAULT"
