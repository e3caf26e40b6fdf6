"""``tland bench perception``: per-frame time of detector + estimator vs a naive baseline, replay RSS.

Frames (640 x 512, Boson 640 with the 8.7 mm lens) are rendered first, outside the timing, for
three heights, one per detector mode, with the vehicle moving a little so the lock/ROI path is
exercised as in flight. Each frame is then timed single-threaded (``cv2.setNumThreads(1)``):

* tland: ``Perception.process`` (IMU method): detection (all stages) + estimation;
* naive baseline, on the same frames in the same run: OpenCV ``SimpleBlobDetector`` on the full
  frame and ``ArucoDetector.detectMarkers`` on the full frame, every frame, on 8-bit video made two
  ways: "naive-lin" converts the 16-bit frame with a percentile stretch (timed with the baseline);
  "naive-cam" takes the camera's own 8-bit AGC video (plateau histogram equalization, the Boson's
  default AGC family; made before the timing). Both are printed; the second is what a naive
  integration of the camera's video stream would see.

Each frame's wall time and this thread's CPU time are both recorded: on a shared machine the
wall time includes waiting for a core, the CPU time is the work itself.

Then one whole landing (:func:`landing_heights`: the guidance's default descent from 15 m, the
refine hover and the touchdown, 10 Hz) goes through both pipelines frame by frame, in flight order,
so the lock is carried as in flight; the sums of CPU time give the speed-up per landing. The naive
baseline is cheap close to the pad (a small, clean scene) and expensive above 4 m, where its
full-frame ArUco search finds hundreds of candidates in the ground noise; tland spends most of
its time close to the pad (sub-pixel edge refinement, the estimator). So both figures are
printed: per mode at p50, and per landing, which is what a flight costs.

Then a 300-frame recording is written to a temporary directory and ``tland replay`` is run on
it as a child process; its peak resident set size (``ru_maxrss`` of the child) is reported.

Targets (issue 5): blobs p50 <= 2 ms, mixed p50 <= 4 ms, >= 5x faster than the baseline (checked
per landing; the per-mode figure is printed beside it), replay peak RSS <= 250 MB.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from onboard.camera.model import boson640
from onboard.estimate.measurement import EstimateMethod
from onboard.guidance.machine import GuidanceConfig
from onboard.perception import Perception
from protocol import clikit
from protocol.messages import default_pad_info
from sim.render.renderer import RenderConfig, ThermalRenderer, VehiclePose, agc_8bit
from sim.scenarios import BACKGROUND_C, make_scenario, marker_temps, write_recording

MODES = (("aruco", 0.6), ("mixed", 2.5), ("blobs", 10.0))
FRAME_RATE_HZ = 10.0


def landing_heights(g: GuidanceConfig | None = None, rate_hz: float = FRAME_RATE_HZ) -> list[float]:
    """Radar heights of the camera frames of one landing as the guidance flies it (its defaults):
    descent at ``max_descent_mps`` from ``takeoff_height_m`` to ``refine_height_m``, the refine
    hover at ``refine_hover_height_m`` (``refine_settle_s`` plus 1 s to settle), then the touchdown
    at ``touchdown_speed_mps`` down to ``ground_height_m`` + 0.1 m (below that the landing is committed)."""
    g = g or GuidanceConfig()
    dt = 1.0 / rate_hz
    out: list[float] = []
    h = g.takeoff_height_m
    while h > g.refine_height_m:
        out.append(h)
        h -= g.max_descent_mps * dt
    while h > g.refine_hover_height_m:
        out.append(h)
        h -= g.touchdown_speed_mps * dt
    out += [g.refine_hover_height_m] * int(round((g.refine_settle_s + 1.0) * rate_hz))
    h = g.refine_hover_height_m
    while h > g.ground_height_m + g.touchdown_commit_m:
        out.append(h)
        h -= g.touchdown_speed_mps * dt
    return out


def _frames(height_m: float | list[float], n: int, seed: int) -> list[tuple[np.ndarray, float, float, float]]:
    """``n`` frames at one height, or one frame per height of a list (``n`` ignored)."""
    cam = boson640()
    pad = default_pad_info()
    r = ThermalRenderer(cam, pad, RenderConfig(), seed=seed)
    temps = marker_temps(pad)
    heights = list(height_m) if isinstance(height_m, (list, tuple)) else [float(height_m)] * n
    out = []
    for k, height_m in enumerate(heights):
        t = 0.1 * k
        roll = math.radians(2.0) * math.sin(1.3 * t)
        pitch = math.radians(1.5) * math.cos(0.9 * t)
        drift = 0.04 * height_m
        pose = VehiclePose(x_m=drift * math.sin(0.7 * t), y_m=drift * math.cos(0.5 * t), z_m=-height_m, roll_rad=roll,
                           pitch_rad=pitch, yaw_rad=0.5 * math.sin(0.2 * t))
        out.append((r.render(pose, temps, BACKGROUND_C), height_m, roll, pitch))
    return out


def camera_agc_8bit(frame: np.ndarray, bins: int = 1024, plateau: float = 0.01) -> np.ndarray:
    """8-bit video as a thermal core delivers it: plateau histogram equalization (the Boson's
    default AGC family). The histogram is clipped at ``plateau`` x pixels per bin, then equalized."""
    f = frame.astype(np.float32)
    lo, hi = float(f.min()), float(f.max())
    if hi <= lo:
        return np.zeros(frame.shape, np.uint8)
    idx = ((f - lo) * ((bins - 1) / (hi - lo))).astype(np.int32)
    hist = np.bincount(idx.ravel(), minlength=bins).astype(np.float64)
    hist = np.minimum(hist, plateau * f.size)
    cdf = np.cumsum(hist)
    lut = np.round(255.0 * cdf / cdf[-1]).astype(np.uint8)
    return lut[idx]


class NaiveBaseline:
    """What one writes first: SimpleBlobDetector and ArUco over the whole 8-bit frame, every frame.

    ``agc="linear"`` converts the 16-bit frame itself (a percentile stretch, timed as part of the
    baseline); ``agc="camera"`` takes the camera's own 8-bit video (plateau equalization, made
    before the timing since the camera does it)."""

    def __init__(self) -> None:
        p = cv2.SimpleBlobDetector_Params()
        p.filterByColor = True
        p.blobColor = 255
        p.filterByArea = True
        p.minArea = 1.0
        p.maxArea = 5000.0
        p.filterByCircularity = False
        p.filterByConvexity = False
        p.filterByInertia = False
        p.minThreshold = 50
        p.maxThreshold = 250
        p.thresholdStep = 10
        self.blobs = cv2.SimpleBlobDetector_create(p)
        d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
        self.aruco = cv2.aruco.ArucoDetector(d, cv2.aruco.DetectorParameters())

    def process(self, frame: np.ndarray) -> tuple[int, int]:
        u8 = agc_8bit(frame) if frame.dtype != np.uint8 else frame
        kps = self.blobs.detect(u8)
        _, ids, _ = self.aruco.detectMarkers(u8)
        return len(kps), 0 if ids is None else len(ids)


def _pct(v: list[float], q: float) -> float:
    return float(np.percentile(np.asarray(v) * 1e3, q))


@dataclass
class _Timed:
    """Per-frame wall and CPU seconds of both pipelines over the same frames, and tland's outputs."""

    ours: list[float]
    ours_cpu: list[float]
    naive: list[float]
    naive_cpu: list[float]
    detected: int
    modes: list[str]


