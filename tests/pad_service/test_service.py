"""PadService's decisions on a manual clock: fresh polls, staleness, the power cross-check,
faults and controls (the loops themselves run against padfw-sim in test_sim_e2e.py)."""

from __future__ import annotations

import dataclasses

import pytest

from pad_service.clock import ManualClock
from pad_service.config import load_config
from pad_service.modbus import ChannelReading, FirmwareLink, FirmwareStatus
from pad_service.service import POWER_MISMATCH_PERSIST_S, PadService
from protocol.messages import PadState
from sim.padbus import SimINA226, SimMLX90614, SimSMBus

BG_C = 15.0
AMB_C = 18.0
POLL_S = 0.1


def fw_status(face_c: float, *, total_w: float = 4.0, faults: tuple[str, ...] = (), ch_faults=None) -> FirmwareStatus:
    ch_faults = ch_faults or {}
    chans = tuple(ChannelReading(channel=n, face_temp_c=face_c, sink_temp_c=AMB_C + 2, target_temp_c=BG_C + 8,
                                 contrast_k=face_c - BG_C, duty_permille=300, current_a=0.3, power_w=total_w / 4,
                                 power_alloc_w=2.5, faults=tuple(ch_faults.get(n, ())) + faults, state="holding")
                  for n in range(4))
    return FirmwareStatus(fw_state="active", faults=faults + tuple(f for v in ch_faults.values() for f in v),
                          total_power_w=total_w, power_limit_active_w=10.0, supply_v=12.0, uptime_s=100, control_ticks=1000,
                          watchdog_left_s=3.0, heartbeat_count=5, channels=chans)


@pytest.fixture
def rig(tmp_path):
    clock = ManualClock()
    truth = {"supply_w": 4.0}
    bus = SimSMBus([SimINA226(lambda: (12.0, truth["supply_w"] / 12.0)), SimMLX90614(lambda: (BG_C, AMB_C))])
    from protocol.trust import make_fleet
    cfg = load_config(None, sim=True)  # defaults
    fleet = make_fleet(tmp_path / "fleet", pads=[cfg.pad_id])
    cfg = dataclasses.replace(cfg, store=dataclasses.replace(cfg.store, data_dir=tmp_path), key_file=fleet[cfg.pad_id],
                              trust_file=fleet["trust"])
    svc = PadService(cfg, link=FirmwareLink(port="/dev/null"), bus=bus, clock=clock)
    return clock, svc, truth


def poll(clock, svc, face_c, n=1, **kw):
    for _ in range(n):
        clock.advance(POLL_S)
        svc.read_sensors()
        svc.plan = svc.compute_plan()
        svc._on_fw_status(fw_status(face_c, **kw), None, first=False)
        svc._evaluate(fresh=True)
    return svc.latest_status()


def test_ready_after_the_hold_then_stale_after_one_second_without_polls(rig):
    clock, svc, _ = rig
    st = poll(clock, svc, BG_C + 8.0, n=5)
    assert st.state is PadState.WARMING
    st = poll(clock, svc, BG_C + 8.0, n=40)
    assert st.state is PadState.READY and st.background_temp_c == pytest.approx(BG_C, abs=0.05)
    clock.advance(0.95)
    svc._evaluate(fresh=False)
    assert svc.latest_status().state is PadState.READY
    clock.advance(0.1)
    svc._evaluate(fresh=False)
    st = svc.latest_status()
    assert st.state is PadState.STALE and not st.ready


def test_power_disagreement_must_persist_before_degraded(rig):
    clock, svc, truth = rig
    poll(clock, svc, BG_C + 8.0, n=40)
    truth["supply_w"] = 4.0 + svc.config.i2c.quiescent_w + 2.0
    n_short = int((POWER_MISMATCH_PERSIST_S - 0.5) / POLL_S)
    assert poll(clock, svc, BG_C + 8.0, n=n_short).state is PadState.READY  # a transient is tolerated
    st = poll(clock, svc, BG_C + 8.0, n=int(1.0 / POLL_S))
    assert st.state is PadState.DEGRADED and any("INA226" in r for r in st.reasons)


def test_named_faults_and_operator_off(rig):
    clock, svc, _ = rig
    poll(clock, svc, BG_C + 8.0, n=40)
    st = poll(clock, svc, BG_C + 8.0, ch_faults={2: ("peltier_open",)})
    assert st.state is PadState.FAULT and "peltier_open" in st.faults
    assert st.markers[2].faults == ["peltier_open"]
    svc.set_heating(False)
    st = poll(clock, svc, BG_C + 8.0, ch_faults={2: ("peltier_open",)})
    assert st.state is PadState.FAULT  # a latched fault outranks OFF
    assert not svc.compute_plan().heating_on
    st = poll(clock, svc, BG_C + 8.0)  # cleared in the firmware
    assert st.state is PadState.OFF and "heating switched off by the operator" in st.reasons
    svc.set_heating(True)
    assert svc.compute_plan().heating_on


def test_background_sensor_failure_is_degraded(rig):
    clock, svc, _ = rig
    poll(clock, svc, BG_C + 8.0, n=40)
    svc.mlx._bus._devices[0x5A].error_flag = True  # the IR thermometer flags its reading
    st = poll(clock, svc, BG_C + 8.0, n=int(3.0 / POLL_S))
    assert st.state is PadState.DEGRADED
    assert any("MLX90614" in r for r in st.reasons)
