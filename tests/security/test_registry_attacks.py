"""Attacks on the fleet registry (issue 14), from an attacker's own Zenoh session against a real
``tland registry`` process and honest simulated pads (``tland registry simpads``)."""

from __future__ import annotations

import os
import subprocess
import threading
import time

import httpx
import pytest

from onboard.pad.divert import nearest_ready_pads
from protocol import keys
from protocol.messages import PadState, PadStatus, default_pad_info
from protocol.trust import TrustStore
from registry.simpad import SimPadFleet, fleet_infos
from registry.zenoh_config import ZenohSettings
from sim.testing.fleet import Fleet, fleet_at
from sim.testing.registry import TLAND, free_endpoint, start_registry

from .conftest import attacker, record, wait_for

HOME = (48.0803, 11.6380)
N = 20
FLOOD = 10_000


def _cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


@pytest.fixture
def world(tmp_path):
    """Two honest pads (their own keys) in a simpads process, a registry connected to them."""
    fleet = fleet_at(tmp_path / "fleet")
    ep = free_endpoint()
    log = open(tmp_path / "simpads.log", "wb")
    sim = subprocess.Popen([TLAND, "registry", "simpads", "--count", "2", "--prefix", "real", "--ready-fraction", "1",
                            "--site", f"{HOME[0]},{HOME[1]}", "--spread-m", "50", "--period-s", "0.5",
                            "--zenoh-listen", ep, "--fleet", str(fleet.dir)], stdout=subprocess.PIPE, stderr=log, text=True)
    try:
        assert sim.stdout.readline().startswith("tland-simpads ready")
        reg = start_registry(tmp_path, connect=[ep], fleet=fleet)
        try:
            http = httpx.Client(base_url=reg.http_url, timeout=5.0)
            wait_for(lambda: http.get("/api/health").json()["ready"] == 2, 15, "the honest pads ready")
            yield fleet, ep, reg, http, tmp_path
        finally:
            reg.stop()
    finally:
        sim.terminate()
        sim.wait(10)
        log.close()


def _listed(http) -> dict[str, dict]:
    return {p["pad_id"]: p for p in http.get("/api/pads").json()["pads"]}


def test_a_fake_pad_is_never_admitted(world, tmp_path):
    fleet, ep, reg, http, _ = world
    foreign = Fleet(tmp_path / "foreign", "foreign")
    z = attacker(ep, reg.zenoh_endpoint)
    ents = []
    fakes = {"fake-unsigned": None, "fake-foreign": foreign.signer("fake-foreign"),
             "real-000": foreign.signer("real-000"),             # a second "real-000", signed by another fleet
             "fake-vehicle": fleet.signer("uav-evil", "vehicle")}  # a fleet member, but not a pad
    try:
        for pid, signer in fakes.items():
            info = default_pad_info(pad_id=pid, lat_deg=HOME[0] + 3e-5, lon_deg=HOME[1]).model_copy(
                update={"dashboard_url": "http://attacker.example/"})

            def on_info(q, info=info, signer=signer, pid=pid):
                k = keys.pad_info(pid)
                q.reply(k, info.to_bytes() if signer is None else signer.sign_message(info, k))
            ents += [z.liveliness().declare_token(keys.pad_alive(pid)), z.declare_queryable(keys.pad_info(pid), on_info)]
        for _ in range(10):
            for pid, signer in fakes.items():
                st = PadStatus(pad_id=pid, seq=1, stamp_s=time.time(), state=PadState.READY, ready=True)
                k = keys.pad_status(pid)
                z.put(k, st.to_bytes() if signer is None else signer.sign_message(st, k))
            time.sleep(0.2)
        time.sleep(1.5)
        listed = _listed(http)
        admitted = sum(1 for p in fakes if p.startswith("fake") and p in listed)
        admitted += int("attacker" in str(listed.get("real-000", {}).get("info", {}).get("dashboard_url")))
        trust = TrustStore.load(fleet.trust)
        got = nearest_ready_pads(z, HOME[0], HOME[1], 5000.0, limit=10, trust=trust)
        admitted += sum(1 for r in got if r.pad_id.startswith("fake") or "attacker" in str(r.info.dashboard_url))
        record("fake pad announced to the registry", len(fakes), admitted)
        assert admitted == 0 and sorted(r.pad_id for r in got) == ["real-000", "real-001"]
        assert sum(http.get("/api/health").json()["refused"].values()) > 0
    finally:
        for e in ents:
            e.undeclare()
        z.close()


