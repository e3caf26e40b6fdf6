"""Three real pad services (``tland pad --sim``) and a real registry, all on loopback."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import httpx
import pytest

from protocol.messages import PadInfo, RegistryAnswer, RegistryPadHistory
from registry.geo import great_circle_m
from sim.testing.pad import start_sim_pad
from sim.testing.registry import start_registry

from .conftest import wait_until

pytestmark = pytest.mark.slow

SITES = {"pad-north": (48.2000, 11.6000), "pad-mid": (48.1000, 11.6200), "pad-south": (47.9000, 11.7000)}
ME = (48.1200, 11.6100)
OFFLINE_BOUND_S = 2.0
TIME_SCALE = 50.0


@pytest.fixture(scope="module")
def pads(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("pads")
    started = []
    try:
        for pad_id, site in SITES.items():
            started.append(start_sim_pad(tmp, pad_id=pad_id, site=site, time_scale=TIME_SCALE, name=f"{pad_id} test"))
        yield {p.pad_id: p for p in started}
    finally:
        for p in reversed(started):
            p.stop()


def _children(pid: int) -> list[int]:
    out: list[int] = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        try:
            out += [int(c) for c in (task / "children").read_text().split()]
        except OSError:
            pass
    return out


def _kill_pid(pid: int) -> None:
    try:
        os.kill(pid, signal.SIGKILL)
    except ProcessLookupError:
        pass


def _pads(http: httpx.Client, **params) -> dict:
    return {r.pad_id: r for r in RegistryAnswer.model_validate_json(http.get("/api/pads", params=params).content).pads}


def test_three_pad_services_registry_offline_and_restart(tmp_path, pads):
    db = tmp_path / "fleet.db"
    endpoints = [p.zenoh_endpoint for p in pads.values()]
    reg = start_registry(tmp_path, connect=endpoints, db_path=db, name="registry-1", fleet=pads["pad-mid"].fleet)
    try:
        http = httpx.Client(base_url=reg.http_url, timeout=5.0)
        wait_until(lambda: set(_pads(http)) == set(SITES) and all(r.online for r in _pads(http).values()),
                   timeout_s=15, what="three pads discovered")
        listed = _pads(http)
        for pad_id, pad in pads.items():
            info = PadInfo.model_validate_json(httpx.get(f"{pad.http_url}/api/info", timeout=5).content)
            assert listed[pad_id].info == info  # geometry and site as the pad itself serves them
            assert (info.site.lat_deg, info.site.lon_deg) == pytest.approx(SITES[pad_id])

        # Nearest-ready order once the simulated markers are warm.
        wait_until(lambda: set(_pads(http, ready="true")) == set(SITES), timeout_s=60, what="all pads READY")
        near = RegistryAnswer.model_validate_json(
            http.get("/api/pads/nearest", params={"near": f"{ME[0]},{ME[1]}"}).content).pads
        want = sorted(SITES, key=lambda p: great_circle_m(*ME, *SITES[p]))
        assert [r.pad_id for r in near] == want

        # Kill one pad: offline within 2 s; the others stay.
        victim = pads["pad-mid"]
        orphans = _children(victim.proc.pid)  # its padfw-sim outlives a SIGKILL of the service
        victim.kill()
        for pid in orphans:
            _kill_pid(pid)
        t0 = time.monotonic()
        wait_until(lambda: not _pads(http)["pad-mid"].online, timeout_s=OFFLINE_BOUND_S, what="killed pad offline")
        assert time.monotonic() - t0 < OFFLINE_BOUND_S
        assert _pads(http)["pad-north"].online and _pads(http)["pad-south"].online
        assert "pad-mid" not in _pads(http, ready="true")
        hist_before = RegistryPadHistory.model_validate_json(http.get("/api/pads/pad-mid").content).history
        assert hist_before[-1].online is False
        records_before = _pads(http)
        http.close()
    finally:
        assert reg.stop() == 0

    # Restart the registry on the same database: records and history are still there.
    reg = start_registry(tmp_path, connect=endpoints, db_path=db, name="registry-2", fleet=pads["pad-mid"].fleet)
    try:
        with httpx.Client(base_url=reg.http_url, timeout=5.0) as http:
            again = _pads(http)
            assert set(again) == set(SITES)
            for pad_id, rec in records_before.items():
                assert again[pad_id].info == rec.info and again[pad_id].first_seen_s == rec.first_seen_s
            assert not again["pad-mid"].online
            hist_after = RegistryPadHistory.model_validate_json(http.get("/api/pads/pad-mid").content).history
            assert hist_after[: len(hist_before)] == hist_before
            wait_until(lambda: _pads(http)["pad-north"].online and _pads(http)["pad-south"].online,
                       timeout_s=10, what="living pads back online after restart")
    finally:
        reg.stop()