def _time_both(perc: Perception, base: NaiveBaseline, fr: list[tuple[np.ndarray, float, float, float]]) -> _Timed:
    """Warm both up (allocations, first ArUco call) outside the timing, then time every frame:
    tland in order (its lock carried from frame to frame as in flight), then the baseline."""
    for img, hh, r, p in fr[:3]:
        perc.process(img, 0.0, hh, r, p)
        base.process(img)
    perc.reset()
    t = _Timed([], [], [], [], 0, [])
    for k, (img, hh, r, p) in enumerate(fr):
        c0 = time.thread_time()
        t0 = time.perf_counter()
        out = perc.process(img, 0.1 * k, hh, r, p)
        t.ours.append(time.perf_counter() - t0)
        t.ours_cpu.append(time.thread_time() - c0)
        t.detected += out.measurement is not None
        t.modes.append(out.detection.mode.value)
    for img, *_ in fr:
        c0 = time.thread_time()
        t0 = time.perf_counter()
        base.process(img)
        t.naive.append(time.perf_counter() - t0)
        t.naive_cpu.append(time.thread_time() - c0)
    return t


def bench_modes(n: int, seed: int) -> dict[str, Any]:
    cam = boson640()
    pad = default_pad_info()
    base = NaiveBaseline()
    res: dict[str, Any] = {}
    for mode, h in MODES:
        fr = _frames(h, n, seed)
        t = _time_both(Perception(cam, pad, EstimateMethod.IMU), base, fr)
        ours, naive, ours_cpu, naive_cpu = t.ours, t.naive, t.ours_cpu, t.naive_cpu
        cam8 = [camera_agc_8bit(img) for img, *_ in fr]
        naive_cam = []
        for u8 in cam8:
            t0 = time.perf_counter()
            base.process(u8)
            naive_cam.append(time.perf_counter() - t0)
        res[mode] = {"height_m": h, "frames": n, "detected": t.detected, "modes_seen": sorted(set(t.modes)),
                     "p50_ms": _pct(ours, 50), "p99_ms": _pct(ours, 99),
                     "baseline_p50_ms": _pct(naive, 50), "baseline_p99_ms": _pct(naive, 99),
                     "speedup_p50": _pct(naive, 50) / max(_pct(ours, 50), 1e-9),
                     "baseline_camera_agc_p50_ms": _pct(naive_cam, 50), "baseline_camera_agc_p99_ms": _pct(naive_cam, 99),
                     "speedup_camera_agc_p50": _pct(naive_cam, 50) / max(_pct(ours, 50), 1e-9),
                     "cpu_p50_ms": _pct(ours_cpu, 50), "cpu_p99_ms": _pct(ours_cpu, 99),
                     "baseline_cpu_p50_ms": _pct(naive_cpu, 50),
                     "speedup_cpu_p50": _pct(naive_cpu, 50) / max(_pct(ours_cpu, 50), 1e-9)}
        res[mode]["_ours"] = ours
        res[mode]["_naive"] = naive
        res[mode]["_naive_cam"] = naive_cam
    return res


