"""End to end with padfw-sim on a real pseudo-terminal: cold start to READY, the firmware
disappearing and coming back, a corrupting serial line, latched faults, the power cross-check
and the phase-hint budget shift."""

from __future__ import annotations

import os
import signal
import threading
import time

import httpx
import pytest

from protocol import keys
from protocol.messages import PadState, PadStatus, PhaseHint, PlantState, SessionAction, SessionReply, VehiclePhase, parse
from sim.padrun import PadfwSupervisor
from sim.testing.pad import start_sim_pad
from tests.pad_service.conftest import TIME_SCALE, module_pad, signed_request, wait_for, zenoh_client
from sim.testing.ptyproxy import PtyProxy

WARM_TIMEOUT_S = 60.0
STALE_WITHIN_S = 1.0


def status(pad) -> PadStatus:
    return parse(PadStatus, httpx.get(pad.http_url + "/api/status", timeout=5).json())


class StatusWatch:
    """Every status the pad publishes over Zenoh, with the local receive time."""

    def __init__(self, pad):
        self.z = zenoh_client(pad.zenoh_endpoint)
        self.fleet = pad.fleet
        self.seen: list[tuple[float, PadStatus]] = []
        self.lock = threading.Lock()
        self.sub = self.z.declare_subscriber(keys.pad_status(pad.pad_id), self._on)

    def _on(self, sample) -> None:
        st = self.fleet.read(PadStatus, sample.payload.to_bytes())
        with self.lock:
            self.seen.append((time.monotonic(), st))

    def first(self, pred, after: float) -> tuple[float, PadStatus] | None:
        with self.lock:
            return next(((t, s) for t, s in self.seen if t >= after and pred(s)), None)

    def close(self) -> None:
        self.sub.undeclare()
        self.z.close()


pad = module_pad("pad-e2e")


def test_cold_start_reaches_ready(pad):
    watch = StatusWatch(pad)
    try:
        wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, "READY after a cold start", 0.2)
    finally:
        watch.close()
    seen = [s for _, s in watch.seen]
    etas = [s.time_to_ready_s for s in seen if s.state is PadState.WARMING and s.time_to_ready_s is not None]
    assert etas, "no ETA while warming"
    # real seconds: at time scale 50 the ~25 simulated seconds of warm-up take about half a second
    assert max(etas) < 10.0, etas
    over = [(s.total_power_w, s.budget_w) for s in seen if s.total_power_w > s.budget_w + 1e-3]
    assert not over, f"total power above the budget in force: {over[:3]}"
    st = status(pad)
    assert st.ready and not st.reasons and not st.faults
    assert st.background_temp_c is not None and st.supply_power_w is not None
    for m in st.markers:
        assert m.at_contrast and m.contrast_k >= st.markers[0].target_contrast_k - 1.0
    assert st.total_power_w <= st.budget_w + 1e-6 <= 10.0 + 1e-6
    link = httpx.get(pad.http_url + "/api/health", timeout=5).json()["link"]
    assert link["connected"] and link["poll_rate_hz"] >= 5.0, link


def test_plant_state_is_published_for_the_renderer(pad):
    z = zenoh_client(pad.zenoh_endpoint)
    got: list[PlantState] = []
    sub = z.declare_subscriber(keys.sim_pad_plant(pad.pad_id), lambda s: got.append(parse(PlantState, s.payload.to_bytes())))
    try:
        wait_for(lambda: len(got) >= 3, 5, "plant states")
    finally:
        sub.undeclare()
        z.close()
    assert set(got[-1].face_temp_c) == {0, 1, 2, 3}
    assert got[-1].sim_time_s > got[0].sim_time_s


