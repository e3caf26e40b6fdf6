"""``tland experiment perception --scenario pnp-bands``: PnP's error against its own claimed sigma,
by height band (issue 16: the planar ambiguity above about 4 m).

Per band, ``frames`` level-ish poses (seeded: offset, yaw, small roll/pitch) are rendered with the
default camera and pad, detected, and solved by :func:`onboard.estimate.pnp.estimate_pnp`. Printed:
the horizontal error (median, p90, share > 0.5 m), the claimed horizontal sigma (median of
``sqrt(cov_xx + cov_yy)``), the share of fixes outside 3 claimed sigmas, and the share flagged
ambiguous. An honest covariance has few fixes outside 3 sigma in every band.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from onboard.camera.model import CameraModel
from onboard.detect import PadDetector
from onboard.estimate.pnp import estimate_pnp
from protocol.messages import default_pad_info
from sim.render import RenderConfig, ThermalRenderer, VehiclePose

BANDS_M = ((0.5, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, 8.0), (8.0, 14.0), (14.0, 20.0))


def exp_pnp_bands(camera: CameraModel, seed: int, frames: int = 40) -> dict[str, Any]:
    pad = default_pad_info()
    temps = {m.marker_id: 23.0 for m in pad.markers}
    rng = np.random.default_rng(seed)
    renderer = ThermalRenderer(camera, pad, RenderConfig(), seed=seed)
    det = PadDetector(camera, pad)
    print(f"PnP error vs its claimed sigma, {frames} frames per band (default pad and camera, seed {seed})")
    print(f"{'band m':>10s}{'fixes':>7s}{'err p50 m':>11s}{'err p90 m':>11s}{'>0.5 m':>8s}"
          f"{'sigma p50 m':>13s}{'>3 sigma':>10s}{'ambiguous':>11s}")
    res: dict[str, Any] = {"scenario": "pnp-bands", "bands": []}
    for lo, hi in BANDS_M:
        errs, sig, amb = [], [], []
        for _ in range(frames):
            h = float(rng.uniform(lo, hi))
            off = rng.uniform(-0.15, 0.15, 2) * h
            p = VehiclePose(x_m=float(off[0]), y_m=float(off[1]), z_m=-h, yaw_rad=float(rng.uniform(-math.pi, math.pi)),
                            roll_rad=float(rng.normal(0, 0.03)), pitch_rad=float(rng.normal(0, 0.03)))
            det.reset()
            d = det.detect(renderer.render(p, temps, 15.0), h, p.roll_rad, p.pitch_rad)
            m = estimate_pnp(d, camera) if d.ok else None
            if m is None:
                continue
            errs.append(float(np.hypot(*(m.position_m[:2] - p.position_m[:2]))))
            sig.append(float(math.sqrt(max(m.cov[0, 0] + m.cov[1, 1], 0.0))))
            amb.append(bool(m.extra.get("ambiguous", 0.0)))
        e, s = np.array(errs), np.array(sig)
        n = len(e)
        row = {"lo_m": lo, "hi_m": hi, "fixes": n}
        if n:
            row.update(err_p50_m=float(np.median(e)), err_p90_m=float(np.percentile(e, 90)),
                       frac_gt_0p5m=float(np.mean(e > 0.5)), sigma_p50_m=float(np.median(s)),
                       frac_outside_3sigma=float(np.mean(e > 3 * s)), frac_ambiguous=float(np.mean(amb)))
            print(f"{lo:4.1f}-{hi:<5.1f}{n:7d}{row['err_p50_m']:11.3f}{row['err_p90_m']:11.3f}"
                  f"{100 * row['frac_gt_0p5m']:7.0f}%{row['sigma_p50_m']:13.3f}{100 * row['frac_outside_3sigma']:9.0f}%"
                  f"{100 * row['frac_ambiguous']:10.0f}%")
        else:
            print(f"{lo:4.1f}-{hi:<5.1f}{n:7d}")
        res["bands"].append(row)
    return res


__all__ = ["BANDS_M", "exp_pnp_bands"]
