"""``tland experiment landing-mc``: Monte Carlo landings from 15 m with random wind, start offset,
yaw, heading offset and sensor biases per run (:func:`mc_draw`), on up to two worker processes."""

from __future__ import annotations

import dataclasses
import math
import multiprocessing
import sys
import time
from typing import Any

import numpy as np

from protocol.messages import PadInfo, default_pad_info, parse
from sim.closedloop import ClosedLoop, SimConfig, VisionKind
from protocol import clikit
from sim.experiments.common import command, finish, jsonable, make_out_dir, parser, progress, pyplot, table
from sim.experiments.common import parse as parse_cli
from sim.vehicle import ControllerParams, MulticopterParams, WindConfig


@dataclasses.dataclass(frozen=True)
class _McJob:
    index: int
    seed: int
    geometric: bool
    camera_json: str | None
    pad_json: str | None
    latency_s: float
    max_wind_mps: float
    max_gust_mps: float
    max_offset_m: float
    height_m: float
    vel_kp_per_s: float = 5.0
    vel_ki_per_s2: float = 3.0


def mc_draw(seed: int, index: int, max_wind_mps: float = 3.0, max_gust_mps: float = 1.0,
            max_offset_m: float = 3.0) -> dict[str, float]:
    """The random conditions of one Monte Carlo run (deterministic for seed and index)."""
    rng = np.random.default_rng([seed, index, 77])
    r = max_offset_m * math.sqrt(rng.random())
    ang = rng.uniform(-math.pi, math.pi)
    w = rng.uniform(0.0, max_wind_mps)
    wang = rng.uniform(-math.pi, math.pi)
    return {"x0_m": r * math.cos(ang), "y0_m": r * math.sin(ang), "yaw0_rad": rng.uniform(-math.pi, math.pi),
            "heading_offset_rad": rng.uniform(-math.pi, math.pi), "wind_n_mps": w * math.cos(wang),
            "wind_e_mps": w * math.sin(wang), "gust_mps": rng.uniform(0.0, max_gust_mps)}


def _mc_run(job: _McJob) -> dict[str, Any]:
    d = mc_draw(job.seed, job.index, job.max_wind_mps, job.max_gust_mps, job.max_offset_m)
    camera = None
    if job.camera_json is not None:
        from onboard.camera import CameraModel
        camera = CameraModel.from_json(job.camera_json)
    elif not job.geometric:
        from onboard.camera import boson640
        camera = boson640()
    pad = parse(PadInfo, job.pad_json) if job.pad_json is not None else default_pad_info()
    cfg = SimConfig(vision=VisionKind.GEOMETRIC if job.geometric else VisionKind.RENDERED, camera_latency_s=job.latency_s,
                    vehicle=MulticopterParams(wind=WindConfig(mean_north_mps=d["wind_n_mps"], mean_east_mps=d["wind_e_mps"],
                                                              gust_std_mps=d["gust_mps"]),
                                              local_heading_offset_rad=d["heading_offset_rad"],
                                              controller=ControllerParams(kp_vel_xy_per_s=job.vel_kp_per_s,
                                                                          ki_vel_xy_per_s2=job.vel_ki_per_s2)))
    loop = ClosedLoop(cfg, seed=job.seed * 100_003 + job.index, pad_info=pad, camera=camera,
                      start_position_m=(d["x0_m"], d["y0_m"], -job.height_m), start_yaw_rad=d["yaw0_rad"])
    loop.guidance.start_landing()
    res = loop.run(180.0)
    return {"index": job.index, **d, "landed": res.landed, "final_phase": res.final_phase.value,
            "failsafe_reason": res.failsafe_reason, "reason": res.reason, "touchdown_error_m": res.touchdown_error_m,
            "false_land_detection": res.false_land_detection, "max_wind_mps": res.max_wind_mps,
            "touchdown_xy_m": res.touchdown_xy_m, "on_pad": res.on_pad, "touchdown_speed_mps": res.touchdown_speed_mps,
            "sim_s": res.sim_duration_s, "wall_s": res.wall_s, "imu_bias_mps2": loop.imu.accel_bias_mps2.tolist(),
            "tilt_bias_deg": [math.degrees(loop.attitude.roll_bias_rad), math.degrees(loop.attitude.pitch_bias_rad)],
            "gate_rejections": res.counters.get("vision_rejected_gate", 0),
            "n_transitions": len(res.transitions)}