def test_killing_padfw_sim_is_stale_within_a_second_and_its_restart_recovers(pad):
    wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, "READY before the kill", 0.2)
    watch = StatusWatch(pad)
    try:
        # the subscription is live once a status has come through it (on a loaded machine that takes a while)
        wait_for(lambda: watch.first(lambda s: True, 0.0), 10, "a status through the new subscription")
        pid = int((pad.data_dir / "padfw-sim.pid").read_text())
        t_kill = time.monotonic()
        os.kill(pid, signal.SIGKILL)
        wait_for(lambda: watch.first(lambda s: s.state is PadState.STALE, t_kill), 5, "a STALE status")
        t_stale, st = watch.first(lambda s: s.state is PadState.STALE, t_kill)
        # 0.3 s of slack for scheduling on a loaded test machine; `tland bench pad` prints the figure
        assert t_stale - t_kill <= STALE_WITHIN_S + 0.3, f"STALE only after {t_stale - t_kill:.2f} s"
        assert not st.ready and st.reasons
        # padfw-sim comes back (supervised) and the same service process recovers
        wait_for(lambda: int((pad.data_dir / "padfw-sim.pid").read_text()) != pid, 10, "a new padfw-sim")
        t_restart = time.monotonic()
        ready_before_restart = watch.first(lambda s: s.ready, t_stale)
        assert ready_before_restart is None or ready_before_restart[0] >= t_restart - 0.2, "READY without firmware"
        wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, "READY again after the restart", 0.2)
        assert pad.alive
    finally:
        watch.close()
    kinds = [e["kind"] for e in httpx.get(pad.http_url + "/api/events", params={"limit": 500}, timeout=5).json()]
    assert "link" in kinds


def test_injected_fault_is_named_and_latched_until_cleared(pad):
    wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, "READY", 0.2)
    r = httpx.post(pad.http_url + "/api/sim/inject-fault", json={"marker_id": 2, "faults": ["face_sensor_open"]}, timeout=5)
    assert r.status_code == 200, r.text
    wait_for(lambda: status(pad).state is PadState.FAULT, 5, "FAULT after a broken NTC")
    st = status(pad)
    assert "thermistor_open" in st.faults and not st.ready
    m2 = next(m for m in st.markers if m.marker_id == 2)
    assert "thermistor_open" in m2.faults
    httpx.post(pad.http_url + "/api/sim/inject-fault", json={"marker_id": 2, "faults": []}, timeout=5)
    time.sleep(1.0)
    assert status(pad).state is PadState.FAULT  # latched: repaired but not cleared
    auth = {"Authorization": f"Bearer {pad.operator_token}"}
    assert httpx.post(pad.http_url + "/api/control/clear-faults", json={}, headers=auth, timeout=5).json()["ok"]
    wait_for(lambda: status(pad).state is not PadState.FAULT, 5, "fault cleared")
    wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, "READY after clearing", 0.2)


def test_supply_power_disagreement_is_degraded(pad):
    wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, "READY", 0.2)
    assert httpx.post(pad.http_url + "/api/sim/world", json={"extra_load_w": 2.5}, timeout=5).json()["ok"]
    wait_for(lambda: status(pad).state is PadState.DEGRADED, 8, "DEGRADED on a power disagreement")
    assert any("INA226" in r for r in status(pad).reasons)
    httpx.post(pad.http_url + "/api/sim/world", json={"extra_load_w": 0.0}, timeout=5)
    wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, "READY again", 0.2)


def test_phase_hints_shift_the_budget(pad):
    z = zenoh_client(pad.zenoh_endpoint)
    try:
        replies = list(z.get(keys.pad_session(pad.pad_id), payload=signed_request(pad, "uav-b"), timeout=5))
        grant = pad.fleet.read(SessionReply, replies[0].ok.payload.to_bytes())
        assert grant.granted
        for height_m, band in ((9.0, "high"), (2.0, "mid"), (0.5, "low")):
            hint = PhaseHint(pad_id=pad.pad_id, session_id=grant.session_id, vehicle_id="uav-b",
                             phase=VehiclePhase.APPROACH, height_m=height_m, stamp_s=time.time())
            k = keys.pad_session_phase(pad.pad_id, grant.session_id)
            z.put(k, pad.vehicle("uav-b").signer.sign_message(hint, k))
            wait_for(lambda: httpx.get(pad.http_url + "/api/health", timeout=5).json()["plan"]["band"] == band, 5, f"{band} band")
        rel = signed_request(pad, "uav-b", SessionAction.RELEASE, grant.session_id)
        list(z.get(keys.pad_session(pad.pad_id), payload=rel, timeout=5))
    finally:
        z.close()


