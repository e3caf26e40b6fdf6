"""``tland replay``: run the detector and an estimator on a recording (onboard.recording).

Writes ``estimates.csv`` with t_s, frame, detected, mode, x_m, y_m, z_m, yaw_rad, n_points,
reason, and, when the recording has truth, prints error statistics (mean absolute error per
axis and of yaw, error norms, detection rate by height band).
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from onboard.estimate.measurement import EstimateMethod
from onboard.perception import Perception, PerceptionResult
from onboard.recording import RecordedFrame, Recording, RecordingError
from protocol import clikit

CSV_COLUMNS = ("t_s", "frame", "detected", "mode", "x_m", "y_m", "z_m", "yaw_rad", "n_points", "reason")


@dataclass
class ReplayStats:
    frames: int = 0
    detected: int = 0
    repeated: int = 0
    errors: list[list[float]] = field(default_factory=list)  # ex, ey, ez, eyaw
    heights: list[float] = field(default_factory=list)
    heights_all: list[float] = field(default_factory=list)
    detected_mask: list[bool] = field(default_factory=list)

    def add(self, row: RecordedFrame, res: PerceptionResult) -> None:
        self.frames += 1
        self.repeated += int(res.repeated)
        m = res.measurement
        self.detected += int(m is not None)
        if row.truth is not None:
            self.heights_all.append(-row.truth.z_m)
            self.detected_mask.append(m is not None or res.repeated)
            if m is not None:
                e = m.position_m - row.truth.position_m
                ey = (m.yaw_rad - row.truth.yaw_rad + math.pi) % (2 * math.pi) - math.pi
                self.errors.append([float(e[0]), float(e[1]), float(e[2]), ey])
                self.heights.append(-row.truth.z_m)

    def summary(self) -> dict[str, float | int]:
        out: dict[str, float | int] = {"frames": self.frames, "measurements": self.detected, "repeated_frames": self.repeated}
        if self.errors:
            e = np.array(self.errors)
            out.update({
                "mae_x_m": float(np.mean(np.abs(e[:, 0]))), "mae_y_m": float(np.mean(np.abs(e[:, 1]))),
                "mae_z_m": float(np.mean(np.abs(e[:, 2]))), "mae_yaw_deg": float(np.degrees(np.mean(np.abs(e[:, 3])))),
                "horiz_norm_mean_m": float(np.mean(np.hypot(e[:, 0], e[:, 1]))),
                "horiz_norm_max_m": float(np.max(np.hypot(e[:, 0], e[:, 1]))),
                "norm3_mean_m": float(np.mean(np.linalg.norm(e[:, :3], axis=1))),
                "yaw_max_deg": float(np.degrees(np.max(np.abs(e[:, 3])))),
            })
        if self.detected_mask:
            out["detection_rate"] = float(np.mean(self.detected_mask))
        return out


def replay(rec: Recording, method: EstimateMethod, out_csv: Path | None) -> ReplayStats:
    perception = Perception(rec.camera, rec.pad_info, method)
    stats = ReplayStats()
    f = open(out_csv, "w", newline="") if out_csv is not None else None
    try:
        w = csv.writer(f) if f is not None else None
        if w is not None:
            w.writerow(CSV_COLUMNS)
        for row in rec.rows():
            try:
                img = row.load()
            except RecordingError as exc:
                img = None  # a missing/corrupt frame is a bad input, not a crash
                print(f"warning: {exc}", file=sys.stderr)
            res = perception.process(img, row.t_s, row.height_m, row.roll_rad, row.pitch_rad, row.frame)  # type: ignore[arg-type]
            stats.add(row, res)
            if w is not None:
                m = res.measurement
                if m is not None:
                    w.writerow([f"{row.t_s:.6f}", row.frame, 1, res.detection.mode.value, f"{m.position_m[0]:.5f}",
                                f"{m.position_m[1]:.5f}", f"{m.position_m[2]:.5f}", f"{m.yaw_rad:.6f}", m.n_points, ""])
                else:
                    w.writerow([f"{row.t_s:.6f}", row.frame, 0, res.detection.mode.value, "", "", "", "",
                                res.detection.n_points, res.reason])
    finally:
        if f is not None:
            f.close()
    return stats


def peak_rss_mb() -> float | None:
    """This process's peak resident set (VmHWM, Linux), or None where /proc is not there.

    (``ru_maxrss`` would also count the parent's pages a forked child held before ``exec``.)"""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def main(argv: list[str]) -> int:
    ap = clikit.parser("tland replay", "Run the pad detector and an estimator on a recording directory "
                       "(camera.json, pad.json, telemetry.csv, frames/*.png) and write the estimates.")
    ap.add_argument("recording", type=Path, help="the recording directory (tland render-sequence writes one)")
    ap.add_argument("--method", choices=[m.value for m in EstimateMethod], default="imu",
                    help="imu: the IMU/radar-aided estimate (paper eq. 8-10); pnp: OpenCV solvePnP")
    ap.add_argument("--out", type=Path, default=clikit.default_out("replay", "estimates.csv"), metavar="CSV",
                    help="CSV of the estimates to write (its directory is made)")
    clikit.add_json(ap, "the statistics")
    args = ap.parse_args(argv)
    try:
        rec = Recording(args.recording)
    except (RecordingError, ValueError) as exc:
        print(f"tland replay: {exc}", file=sys.stderr)
        return 2
    with clikit.JsonOutput(args.json) as out:
        return _replay(rec, args, out)


def _replay(rec: Recording, args: argparse.Namespace, out: clikit.JsonOutput) -> int:
    args.out.parent.mkdir(parents=True, exist_ok=True)
    clikit.announce("tland replay", "estimates", args.out)
    stats = replay(rec, EstimateMethod(args.method), args.out)
    s = stats.summary()
    print(f"{rec.root}: {s['frames']} frames, {s['measurements']} measurements ({args.method}), "
          f"{s['repeated_frames']} repeated frames -> {args.out}")
    if "mae_x_m" in s:
        print(f"  mean abs error  x {s['mae_x_m']:.4f} m  y {s['mae_y_m']:.4f} m  z {s['mae_z_m']:.4f} m  "
              f"yaw {s['mae_yaw_deg']:.3f} deg")
        print(f"  horizontal error norm mean {s['horiz_norm_mean_m']:.4f} m, max {s['horiz_norm_max_m']:.4f} m; "
              f"yaw max {s['yaw_max_deg']:.3f} deg; detection rate {100 * s['detection_rate']:.1f} %")
    rss = peak_rss_mb()
    if rss is not None:
        s["peak_rss_mb"] = rss
        print(f"  peak resident memory {rss:.0f} MB")
    out.emit(s)
    return 0
