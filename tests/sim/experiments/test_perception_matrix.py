"""A short perception matrix (issue 16): every lens x polarity x pad cell, a few frames each."""

from __future__ import annotations

from sim.experiments.matrix import CELLS, exp_matrix

SEED = 5
FRAMES_PER_CELL = 16
IMU_BELOW_2M_BOUND_M = 0.02
"""The experiment's target is 1 cm over 300 frames; a few frames, most before the bias is learned, get 2."""


def test_every_cell_associates_nothing_wrongly_and_the_imu_method_stays_close_below_2m():
    res = exp_matrix(SEED, FRAMES_PER_CELL, quiet=True)
    assert len(res["cells"]) == len(CELLS) == 12
    for c in res["cells"]:
        assert c["wrong"] == 0, c
        assert c["imu_fixes"] >= 0.7 * c["in_view"], c
        assert c["imu_below_2m_mean_m"] <= IMU_BELOW_2M_BOUND_M, c
        assert c["yaw_mean_deg"] < 0.5, c