def bench_landing(seed: int, guidance: GuidanceConfig | None = None) -> dict[str, Any]:
    """Every frame of one landing (:func:`landing_heights`), in flight order, through both pipelines."""
    fr = _frames(landing_heights(guidance), 0, seed)
    t = _time_both(Perception(boson640(), default_pad_info(), EstimateMethod.IMU), NaiveBaseline(), fr)
    per_mode = {m: t.modes.count(m) for m in ("blobs", "mixed", "aruco")}
    return {"frames": len(fr), "flight_s": len(fr) / FRAME_RATE_HZ, "detected": t.detected, "frames_per_mode": per_mode,
            "cpu_total_ms": 1e3 * sum(t.ours_cpu), "baseline_cpu_total_ms": 1e3 * sum(t.naive_cpu),
            "cpu_max_ms": 1e3 * max(t.ours_cpu), "speedup": sum(t.naive_cpu) / max(sum(t.ours_cpu), 1e-12)}


def bench_replay_rss(n_frames: int, seed: int) -> dict[str, Any]:
    cam = boson640()
    with tempfile.TemporaryDirectory(prefix="tland-bench-") as tmp:
        rec = Path(tmp) / "rec"
        scn = make_scenario("range", seed)
        t0 = time.perf_counter()
        n = write_recording(scn, rec, cam, seed, max_frames=n_frames)
        t_write = time.perf_counter() - t0
        cmd = [sys.executable, "-m", "tland", "replay", str(rec), "--out", str(Path(tmp) / "est.csv"), "--json"]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        _, status, rusage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        out = proc.stdout.read() if proc.stdout else ""
        err = proc.stderr.read() if proc.stderr else ""
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            raise RuntimeError(f"tland replay failed ({proc.returncode}): {err.strip()[-500:]}")
        stats = json.loads(out.strip().splitlines()[-1])
    # the child's own VmHWM; ru_maxrss of a forked child also counts this (big) process's pages
    rss = stats.get("peak_rss_mb", rusage.ru_maxrss / 1024.0)
    return {"frames": n, "peak_rss_mb": rss, "ru_maxrss_mb": rusage.ru_maxrss / 1024.0, "replay_wall_s": wall,
            "write_s": t_write, "replay_measurements": stats.get("measurements")}


