"""``tland experiment perception --scenario matrix``: the perception matrix of issue 16.

Cells: lens x polarity x pad geometry =

    lenses     Boson 640 with the 14 mm lens (32 deg), the 8.7 mm default (50 deg) and the 4.9 mm
               lens (95 deg) with strong barrel distortion (k1 = -0.3, k2 = 0.05: k1 alone folds
               the image back before its edge); the detector and the estimators get the same
               intrinsics and distortion as the renderer
    polarity   hot faces (8 K above a 15 degC ground) and cold faces (8 K below it)
    pads       the paper's pad and a second geometry (:func:`sim.scenarios.alt_pad_info`: a 15 cm
               plate near the middle, three 5 cm blobs at other places)

Each cell is one descent (:func:`sim.scenarios.matrix_descent`) from 20 m to 0.4 m with heights
log-spaced and yaw through the full circle, rendered with the stated, seeded sensor noise
(:class:`sim.scenarios.SensorNoiseModel`, 0.3 deg attitude bias included) and run through the IMU
and the PnP pipelines. Per cell: detection rate of the frames whose pattern is in view (the
marker quad below 1 m; the plate and two blobs, or the marker quad, above), by height band;
wrong associations (as in the range scenario); the mean horizontal error of the IMU method below
2 m and overall, PnP's mean horizontal error below 2 m and its median overall, the IMU method's
mean and maximum yaw error. Targets: 0 wrong associations in every cell, IMU mean horizontal
error <= 1 cm below 2 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from onboard.camera.model import CameraModel, boson640
from onboard.estimate.measurement import EstimateMethod
from onboard.estimate.projection import project_pad_points
from protocol.messages import PadInfo, Polarity, default_pad_info
from sim.scenarios import alt_pad_info, matrix_descent, with_polarity

TARGET_IMU_BELOW_2M_M = 0.01
BANDS_M = ((0.0, 2.0), (2.0, 8.0), (8.0, 15.0), (15.0, 21.0))
WIDE_DIST = (-0.3, 0.05, 0.0, 0.0, 0.0)


def wide_camera() -> CameraModel:
    """The 95 deg lens with strong radial distortion (k1 = -0.3, k2 = 0.05 keeps it monotonic)."""
    b = boson640("4.9mm")
    return CameraModel(width_px=b.width_px, height_px=b.height_px, K=b.K, dist=np.array(WIDE_DIST), C_b_c=b.C_b_c,
                       r_b_c_m=b.r_b_c_m, name="boson640-4.9mm-k1-0.3", pixel_pitch_m=b.pixel_pitch_m)


LENSES = {"32": lambda: boson640("14mm"), "50": boson640, "95": wide_camera}
PADS = {"paper": default_pad_info, "alt15": alt_pad_info}
POLARITIES = (Polarity.HOT, Polarity.COLD)


@dataclass(frozen=True)
class Cell:
    lens: str
    polarity: Polarity
    pad: str

    @property
    def name(self) -> str:
        return f"{self.lens}deg {self.polarity.value.lower():4s} {self.pad}"

    def camera(self) -> CameraModel:
        return LENSES[self.lens]()

    def pad_info(self) -> PadInfo:
        return with_polarity(PADS[self.pad](), self.polarity)


CELLS = tuple(Cell(lens, pol, pad) for lens in LENSES for pol in POLARITIES for pad in PADS)


def in_view(camera: CameraModel, pad: PadInfo, pose: Any, margin_px: float = 2.0) -> bool:
    """The pattern the detector's mode needs is inside the image: the marker quad below 1 m;
    above, the whole plate and two blobs (or, below 4 m, the marker quad)."""
    def inside(m, half_m: float) -> bool:
        g = np.array([[-1, -1], [-1, 1], [1, 1], [1, -1]]) * half_m + [m.x_m, m.y_m]
        uv, front = project_pad_points(camera, np.column_stack([g, np.zeros(4)]), pose.position_m, pose.roll_rad,
                                       pose.pitch_rad, pose.yaw_rad)
        return bool(front.all() and camera.in_image(uv, margin_px).all())

    plates = pad.aruco_markers()
    quad = bool(plates) and inside(plates[0], plates[0].size_m / 2.0)
    h = pose.height_m
    if h < 1.0:
        return quad
    blobs = sum(inside(m, m.outer_size_m / 2.0) for m in pad.blob_markers())
    pattern = bool(plates) and inside(plates[0], plates[0].outer_size_m / 2.0) and blobs >= 2
    return pattern or (h < 4.0 and quad)


def run_cell(cell: Cell, seed: int, n_frames: int) -> dict[str, Any]:
    from sim.experiments.perception import run  # the open-loop runner and its scoring

    camera, pad = cell.camera(), cell.pad_info()
    scn = matrix_descent(pad, camera.r_b_c_m, seed, n_frames)
    rows = run(scn, camera, (EstimateMethod.IMU, EstimateMethod.PNP), seed)
    for r in rows:
        r["in_view"] = in_view(camera, pad, r["pose"])
    return summarize(cell, camera, rows)


def _horiz(rows: list[dict[str, Any]], m: str) -> np.ndarray:
    return np.array([math.hypot(r[m]["ex"], r[m]["ey"]) for r in rows if r[m]["ok"]])


def summarize(cell: Cell, camera: CameraModel, rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {"cell": cell.name, "lens": cell.lens, "polarity": cell.polarity.value, "pad": cell.pad,
                           "hfov_deg": camera.hfov_deg, "frames": len(rows),
                           "in_view": sum(r["in_view"] for r in rows), "bands": []}
    for lo, hi in BANDS_M:
        sel = [r for r in rows if lo <= r["h_m"] < hi and r["in_view"]]
        rate = float(np.mean([r["imu"]["ok"] for r in sel])) if sel else math.nan
        out["bands"].append({"lo_m": lo, "hi_m": hi, "in_view": len(sel), "detection_rate": rate})
    out["wrong"] = sum(1 for r in rows if r["imu"].get("wrong")) + sum(1 for r in rows if r["pnp"].get("wrong"))
    low = [r for r in rows if r["h_m"] < 2.0]
    imu_low, imu_all = _horiz(low, "imu"), _horiz(rows, "imu")
    pnp_low, pnp_all = _horiz(low, "pnp"), _horiz(rows, "pnp")
    yaw = np.degrees(np.abs([r["imu"]["eyaw"] for r in rows if r["imu"]["ok"]]))
    nan = math.nan
    out.update(imu_fixes=len(imu_all), imu_below_2m_mean_m=float(imu_low.mean()) if len(imu_low) else nan,
               imu_below_2m_max_m=float(imu_low.max()) if len(imu_low) else nan,
               imu_mean_m=float(imu_all.mean()) if len(imu_all) else nan,
               pnp_below_2m_mean_m=float(pnp_low.mean()) if len(pnp_low) else nan,
               pnp_median_m=float(np.median(pnp_all)) if len(pnp_all) else nan,
               yaw_mean_deg=float(yaw.mean()) if len(yaw) else nan, yaw_max_deg=float(yaw.max()) if len(yaw) else nan)
    out["pass"] = bool(out["wrong"] == 0 and out["imu_below_2m_mean_m"] <= TARGET_IMU_BELOW_2M_M)
    return out


def exp_matrix(seed: int, n_frames: int = 300, cells: tuple[Cell, ...] = CELLS, quiet: bool = False) -> dict[str, Any]:
    say = (lambda *a: None) if quiet else print
    say(f"perception matrix: {len(cells)} cells, one descent 20 -> 0.4 m each ({n_frames} frames, log-spaced heights, "
        f"yaw through 360 deg), seed {seed}")
    say("detected = share of the frames with the pattern in view; wrong = wrong associations, IMU + PnP; "
        "horizontal errors in cm")
    bands = "".join(f"{f'det {lo:g}-{hi:g}':>11s}" for lo, hi in BANDS_M)
    say(f"{'cell':22s}{'HFOV':>6s}{bands}{'wrong':>7s}{'IMU<2m':>8s}{'max':>7s}{'IMU all':>8s}{'PnP<2m':>8s}"
        f"{'PnP p50':>8s}{'yaw':>7s}{'yaw max':>8s}")
    res: dict[str, Any] = {"scenario": "matrix", "seed": seed, "frames_per_cell": n_frames, "cells": []}
    for cell in cells:
        c = run_cell(cell, seed, n_frames)
        res["cells"].append(c)
        det = "".join(f"{100 * b['detection_rate']:10.1f}%" if b["in_view"] else f"{'-':>11s}" for b in c["bands"])
        say(f"{c['cell']:22s}{c['hfov_deg']:5.0f}d{det}{c['wrong']:7d}{100 * c['imu_below_2m_mean_m']:8.2f}"
            f"{100 * c['imu_below_2m_max_m']:7.2f}{100 * c['imu_mean_m']:8.2f}{100 * c['pnp_below_2m_mean_m']:8.2f}"
            f"{100 * c['pnp_median_m']:8.2f}{c['yaw_mean_deg']:7.2f}{c['yaw_max_deg']:8.2f}")
    say(f"{'target':22s}{'':6s}{'':44s}{0:7d}{'<= 1.00':>8s}")
    res["targets"] = {"wrong_0_every_cell": all(c["wrong"] == 0 for c in res["cells"]),
                      "imu_below_2m_le_1cm_every_cell": all(c["imu_below_2m_mean_m"] <= TARGET_IMU_BELOW_2M_M
                                                            for c in res["cells"])}
    say("targets: " + ", ".join(f"{k} {'PASS' if v else 'FAIL'}" for k, v in res["targets"].items()))
    return res


__all__ = ["CELLS", "Cell", "LENSES", "PADS", "exp_matrix", "in_view", "run_cell", "wide_camera"]
