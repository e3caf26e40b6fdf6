"""The sim plumbing: padfw-sim left behind by a killed service is found and stopped; nothing
else is ever touched; the simulated bus reflects the plant."""

from __future__ import annotations

import subprocess
import time

from pad_service.i2c import INA226, MLX90614
from pad_service.modbus import SimPlant
from sim.padfw import PadfwSim
from sim.padrun import SIM_QUIESCENT_W, kill_stale_padfw, make_sim_bus


def test_a_left_behind_padfw_sim_is_killed(tmp_path):
    sim = PadfwSim(time_scale=5.0).start()
    try:
        (tmp_path / "padfw-sim.pid").write_text(f"{sim.pid}\n")
        assert kill_stale_padfw(tmp_path / "padfw-sim.pid") == sim.pid
        deadline = time.monotonic() + 3
        while sim.running and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not sim.running
    finally:
        if sim.running:
            sim.kill()


def test_other_processes_are_never_touched(tmp_path):
    other = subprocess.Popen(["sleep", "30"])
    try:
        (tmp_path / "padfw-sim.pid").write_text(f"{other.pid}\n")
        assert kill_stale_padfw(tmp_path / "padfw-sim.pid") is None
        assert other.poll() is None
    finally:
        other.kill()
        other.wait()
    assert kill_stale_padfw(tmp_path / "missing.pid") is None


def test_sim_bus_measures_the_plant():
    plant = SimPlant(sim_time_s=1.0, ambient_c=21.0, background_c=17.5, time_scale=1.0,
                     face_temp_c={0: 25.0}, sink_temp_c={0: 22.0}, current_a={0: 0.5}, power_w={0: 3.0, 1: 1.5})
    bus, _, _ = make_sim_bus(lambda: plant, lambda: 12.0, seed=3)
    ina = INA226(bus)
    ina.configure()
    assert abs(ina.read().power_w - (4.5 + SIM_QUIESCENT_W)) < 0.1
    ir = MLX90614(bus).read()
    assert abs(ir.object_temp_c - 17.5) < 0.2 and abs(ir.ambient_temp_c - 21.0) < 0.2