@command
def landing_mc_main(argv: list[str]) -> int:
    p = parser("landing-mc", "Monte Carlo landings from 15 m: random wind (mean up to 3 m/s at 10 m, gust std up "
                              "to 1 m/s: gusts up to about 5 m/s), start offsets up to 3 m, random yaw and heading "
                              "offset, random sensor biases per run.")
    p.add_argument("--runs", type=clikit.positive_int, default=200, metavar="N", help="number of landings")
    p.add_argument("--jobs", type=clikit.positive_int, default=2, metavar="N",
                   help="worker processes (default: %(default)s; at most 2 on this machine)")
    p.add_argument("--height-m", type=clikit.positive_float, default=15.0, metavar="M",
                   help="height each landing starts from, metres")
    p.add_argument("--max-wind-mps", type=clikit.nonneg_float, default=3.0, metavar="MPS",
                   help="largest mean wind at 10 m drawn, m/s")
    p.add_argument("--max-gust-mps", type=clikit.nonneg_float, default=1.0, metavar="MPS",
                   help="largest gust standard deviation at 10 m drawn, m/s")
    p.add_argument("--max-offset-m", type=clikit.nonneg_float, default=3.0, metavar="M",
                   help="largest horizontal start offset from the pad drawn, metres")
    p.add_argument("--vel-kp", type=clikit.positive_float, default=5.0,
                   help="autopilot stand-in horizontal velocity P gain, 1/s (default: %(default)s; PX4's default is 1.8)")
    p.add_argument("--vel-ki", type=clikit.nonneg_float, default=3.0,
                   help="autopilot stand-in horizontal velocity I gain, 1/s^2 (default: %(default)s; PX4's is 0.4)")
    args = parse_cli(p, argv)
    jobs = [_McJob(i, args.seed, args.geometric, str(args.camera) if args.camera else None,
                   args.pad.read_text() if args.pad else None, args.latency_s, args.max_wind_mps, args.max_gust_mps,
                   args.max_offset_m, args.height_m, args.vel_kp, args.vel_ki) for i in range(args.runs)]
    w0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    n_jobs = max(1, min(args.jobs, 2))
    if n_jobs == 1:
        for j in jobs:
            results.append(_mc_run(j))
            progress(len(results), len(jobs), "landings")
    else:
        ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        with ctx.Pool(n_jobs) as pool:
            for r in pool.imap_unordered(_mc_run, jobs):
                results.append(r)
                progress(len(results), len(jobs), "landings")
    wall = time.perf_counter() - w0
    results.sort(key=lambda r: r["index"])
    landed = [r for r in results if r["landed"]]
    errs = np.array([r["touchdown_error_m"] for r in results if r["touchdown_error_m"] is not None])
    off_pad = sum(1 for r in results if r["on_pad"] is False)
    undeclared = [r for r in results if not r["landed"] and r["final_phase"] != "failsafe"]
    false_lands = sum(1 for r in results if r["false_land_detection"])
    failsafes: dict[str, int] = {}
    for r in results:
        if r["final_phase"] == "failsafe":
            failsafes[r["failsafe_reason"] or "?"] = failsafes.get(r["failsafe_reason"] or "?", 0) + 1
    pct = (lambda q: float(np.percentile(errs, q)) if errs.size else math.nan)
    m = {
        "runs": len(results), "landed": len(landed), "failsafe": failsafes, "undeclared_endings": len(undeclared),
        "false_land_detections": false_lands,
        "max_wind_mps": float(max(r["max_wind_mps"] for r in results)) if results else math.nan,
        "max_wind_p50_mps": float(np.median([r["max_wind_mps"] for r in results])) if results else math.nan,
        "touchdowns": int(errs.size), "off_pad": off_pad,
        "error_p50_m": pct(50), "error_p95_m": pct(95), "error_p99_m": pct(99),
        "error_max_m": float(errs.max()) if errs.size else math.nan,
        "error_mean_m": float(errs.mean()) if errs.size else math.nan,
        "touchdown_speed_max_mps": float(max((r["touchdown_speed_mps"] or 0.0) for r in results)) if results else math.nan,
        "sim_s_mean": float(np.mean([r["sim_s"] for r in results])) if results else math.nan,
        "wall_s_per_run_mean": float(np.mean([r["wall_s"] for r in results])) if results else math.nan,
        "wall_s_total": wall, "jobs": n_jobs, "vel_kp_per_s": args.vel_kp, "vel_ki_per_s2": args.vel_ki,
    }
    make_out_dir(args)
    (args.out / "runs.json").write_text(clikit.dumps(results, default=jsonable, indent=1) + "\n")
    plt = pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(11, 5))
    if errs.size:
        ax[0].hist(100 * errs, bins=np.linspace(0.0, max(5.5, 105 * float(errs.max())), 31))
        ax[0].axvline(5.0, color="r", ls="--", label="5 cm")
        ax[0].set_xlabel("touchdown error [cm]")
        ax[0].set_ylabel("runs [count]")
        ax[0].yaxis.get_major_locator().set_params(integer=True)
        ax[0].legend()
        xy = np.array([r["touchdown_xy_m"] for r in results if r["touchdown_xy_m"] is not None])
        ax[1].plot(100 * xy[:, 1], 100 * xy[:, 0], "C0.", ms=4)
        ax[1].add_patch(plt.Circle((0, 0), 5.0, fill=False, color="r", ls="--"))
        ax[1].set_aspect("equal")
        ax[1].set_xlabel("touchdown y (right) [cm]")
        ax[1].set_ylabel("touchdown x (pad north) [cm]")
    fig.suptitle(f"landing Monte Carlo, {len(results)} runs")
    fig.savefig(args.out / "landing_mc.png", dpi=90)
    plt.close(fig)
    rows = [
        ["touchdown error p50", f"{100 * m['error_p50_m']:.2f} cm", ""],
        ["touchdown error p95", f"{100 * m['error_p95_m']:.2f} cm", ""],
        ["touchdown error p99", f"{100 * m['error_p99_m']:.2f} cm", "<= 5 cm"],
        ["touchdown error max", f"{100 * m['error_max_m']:.2f} cm", "<= 10 cm"],
        ["touchdowns off the pad", off_pad, "0"],
        ["landed / runs", f"{len(landed)} / {len(results)}", ""],
        ["declared failsafes", sum(failsafes.values()), "(each with its reason)"],
        ["runs ending neither landed nor in failsafe", len(undeclared), "0"],
        ["land detected while still in the air", false_lands, "0"],
        ["max touchdown speed", f"{m['touchdown_speed_max_mps']:.2f} m/s", ""],
        ["peak wind met per run: median / max", f"{m['max_wind_p50_mps']:.1f} / {m['max_wind_mps']:.1f} m/s", ""],
        ["mean flight / wall per run", f"{m['sim_s_mean']:.1f} s / {m['wall_s_per_run_mean']:.1f} s", ""],
    ]
    text = table(f"landing-mc: {len(results)} landings from {args.height_m:.0f} m (paper: 10 indoor flights from "
                  f"2-5 m, all 'close to the centre', no figure)", ["figure", "value", "target"], rows)
    if failsafes:
        text += "\n\nfailsafes: " + "; ".join(f"{k}: {v}" for k, v in failsafes.items())
    text += f"\nwall {wall:.0f} s with {n_jobs} processes"
    return finish(args, "landing-mc", m, text)
