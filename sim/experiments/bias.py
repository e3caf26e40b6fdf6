"""``tland experiment perception --scenario bias``: the attitude bias in short passes (issue 16).

Two flights that never hover near the pad before they need the IMU method far from it
(:mod:`sim.scenarios`): ``descent`` (from 20 m straight down at 1 m/s, no takeoff) and ``takeover``
(appears at 12 m, 1.5 m off the pad, and descends at 1 m/s), each with a constant roll/pitch
error of the autopilot's attitude of 0.2 and 0.5 deg (random direction per seed; the stated
noise otherwise). Each is run with the bias learning off (the paper's IMU method) and on
(:mod:`onboard.estimate.attitude_bias`: every unambiguous PnP fix, at any height). Printed per
flight, bias and learning, over ``runs`` seeds: the IMU method's mean horizontal error in the
height bands around 8 m and 2 m and at touchdown (0.4-1 m), and the learned bias (its error
against the true one and its claimed sigma) when the vehicle passes 8 m and 2 m.

Target: the descent with 0.2 deg, learning on, <= 2 cm at 8 m.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from onboard.camera.model import CameraModel
from onboard.estimate.measurement import EstimateMethod
from onboard.perception import AttitudeBiasConfig, Perception
from sim.scenarios import SensorNoiseModel, attitude_bias_rad, frames, make_scenario

BIASES_DEG = (0.2, 0.5)
FLIGHTS = ("descent", "takeover")
AT_M = {"8 m": (7.5, 8.5), "2 m": (1.5, 2.5), "touchdown": (0.4, 1.0)}
TARGET_DESCENT_02_AT_8M_M = 0.02


def fly(name: str, camera: CameraModel, seed: int, bias_deg: float, learn: bool) -> dict[str, Any]:
    """One flight: per band the mean horizontal error; the learned bias where the bands start."""
    scn = make_scenario(name, seed)
    noise = SensorNoiseModel(att_bias_rad=math.radians(bias_deg))
    true_bias = np.array(attitude_bias_rad(seed, noise))
    per = Perception(camera, scn.pad_info, EstimateMethod.IMU, attitude_bias=AttitudeBiasConfig(enabled=learn))
    errs: dict[str, list[float]] = {k: [] for k in AT_M}
    learned: dict[str, dict[str, float]] = {}
    for s, img in frames(scn, camera, seed, noise):
        res = per.process(img, s.t_s, s.height_meas_m, s.roll_meas_rad, s.pitch_meas_rad, s.index)
        h = s.pose.height_m
        for k, (lo, hi) in AT_M.items():
            if lo <= h < hi:
                if k not in learned:
                    learned[k] = {"bias_err_deg": float(np.degrees(np.linalg.norm(per.bias_rad - true_bias))),
                                  "sigma_deg": float(np.degrees(np.max(per.bias_sigma_rad))),
                                  "samples": per.bias_updates}
                if res.measurement is not None:
                    e = res.measurement.position_m[:2] - s.pose.position_m[:2]
                    errs[k].append(float(np.hypot(*e)))
    d, _, hs = per.attitude_bias.sample_arrays()
    return {"errors_m": {k: (float(np.mean(v)) if v else math.nan) for k, v in errs.items()}, "learned": learned,
            "sample_err_rad": d - true_bias, "sample_h_m": hs}


def exp_bias(camera: CameraModel, seed: int, runs: int = 3, quiet: bool = False) -> dict[str, Any]:
    say = (lambda *a: None) if quiet else print
    say(f"attitude bias in short passes: descent from 20 m (no takeoff) and take-over at 12 m, 1 m/s, "
        f"{runs} seed(s) from {seed}; IMU method, mean horizontal error in cm")
    say(f"{'flight':10s}{'bias':>6s}{'learning':>10s}{'at 8 m':>8s}{'at 2 m':>8s}{'0.4-1 m':>9s}"
        f"{'bias err @8m':>14s}{'sigma':>7s}{'n':>5s}{'bias err @2m':>14s}{'sigma':>7s}{'n':>5s}")
    res: dict[str, Any] = {"scenario": "bias", "runs": runs, "rows": []}
    for name in FLIGHTS:
        for b in BIASES_DEG:
            for learn in (False, True):
                outs = [fly(name, camera, seed + k, b, learn) for k in range(runs)]
                if learn and name == "descent" and b == BIASES_DEG[0]:
                    samples_err = np.vstack([o["sample_err_rad"] for o in outs])
                    samples_h = np.concatenate([o["sample_h_m"] for o in outs])
                err = {k: float(np.nanmean([o["errors_m"][k] for o in outs])) for k in AT_M}
                lrn = {k: {f: float(np.mean([o["learned"].get(k, {}).get(f, math.nan) for o in outs]))
                           for f in ("bias_err_deg", "sigma_deg", "samples")} for k in ("8 m", "2 m")}
                row = {"flight": name, "bias_deg": b, "learning": learn, "errors_m": err, "learned": lrn}
                res["rows"].append(row)
                l8, l2 = lrn["8 m"], lrn["2 m"]
                tail = (f"{l8['bias_err_deg']:13.3f}d{l8['sigma_deg']:6.3f}d{l8['samples']:5.0f}"
                        f"{l2['bias_err_deg']:13.3f}d{l2['sigma_deg']:6.3f}d{l2['samples']:5.0f}") if learn else ""
                say(f"{name:10s}{b:5.1f}d{'on' if learn else 'off':>10s}{100 * err['8 m']:8.2f}{100 * err['2 m']:8.2f}"
                    f"{100 * err['touchdown']:9.2f}{tail}")
    res["observability"] = observability(samples_err, samples_h, runs)
    say("why 8 m is hard: PnP's roll/pitch error of the fixes taken as samples in the descent, by height band")
    say(f"{'band m':>10s}{'samples/run':>13s}{'sd deg':>9s}{'se of the band deg':>20s}{'se from 20 m to band deg':>26s}")
    for b in res["observability"]:
        say(f"{b['lo_m']:4.1f}-{b['hi_m']:<5.1f}{b['per_run']:13.1f}{b['rms_deg']:9.3f}{b['se_deg']:20.3f}"
            f"{b['se_cum_deg']:26.3f}")
    on = next(r for r in res["rows"] if r["flight"] == "descent" and r["bias_deg"] == 0.2 and r["learning"])
    res["targets"] = {"descent_0.2deg_at_8m_le_2cm": bool(on["errors_m"]["8 m"] <= TARGET_DESCENT_02_AT_8M_M)}
    say("targets: " + ", ".join(f"{k} {'PASS' if v else 'FAIL'}" for k, v in res["targets"].items()))
    return res


OBS_BANDS_M = ((14.0, 21.0), (8.0, 14.0), (4.0, 8.0), (2.0, 4.0), (0.4, 2.0))


def observability(err_rad: np.ndarray, h_m: np.ndarray, runs: int) -> list[dict[str, float]]:
    """Per band (top down): samples per run, the robust sd of one sample's error (both axes, from
    the median absolute error), the standard
    error of the band's mean and of all samples from 20 m down to the band's bottom (inverse
    variance over bands): the best a learner could know the bias with when it gets there."""
    out, info = [], 0.0
    for lo, hi in OBS_BANDS_M:
        sel = (h_m >= lo) & (h_m < hi)
        n = int(np.count_nonzero(sel))
        rms = 1.4826 * float(np.median(np.abs(err_rad[sel]))) if n else math.nan  # robust: 3-sigma outliers are gated
        se = rms / math.sqrt(n / runs) if n else math.inf
        info += 1.0 / se ** 2 if n else 0.0
        out.append({"lo_m": lo, "hi_m": hi, "per_run": n / runs, "rms_deg": math.degrees(rms), "se_deg": math.degrees(se),
                    "se_cum_deg": math.degrees(1.0 / math.sqrt(info)) if info > 0 else math.inf})
    return out


__all__ = ["exp_bias", "fly", "observability"]