def test_corrupted_and_dropped_bytes_never_crash_the_service(tmp_path):
    fw = PadfwSupervisor(tmp_path / "fw", time_scale=TIME_SCALE, ambient_c=20.0)
    device = fw.start()
    proxy = PtyProxy(os.path.realpath(device), seed=7, corrupt_fraction=0.03)
    pad = start_sim_pad(tmp_path, pad_id="pad-noisy", time_scale=TIME_SCALE, extra_args=["--firmware-port", proxy.path])
    try:
        wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, "READY over the proxy", 0.2)
        for mode in ("corrupt", "drop"):
            proxy.mode = mode
            t0 = time.monotonic()
            seen_problem = False
            while time.monotonic() - t0 < 3.0:
                st = status(pad)
                health = httpx.get(pad.http_url + "/api/health", timeout=5).json()
                seen_problem |= st.state is PadState.STALE or health["link"]["problem"] is not None
                assert not (st.ready and st.state is PadState.STALE)
                time.sleep(0.1)
            assert pad.alive
            assert seen_problem, f"a {mode} line went unnoticed"
            proxy.mode = "pass"
            wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, f"READY after the {mode} period", 0.2)
        assert proxy.bytes_altered > 0
        assert httpx.get(pad.http_url + "/api/health", timeout=5).json()["link"]["errors"] > 0
    finally:
        pad.stop()
        proxy.close()
        fw.stop()


def _session(z, pad, vehicle, action=SessionAction.RESERVE, session_id=None) -> SessionReply:
    req = signed_request(pad, vehicle, action, session_id)
    replies = list(z.get(keys.pad_session(pad.pad_id), payload=req, timeout=5))
    return pad.fleet.read(SessionReply, replies[0].ok.payload.to_bytes())


def test_idle_off_heats_only_for_a_session(tmp_path):
    cfg = tmp_path / "pad.toml"
    cfg.write_text('[budget]\nidle = "off"\n')
    pad = start_sim_pad(tmp_path, pad_id="pad-idle", time_scale=TIME_SCALE, extra_args=["--config", str(cfg)])
    z = zenoh_client(pad.zenoh_endpoint)
    try:
        wait_for(lambda: status(pad).state is PadState.OFF, 10, "OFF without a session")
        st = status(pad)
        assert any("idle mode is off" in r for r in st.reasons) and st.total_power_w < 0.05
        grant = _session(z, pad, "uav-idle")
        assert grant.granted
        wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, "READY with a session", 0.2)
        assert _session(z, pad, "uav-idle", SessionAction.RELEASE, grant.session_id).granted
        wait_for(lambda: status(pad).state is PadState.OFF, 5, "OFF again after the release")
    finally:
        z.close()
        pad.stop()


def test_standby_refuses_sessions_until_it_ends(pad):
    auth = {"Authorization": f"Bearer {pad.operator_token}"}
    z = zenoh_client(pad.zenoh_endpoint)
    try:
        assert httpx.post(pad.http_url + "/api/control/standby", json={"on": True}, headers=auth, timeout=5).json()["ok"]
        wait_for(lambda: status(pad).state is PadState.OFF, 5, "OFF in standby")
        refused = _session(z, pad, "uav-s")
        assert not refused.granted and "standby" in refused.reason
        assert httpx.post(pad.http_url + "/api/control/standby", json={"on": False}, headers=auth, timeout=5).json()["ok"]
        grant = _session(z, pad, "uav-s")
        assert grant.granted
        _session(z, pad, "uav-s", SessionAction.RELEASE, grant.session_id)
    finally:
        z.close()
    wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, "READY after standby", 0.2)


def test_warm_ground_flips_the_markers_cold_and_still_gets_ready(tmp_path):
    pad = start_sim_pad(tmp_path, pad_id="pad-hot-day", time_scale=TIME_SCALE, ambient_c=35.0,
                        extra_args=["--background-c", "50"])
    try:
        wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, "READY on a hot day", 0.2)
        st = status(pad)
        info = httpx.get(pad.http_url + "/api/info", timeout=5).json()
        assert {m["polarity"] for m in info["markers"]} == {"cold"}
        assert all(m.polarity.value == "cold" and m.contrast_k <= -7.0 for m in st.markers)
        assert st.background_temp_c > 45
    finally:
        pad.stop()


def test_a_stalled_service_trips_the_firmware_watchdog_and_recovers(pad):
    wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, "READY", 0.2)
    pid = pad.proc.pid
    os.kill(pid, signal.SIGSTOP)  # no heartbeats for longer than the 3 s watchdog
    try:
        time.sleep(4.0)
    finally:
        os.kill(pid, signal.SIGCONT)
    wait_for(lambda: status(pad).state is PadState.READY, WARM_TIMEOUT_S, "READY after the watchdog", 0.2)
    events = httpx.get(pad.http_url + "/api/events", params={"limit": 500}, timeout=5).json()
    assert any("watchdog" in e["message"] and e["kind"] == "fault" for e in events)
    assert any("clearing it" in e["message"] for e in events)
