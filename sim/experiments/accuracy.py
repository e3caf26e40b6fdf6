"""The paper's accuracy flights, closed loop: the stepwise takeoff of Fig. 10a (PnP vs IMU-aided
vs EKF by height), the 8 m circle with yaw through 360 deg of Fig. 10b, and the 30 s hover at
0.5-2 m of Table 2. See :mod:`sim.experiments` for the noise model.

    tland experiment step-takeoff      Fig. 10a: 1 m steps every 3 s to 9 m, PnP vs IMU vs EKF
    tland experiment circle            Fig. 10b: circle at 8 m with yaw through 360 deg
    tland experiment hover-mocap       Table 2: 30 s hover at 0.5-2 m
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from onboard.estimate.ekf import EkfOutput
from onboard.estimate.ekf_math import wrap_pi
from onboard.guidance import GuidanceOutput
from sim.closedloop import ClosedLoop
from sim.experiments.common import (
    ERR_HEADER,
    PAPER_CIRCLE,
    PAPER_TABLE2,
    ekf_valid,
    error_rows,
    estimate_errors,
    command,
    finish,
    make_out_dir,
    metres,
    new_loop,
    parse,
    parser,
    plot_estimates,
    progress,
    pyplot,
    scripted_setpoint,
    sim_config,
    table,
    yaw_err_deg,
)
from protocol import clikit
from sim.report import save
from sim.vehicle import AttitudeSample, MulticopterParams, WindConfig


# -- step-takeoff (Fig. 10a) ------------------------------------------------------------------------

@command
def step_takeoff_main(argv: list[str]) -> int:
    p = parser("step-takeoff", "Closed-loop stepwise takeoff (paper Fig. 10a): from the pad in 1 m steps every "
                                "3 s to 9 m, then a landing; PnP (logged on the same frames) vs IMU-aided vs EKF.")
    p.add_argument("--step-m", type=clikit.positive_float, default=1.0, metavar="M", help="height of each step, metres")
    p.add_argument("--step-s", type=clikit.positive_float, default=3.0, metavar="S",
                   help="time at each step, simulated seconds")
    p.add_argument("--max-m", type=clikit.positive_float, default=9.0, metavar="M",
                   help="top height, metres, before the landing")
    args = parse(p, argv)
    cfg = sim_config(args, vehicle=MulticopterParams(wind=WindConfig(mean_north_mps=1.0, gust_std_mps=0.3)))
    loop = new_loop(args, cfg, shadow=True)
    w0 = time.perf_counter()
    # on the pad until the estimate is up
    loop.run(1.0, until=lambda l: False)
    h = 0.0
    n_steps = int(round(args.max_m / args.step_m))
    for i in range(n_steps):
        h += args.step_m
        loop.guidance.start_takeoff(target_height_m=h)
        loop.run(args.step_s, until=lambda l: False)
        progress(i + 1, n_steps + 1, f"step to {h:.0f} m")
    loop.guidance.start_landing()
    res = loop.run(90.0)
    progress(n_steps + 1, n_steps + 1, "landed" if res.landed else res.final_phase.value)
    wall = time.perf_counter() - w0
    # errors by height band
    a = loop.trace.arrays()
    bands = [(lo, lo + 1.0) for lo in range(0, int(math.ceil(args.max_m)))]
    rows = []
    band_metrics = []
    for lo, hi in bands:
        row: list[Any] = [f"{lo:.0f}-{hi:.0f} m"]
        entry: dict[str, Any] = {"band_m": [lo, hi]}
        for key, tk, pk, tpk, yk, tyk in (("pnp", "shadow_t_s", "shadow_p", "shadow_truth_p", "shadow_yaw", "shadow_truth_yaw"),
                                          ("imu", "meas_t_s", "meas_p", "meas_truth_p", "meas_yaw", "meas_truth_yaw")):
            if len(a[tk]) == 0:
                row += ["-", "-"]
                continue
            hh = -a[tpk][:, 2]
            k = (hh >= lo) & (hh < hi)
            if key == "imu":
                k &= ~a["meas_outlier"]
            if not k.any():
                row += ["-", "-"]
                continue
            e = np.linalg.norm(a[pk][k] - a[tpk][k], axis=1)
            y = yaw_err_deg(a[yk][k], a[tyk][k])
            row += [float(e.mean()), float(y.mean())]
            entry[key] = {"pos_mean_m": float(e.mean()), "yaw_mean_deg": float(y.mean()), "n": int(k.sum())}
        hh = -a["truth_p"][:, 2]
        k = (hh >= lo) & (hh < hi) & (a["blind_s"] < 1e5)
        if k.any():
            e = np.linalg.norm(a["est_p"][k] - a["truth_p"][k], axis=1)
            y = yaw_err_deg(a["est_yaw"][k], a["truth_yaw"][k])
            row += [float(e.mean()), float(y.mean())]
            entry["ekf"] = {"pos_mean_m": float(e.mean()), "yaw_mean_deg": float(y.mean())}
        else:
            row += ["-", "-"]
        rows.append(row)
        band_metrics.append(entry)
    hi_bands = [b for b in band_metrics if b["band_m"][0] >= 4 and "pnp" in b and "imu" in b]
    ratio = float(np.mean([b["pnp"]["pos_mean_m"] / max(b["imu"]["pos_mean_m"], 1e-9) for b in hi_bands])) if hi_bands else None
    make_out_dir(args)
    plot_estimates(loop, args.out / "step_takeoff.png", "step takeoff (Fig. 10a)")
    text = table("step takeoff: mean errors by true height (paper Fig. 10a: IMU-aided about 10x better than PnP "
                  "above 4 m, errors growing with height)",
                  ["height", "PnP |e| m", "PnP yaw deg", "IMU |e| m", "IMU yaw deg", "EKF |e| m", "EKF yaw deg"], rows)
    text += f"\n\nPnP / IMU-aided mean position error above 4 m: {ratio:.1f}x (paper: ~10x)" if ratio else ""
    text += (f"\nlanded: {res.landed}, touchdown error {metres(res.touchdown_error_m)}, wall {wall:.1f} s for "
             f"{res.sim_duration_s:.0f} s simulated")
    return finish(args, "step-takeoff", {"bands": band_metrics, "pnp_over_imu_above_4m": ratio,
                                          "result": res.to_dict(), "wall_s": wall}, text)


# -- circle (Fig. 10b) --------------------------------------------------------------------------------

@command
def circle_main(argv: list[str]) -> int:
    p = parser("circle", "Closed-loop circle at 8 m with the nose along the track, so yaw runs through 360 deg "
                          "(paper Fig. 10b). The trajectory is tracked on the EKF estimate.")
    p.add_argument("--height-m", type=clikit.positive_float, default=8.0, metavar="M", help="circle height, metres")
    p.add_argument("--radius-m", type=clikit.positive_float, default=2.0, metavar="M", help="circle radius, metres")
    p.add_argument("--speed-mps", type=clikit.positive_float, default=0.6, metavar="MPS",
                   help="speed along the circle, m/s")
    p.add_argument("--laps", type=clikit.positive_float, default=1.1, metavar="N",
                   help="laps (default: %(default)s, so the yaw covers 360 deg)")
    args = parse(p, argv)
    cfg = sim_config(args, vehicle=MulticopterParams(wind=WindConfig(mean_north_mps=1.0, gust_std_mps=0.3)))
    loop = new_loop(args, cfg, start_position_m=(0.0, 0.0, -args.height_m))
    w0 = time.perf_counter()
    loop.guidance.hold_at(args.height_m)
    loop.run(5.0, until=lambda l: False)
    # fly out to the circle, then around it with the nose along the track
    R, V = args.radius_m, args.speed_mps
    omega = V / R
    t_start = loop.t_s
    lap_s = 2 * math.pi / omega
    t_out = 5.0

    def override(l: ClosedLoop, est: EkfOutput, att: AttitudeSample) -> GuidanceOutput:
        tau = l.t_s - t_start
        if tau < t_out:  # out to the start point (R, 0) facing +y (track direction)
            ref = np.array([R * tau / t_out, 0.0])
            v_ff = np.array([R / t_out, 0.0])
            yaw = math.pi / 2
        else:
            ang = omega * (tau - t_out)
            ref = R * np.array([math.cos(ang), math.sin(ang)])
            v_ff = V * np.array([-math.sin(ang), math.cos(ang)])
            yaw = ang + math.pi / 2
        v_xy = v_ff + 1.5 * (ref - est.position_m[:2])
        vz = -1.0 * (args.height_m - est.height_m)
        return scripted_setpoint(l, est, att, np.array([v_xy[0], v_xy[1], vz]), wrap_pi(yaw), "circle")

    loop.setpoint_override = override
    total = t_out + args.laps * lap_s
    n = 10
    for i in range(n):
        loop.run(total / n, until=lambda l: False)
        progress(i + 1, n, "circle")
    wall = time.perf_counter() - w0
    errs = estimate_errors(loop, t_start + t_out, t_start + total)
    a = loop.trace.arrays()
    k = a["t_s"] >= t_start + t_out
    yaw_span = float(np.degrees(np.ptp(np.unwrap(a["truth_yaw"][k])))) if k.any() else 0.0
    plt = pyplot()
    make_out_dir(args)
    fig, ax = plt.subplots(figsize=(6, 6))
    ok = ekf_valid(a)
    ax.plot(a["truth_p"][:, 1], a["truth_p"][:, 0], "k", label="truth")
    ax.plot(a["est_p"][ok, 1], a["est_p"][ok, 0], "C0--", lw=0.8, label="EKF (from its first fix)")
    if len(a["meas_t_s"]):
        ax.plot(a["meas_p"][:, 1], a["meas_p"][:, 0], "C1.", ms=2, label="perception")
    ax.set_xlabel("y (right) [m]")
    ax.set_ylabel("x (pad north) [m]")
    ax.set_aspect("equal")
    ax.legend()
    fig.tight_layout()
    save(fig, args.out / "circle_track.png", "circle: track from above", "Truth, the EKF and the perception's fixes "
         "in the pad frame.", dpi=90)
    plot_estimates(loop, args.out / "circle_errors.png", "circle (Fig. 10b)")
    rows = error_rows(errs)
    rows.append(["paper (IMU-aided, Fig. 10b)", "-", "-", "-", PAPER_CIRCLE["pos_mean_m"], PAPER_CIRCLE["pos_max_m"],
                 PAPER_CIRCLE["yaw_mean_deg"], PAPER_CIRCLE["yaw_max_deg"], 10.0])
    text = table(f"circle: {args.height_m:.0f} m high, radius {R:.1f} m, {V:.1f} m/s, yaw span {yaw_span:.0f} deg",
                  ERR_HEADER, rows)
    ok = "ekf" in errs and "perception" in errs and errs["ekf"]["pos_mean_m"] <= errs["perception"]["pos_mean_m"] \
        and errs["ekf"]["yaw_mean_deg"] <= errs["perception"]["yaw_mean_deg"]
    text += f"\n\nfused at least as good as perception-only (mean position and yaw): {ok}; wall {wall:.1f} s"
    return finish(args, "circle", {"errors": errs, "yaw_span_deg": yaw_span, "fused_not_worse": ok,
                                    "paper": PAPER_CIRCLE, "wall_s": wall}, text)


# -- hover-mocap (Table 2) ------------------------------------------------------------------------------

@command
def hover_mocap_main(argv: list[str]) -> int:
    p = parser("hover-mocap", "30 s hover close to the pad with the height varied between 0.5 and 2 m "
                               "(paper section 5.3, Table 2): mean absolute errors of PnP, IMU-aided and the EKF.")
    p.add_argument("--duration-s", type=clikit.positive_float, default=30.0, metavar="S",
                   help="hover time, simulated seconds, split over six heights")
    args = parse(p, argv)
    cfg = sim_config(args, vehicle=MulticopterParams(wind=WindConfig(mean_north_mps=0.5, gust_std_mps=0.2)))
    loop = new_loop(args, cfg, shadow=True, start_position_m=(0.0, 0.0, -1.0))
    w0 = time.perf_counter()
    loop.guidance.hold_at(1.0)
    loop.run(3.0, until=lambda l: False)
    t0 = loop.t_s
    heights = [2.0, 0.5, 1.5, 0.7, 2.0, 1.0]
    seg = args.duration_s / len(heights)
    for i, h in enumerate(heights):
        loop.guidance.hold_at(h)
        loop.run(seg, until=lambda l: False)
        progress(i + 1, len(heights), f"hover at {h:.1f} m")
    wall = time.perf_counter() - w0
    errs = estimate_errors(loop, t0, loop.t_s)
    make_out_dir(args)
    plot_estimates(loop, args.out / "hover_mocap.png", "hover 0.5-2 m (Table 2)")
    rows = error_rows(errs)
    for k, (ex, ey, ez, ey_deg) in PAPER_TABLE2.items():
        rows.append([f"paper {k} (Table 2, real flight)", ex, ey, ez, "-", "-", ey_deg, "-", 10.0])
    text = table(f"hover-mocap: {args.duration_s:.0f} s at 0.5-2 m, mean absolute errors", ERR_HEADER, rows)
    ok = "ekf" in errs and "perception" in errs and errs["ekf"]["pos_mean_m"] <= errs["perception"]["pos_mean_m"] \
        and errs["ekf"]["yaw_mean_deg"] <= errs["perception"]["yaw_mean_deg"]
    text += f"\n\nfused at least as good as perception-only (mean position and yaw): {ok}; EKF output at " \
            f"{errs.get('ekf', {}).get('rate_hz', 0):.0f} Hz; wall {wall:.1f} s"
    return finish(args, "hover-mocap", {"errors": errs, "fused_not_worse": ok, "paper_table2": PAPER_TABLE2,
                                         "wall_s": wall}, text)