def test_spoofed_fault_does_not_hide_a_real_pad_also_after_a_registry_restart(world, tmp_path):
    fleet, ep, reg, http, _ = world
    foreign = Fleet(tmp_path / "foreign", "foreign")
    z = attacker(ep, reg.zenoh_endpoint)
    k = keys.pad_status("real-000")
    attempts = 0
    try:
        for i in range(N):
            for signer in (None, foreign.signer("real-000"), fleet.signer("real-001")):
                st = PadStatus(pad_id="real-000", seq=10**12 + i, stamp_s=time.time(), state=PadState.FAULT, ready=False,
                               faults=["spoofed"])
                z.put(k, st.to_bytes() if signer is None else signer.sign_message(st, k))
                attempts += 1
        time.sleep(1.0)
        hidden = int(_listed(http)["real-000"]["last_status"]["state"] != "READY")
    finally:
        z.close()
    db, name = reg.db_path, "registry"
    reg.stop()
    reg2 = start_registry(tmp_path, connect=[ep], db_path=db, name=name, fleet=fleet)
    try:
        http2 = httpx.Client(base_url=reg2.http_url, timeout=5.0)
        wait_for(lambda: http2.get("/api/health").json()["ready"] == 2, 15, "both pads ready after the restart")
        hist = http2.get("/api/pads/real-000", params={"limit": 1000}).json()["history"]
        hidden += int(any(s["state"] == "FAULT" for s in hist))
    finally:
        reg2.stop()
    record("spoofed FAULT for a real pad (+ registry restart)", attempts, hidden)
    assert hidden == 0


def test_token_flood_with_a_silent_queryable_does_not_stop_discovery(world):
    fleet, ep, reg, http, tmp = world
    z = attacker(reg.zenoh_endpoint)
    held: list[object] = []
    lock = threading.Lock()

    def silent(q):  # never answers: keep the query so no final reply is sent before the timeout
        with lock:
            held.append(q)
            if len(held) > 1000:
                held.pop(0)
    ents = [z.declare_queryable("tland/pad/**", silent)]
    try:
        t0 = time.monotonic()
        ents += [z.liveliness().declare_token(keys.pad_alive(f"bogus-{i:05d}")) for i in range(FLOOD)]
        wait_for(lambda: http.get("/api/health").json()["unknown_ids"] >= FLOOD, 30, "the flood seen")
        flood_s = time.monotonic() - t0
        cpu0, c0 = _cpu_s(reg.pid), time.monotonic()
        time.sleep(3.0)
        cpu_flood = (_cpu_s(reg.pid) - cpu0) / (time.monotonic() - c0)
        # an honest pad comes up during the flood
        honest = SimPadFleet(fleet_infos(1, center=HOME, spread_m=50, prefix="late"), period_s=0.5,
                             settings=ZenohSettings(connect=(reg.zenoh_endpoint,)), signer_for=fleet.signer)
        t1 = time.monotonic()
        honest.start()
        try:
            wait_for(lambda: "late-000" in _listed(http), 10, "the honest pad listed", period_s=0.02)
            discovery_s = time.monotonic() - t1
        finally:
            honest.close()
        for e in ents[1:]:
            e.undeclare()
        wait_for(lambda: http.get("/api/health").json()["unknown_ids"] == 0, 30, "the bogus ids forgotten")
        time.sleep(1.0)
        cpu0, c0 = _cpu_s(reg.pid), time.monotonic()
        time.sleep(3.0)
        cpu_after = (_cpu_s(reg.pid) - cpu0) / (time.monotonic() - c0)
    finally:
        for e in ents[:1]:
            e.undeclare()
        z.close()
    (tmp / "flood.txt").write_text(f"flood_s={flood_s:.2f} discovery_s={discovery_s:.3f} cpu_flood={cpu_flood:.3f} "
                                   f"cpu_after={cpu_after:.3f}\n")
    print(f"\ntoken flood: {FLOOD} tokens in {flood_s:.1f} s; honest pad discovered in {discovery_s * 1e3:.0f} ms; "
          f"registry CPU {cpu_flood * 100:.1f} % during, {cpu_after * 100:.1f} % after")
    record("token flood + silent queryable: honest pad lost", 1, int(discovery_s >= 2.0))
    assert discovery_s < 2.0 and cpu_after < 0.10
