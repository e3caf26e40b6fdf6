"""The experiments' plots: units on every axis, the EKF drawn from its first fix on."""

from __future__ import annotations

import numpy as np

import sim.report
from sim.experiments.common import plot_estimate_arrays
from sim.report import UNIT_RE

DT_S = 0.01
FIRST_FIX_S = 1.5


def trace_arrays() -> dict[str, np.ndarray]:
    t = np.arange(0.0, 4.0, DT_S)
    truth = np.stack([0.1 * np.sin(t), 0.1 * np.cos(t), -(0.15 + t)], axis=1)
    est = truth + 0.01
    est[t < FIRST_FIX_S] = 0.0  # the filter's zero initial state before its first fix
    blind = np.where(t < FIRST_FIX_S, np.inf, 0.05)
    empty = np.zeros(0)
    return {"t_s": t, "truth_p": truth, "est_p": est, "blind_s": blind, "est_yaw": np.zeros_like(t),
            "truth_yaw": np.zeros_like(t) + 0.01, "meas_t_s": empty, "shadow_t_s": empty}


def test_estimate_plot_draws_the_ekf_height_from_its_first_fix(tmp_path, monkeypatch):
    drawn = {}
    real_save = sim.report.save

    def keep(fig, path, *a, **kw):
        drawn["lines"] = {ln.get_label(): ln.get_xydata() for ln in fig.axes[0].get_lines()}
        return real_save(fig, path, *a, **kw)

    monkeypatch.setattr(sim.report, "save", keep)
    f = plot_estimate_arrays(trace_arrays(), tmp_path / "errors.png", "test")
    ekf = drawn["lines"]["EKF (from its first fix)"]
    assert ekf[0, 0] >= FIRST_FIX_S - 1e-9, "the EKF height is drawn before the EKF had an estimate"
    assert ekf[:, 1].min() > 0.5, "a height of 0 m (the initial state) was drawn"
    assert (tmp_path / "errors.png").stat().st_size > 5_000
    assert f.axes and all(UNIT_RE.search(label) for label in f.axes), f.axes
    assert "height [m]" in f.axes and "simulated time [s]" in f.axes