def main(argv: list[str]) -> int:
    ap = clikit.parser("tland bench perception", description=__doc__.split("\n\n")[0] + " "
                                 "Targets: blobs p50 <= 2 ms, mixed p50 <= 4 ms, >= 5x the naive baseline, replay RSS <= 250 MB.")
    ap.add_argument("--frames", type=clikit.positive_int, default=100, metavar="N", help="frames per mode")
    ap.add_argument("--replay-frames", type=clikit.nonneg_int, default=300, metavar="N",
                    help="frames in the replay RSS recording (0 = skip)")
    ap.add_argument("--seed", type=int, default=0, help="seed of the rendered frames")
    ap.add_argument("--threads", type=clikit.positive_int, default=1, metavar="N",
                    help="OpenCV threads (1: single thread)")
    clikit.add_json(ap, "the figures")
    args = ap.parse_args(argv)
    with clikit.JsonOutput(args.json) as out:
        return _main_body(args, out)


def _main_body(args: argparse.Namespace, out: clikit.JsonOutput) -> int:
    cv2.setNumThreads(args.threads)
    modes = bench_modes(args.frames, args.seed)
    print(f"perception per frame (detector + IMU estimator), 640x512, {args.frames} frames per mode, "
          f"{args.threads} OpenCV thread(s), {os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.1f}")
    print(f"{'mode':8s}{'height':>8s}{'detected':>10s}{'p50 ms':>9s}{'p99 ms':>9s}"
          f"{'naive-lin p50':>15s}{'p99':>7s}{'speedup':>9s}{'naive-cam p50':>15s}{'p99':>7s}{'speedup':>9s}")
    for m, r in modes.items():
        print(f"{m:8s}{r['height_m']:7.1f}m{r['detected']:6d}/{r['frames']:<3d}{r['p50_ms']:9.2f}{r['p99_ms']:9.2f}"
              f"{r['baseline_p50_ms']:15.2f}{r['baseline_p99_ms']:7.2f}{r['speedup_p50']:8.1f}x"
              f"{r['baseline_camera_agc_p50_ms']:15.2f}{r['baseline_camera_agc_p99_ms']:7.2f}{r['speedup_camera_agc_p50']:8.1f}x")
    print("CPU time of the same frames (this thread only: what the work costs without the other processes on the machine)")
    print(f"{'mode':8s}{'cpu p50 ms':>12s}{'cpu p99 ms':>12s}{'naive-lin cpu p50':>19s}{'speedup':>9s}")
    for m, r in modes.items():
        print(f"{m:8s}{r['cpu_p50_ms']:12.2f}{r['cpu_p99_ms']:12.2f}{r['baseline_cpu_p50_ms']:19.2f}{r['speedup_cpu_p50']:8.1f}x")
    all_ours = sum((r.pop("_ours") for r in modes.values()), [])
    all_lin = sum((r.pop("_naive") for r in modes.values()), [])
    all_cam = sum((r.pop("_naive_cam") for r in modes.values()), [])
    overall = {"p50_ms": _pct(all_ours, 50), "mean_ms": 1e3 * float(np.mean(all_ours)),
               "baseline_linear_mean_ms": 1e3 * float(np.mean(all_lin)),
               "baseline_camera_agc_mean_ms": 1e3 * float(np.mean(all_cam))}
    overall["speedup_linear_mean"] = overall["baseline_linear_mean_ms"] / overall["mean_ms"]
    overall["speedup_camera_agc_mean"] = overall["baseline_camera_agc_mean_ms"] / overall["mean_ms"]
    print(f"all modes: tland mean {overall['mean_ms']:.2f} ms; naive mean {overall['baseline_linear_mean_ms']:.2f} ms "
          f"(linear AGC, {overall['speedup_linear_mean']:.1f}x), {overall['baseline_camera_agc_mean_ms']:.2f} ms "
          f"(camera AGC, {overall['speedup_camera_agc_mean']:.1f}x)")
    landing = bench_landing(args.seed)
    fpm = landing["frames_per_mode"]
    print(f"one landing ({landing['flight_s']:.1f} s of flight from {GuidanceConfig().takeoff_height_m:g} m at "
          f"{FRAME_RATE_HZ:g} Hz: {landing['frames']} frames, {fpm['blobs']} blobs / {fpm['mixed']} mixed / "
          f"{fpm['aruco']} aruco, {landing['detected']} fixes): tland {landing['cpu_total_ms']:.0f} ms CPU in all "
          f"(worst frame {landing['cpu_max_ms']:.1f} ms), naive-lin {landing['baseline_cpu_total_ms']:.0f} ms: "
          f"{landing['speedup']:.1f}x")
    result: dict[str, Any] = {"modes": modes, "overall": overall, "landing": landing,
                              "load_average": os.getloadavg()[0]}
    if args.replay_frames > 0:
        rss = bench_replay_rss(args.replay_frames, args.seed)
        result["replay"] = rss
        print(f"tland replay on {rss['frames']} frames: peak RSS {rss['peak_rss_mb']:.0f} MB (its VmHWM; ru_maxrss, which "
              f"also counts the forking bench, {rss['ru_maxrss_mb']:.0f} MB), {rss['replay_wall_s']:.1f} s wall "
              f"({rss['replay_measurements']} measurements)")
    t = {"blobs_p50_le_2ms": modes["blobs"]["p50_ms"] <= 2.0, "mixed_p50_le_4ms": modes["mixed"]["p50_ms"] <= 4.0,
         "blobs_cpu_p50_le_2ms": modes["blobs"]["cpu_p50_ms"] <= 2.0, "mixed_cpu_p50_le_4ms": modes["mixed"]["cpu_p50_ms"] <= 4.0,
         "speedup_ge_5x_linear_agc_landing": landing["speedup"] >= 5.0,
         "speedup_ge_5x_camera_agc_every_mode": all(r["speedup_camera_agc_p50"] >= 5.0 for r in modes.values())}
    if "replay" in result:
        t["replay_rss_le_250mb"] = result["replay"]["peak_rss_mb"] <= 250.0
    result["targets"] = t
    print("targets: " + ", ".join(f"{k} {'PASS' if v else 'FAIL'}" for k, v in t.items()))
    # not a target: the naive-lin baseline is cheap close to the pad, so per mode the speed-up there is smaller
    per_mode = {m: r["speedup_p50"] for m, r in modes.items()}
    result["speedup_linear_agc_per_mode"] = per_mode
    print("speed-up per mode against naive-lin at p50 (not a target; see the landing line): "
          + ", ".join(f"{m} {v:.1f}x" for m, v in per_mode.items())
          + f" ({sum(v >= 5.0 for v in per_mode.values())} of {len(per_mode)} modes >= 5x)")
    out.emit(result)
    return 0
