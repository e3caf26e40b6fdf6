"""Vehicle + sensors + lockstep closed loop, and the experiment entry points."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from onboard.guidance import GuidancePhase
from sim.closedloop import ClosedLoop, SimConfig, VisionKind
from sim.vehicle import (
    Imu,
    ImuConfig,
    Multicopter,
    MulticopterParams,
    RadarAltimeter,
    RadarConfig,
    VehicleConfigError,
    WindConfig,
)

DT_S = 0.01
GEOMETRIC = SimConfig(vision=VisionKind.GEOMETRIC)


def test_vehicle_stands_on_its_gear_until_a_climb_is_commanded() -> None:
    v = Multicopter(MulticopterParams(), seed=0)
    for _ in range(100):
        t = v.step(DT_S, (0.0, 0.0, 0.0))
    assert t.on_ground and t.position_m[2] == pytest.approx(-v.params.gear_height_m)
    assert np.allclose(t.specific_force_b_mps2, [0.0, 0.0, -9.80665], atol=1e-6)
    for _ in range(300):
        t = v.step(DT_S, (0.0, 0.0, -1.0))
    assert not t.on_ground and t.height_m > 1.5
    assert abs(t.velocity_mps[2] + 1.0) < 0.1


def test_wind_pushes_the_vehicle_downwind_and_it_leans_into_the_wind() -> None:
    v = Multicopter(MulticopterParams(wind=WindConfig(mean_north_mps=4.0)), seed=0, position_m=(0.0, 0.0, -10.0))
    for _ in range(300):
        t = v.step(DT_S, (0.0, 0.0, 0.0))
    assert t.position_m[0] > 0.02  # drifted north before the velocity loop caught up
    # the wind blows towards north: the thrust must lean south, i.e. nose up (FRD pitch > 0)
    assert t.pitch_rad > math.radians(2.0)
    assert abs(t.velocity_mps[0]) < 0.2


def test_an_acceleration_setpoint_axis_is_flown_on_it_and_the_others_on_their_velocity() -> None:
    v = Multicopter(MulticopterParams(), seed=0, position_m=(0.0, 0.0, -5.0))
    for _ in range(100):
        v.step(DT_S, (0.0, 0.0, 0.0))
    for _ in range(int(2.0 / DT_S)):  # 2 s at 0.5 m/s^2 north, the east and down axes on velocity 0
        t = v.step(DT_S, (0.0, 0.0, 0.0), accel_sp_local_ned_mps2=np.array([0.5, math.nan, math.nan]))
    assert 0.6 < t.velocity_mps[0] < 1.0  # 1 m/s, less the thrust's lag and the drag
    assert abs(t.velocity_mps[1]) < 0.02 and abs(t.velocity_mps[2]) < 0.05


def test_touchdown_is_recorded_once_with_position_and_speed() -> None:
    v = Multicopter(MulticopterParams(), seed=0, position_m=(0.3, -0.2, -2.0))
    for _ in range(800):
        v.step(DT_S, (0.0, 0.0, 0.5))
    assert v.touchdown_position_m is not None
    assert v.touchdown_position_m[:2] == pytest.approx([0.3, -0.2], abs=0.05)
    assert 0.3 < (v.touchdown_speed_mps or 0.0) < 0.7


def test_sensor_rates_follow_their_configs() -> None:
    rng = np.random.default_rng(0)
    v = Multicopter(MulticopterParams(), seed=0, position_m=(0.0, 0.0, -3.0))
    imu, radar = Imu(ImuConfig(rate_hz=100.0), rng), RadarAltimeter(RadarConfig(rate_hz=20.0, dropout_probability=0.0), rng)
    n_imu = n_radar = 0
    for k in range(1, 201):
        t = v.step(DT_S / 2, (0.0, 0.0, 0.0))
        n_imu += imu.sample(k * DT_S / 2, t) is not None
        n_radar += radar.sample(k * DT_S / 2, t) is not None
    assert n_imu == 100 and n_radar == 20


def test_parameter_errors_name_the_field() -> None:
    with pytest.raises(VehicleConfigError, match="tau_thrust_s"):
        MulticopterParams(tau_thrust_s=0.0)


def _land(seed: int, config: SimConfig = GEOMETRIC, start=(0.5, -0.3, -5.0)) -> ClosedLoop:
    loop = ClosedLoop(config, seed=seed, start_position_m=start)
    loop.guidance.start_landing()
    loop.run(60.0)
    return loop


def test_same_seed_flies_the_same_flight_and_another_seed_does_not() -> None:
    a, b, c = _land(5), _land(5), _land(6)
    ta, tb, tc = a.trace.arrays(), b.trace.arrays(), c.trace.arrays()
    assert np.array_equal(ta["truth_p"], tb["truth_p"]) and np.array_equal(ta["est_p"], tb["est_p"])
    assert a.result().transitions == b.result().transitions
    n = min(len(ta["truth_p"]), len(tc["truth_p"]))
    assert not np.array_equal(ta["truth_p"][:n], tc["truth_p"][:n])


def test_geometric_landing_from_5_m_touches_down_on_the_centre() -> None:
    loop = _land(2)
    r = loop.result()
    assert r.landed, r.transitions
    assert r.touchdown_error_m is not None and r.touchdown_error_m < 0.05
    assert r.on_pad
    seq = [t["to"] for t in r.transitions]
    assert seq[-3:] == ["refine", "touchdown", "landed"]


def test_rendered_landing_flies_through_the_real_perception_path() -> None:
    cfg = SimConfig(vision=VisionKind.RENDERED, vehicle=MulticopterParams(wind=WindConfig(mean_north_mps=1.0)))
    loop = _land(3, cfg, start=(0.3, 0.2, -3.0))
    r = loop.result()
    assert r.landed, (r.transitions, loop.vision_reasons)
    assert r.touchdown_error_m is not None and r.touchdown_error_m < 0.05
    assert r.render_wall_s > 0.0 and r.perception_wall_s > 0.0
    assert r.counters["vision_accepted"] > 0.5 * r.vision_frames
    assert r.wall_s < 30.0


def test_heading_offset_between_local_and_pad_frames_is_handled() -> None:
    cfg = GEOMETRIC.replace(vehicle=MulticopterParams(local_heading_offset_rad=2.5))
    loop = _land(4, cfg)
    assert loop.result().landed
    assert loop.result().touchdown_error_m < 0.05


def test_frozen_camera_is_treated_as_loss() -> None:
    loop = ClosedLoop(GEOMETRIC, seed=1, start_position_m=(0.0, 0.0, -4.0))
    loop.guidance.start_landing()
    loop.run(2.0, until=lambda l: False)
    loop.faults.camera_frozen = True
    loop.run(2.5, until=lambda l: False)
    assert loop.ekf.counters["vision_rejected_stale"] >= 15
    assert any(t.to_phase is GuidancePhase.HOLD and "target lost" in t.reason for t in loop.guidance.transitions)


def _tland(*args: str, tmp_path: Path) -> dict:
    exe = str(Path(sys.executable).with_name("tland"))
    proc = subprocess.run([exe, "experiment", *args, "--geometric", "--json", "--out", str(tmp_path)],
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_landing_mc_experiment_prints_json_and_writes_plots(tmp_path: Path) -> None:
    m = _tland("landing-mc", "--runs", "4", "--seed", "3", tmp_path=tmp_path)
    assert m["runs"] == 4 and m["undeclared_endings"] == 0
    assert m["landed"] + sum(m["failsafe"].values()) == 4
    assert m["error_max_m"] < 0.10
    assert (tmp_path / "metrics.json").exists() and (tmp_path / "landing_mc.png").stat().st_size > 1000
    assert json.loads((tmp_path / "metrics.json").read_text())["runs"] == 4


def test_faults_experiment_runs_a_scenario(tmp_path: Path) -> None:
    m = _tland("faults", "--runs", "1", "--only", "dropout", "--only", "not-ready-high", tmp_path=tmp_path)
    assert m["scenarios"]["dropout"]["ok"] and m["scenarios"]["not-ready-high"]["ok"]
    assert (tmp_path / "faults.png").exists()


def test_pad_model_warms_up_to_ready_and_cools_when_heating_stops() -> None:
    from protocol.messages import default_pad_info
    from sim.closedloop import FirstOrderPadModel

    pad = FirstOrderPadModel(default_pad_info(), background_temp_c=5.0, contrast_k=10.0, tau_s=10.0,
                             initial_fraction=0.0)
    faces, bg = pad.temps(0.0)
    assert bg == 5.0 and all(v == pytest.approx(5.0) for v in faces.values())
    assert not pad.ready(5.0)
    assert pad.ready(20.0)  # 1 - e^-2 = 0.86 of the contrast
    assert pad.temps(20.0)[0][0] == pytest.approx(5.0 + 10.0 * (1 - math.exp(-2.0)), abs=1e-6)
    pad.set_heating(False)
    assert not pad.ready(20.1)
    assert pad.temps(40.0)[0][0] < 5.0 + 2.0
