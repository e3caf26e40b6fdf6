"""``tland experiment takeoff-landing``: from the pad to 15 m (centred, <= 1 m/s), a hover, and back
down onto the centre, in wind and with a heading offset between the autopilot's frame and the pad's."""

from __future__ import annotations

import math
import time

import numpy as np

from onboard.guidance import GuidancePhase
from protocol import clikit
from sim.experiments.common import (
    command,
    finish,
    make_out_dir,
    new_loop,
    parse,
    parser,
    plot_estimates,
    progress,
    sim_config,
    table,
)
from sim.vehicle import MulticopterParams, WindConfig


@command
def takeoff_landing_main(argv: list[str]) -> int:
    p = parser("takeoff-landing", "From the pad to 15 m (centred, <= 1 m/s), hover, and back down onto the centre.")
    p.add_argument("--height-m", type=clikit.positive_float, default=15.0, metavar="M", help="takeoff height, metres")
    p.add_argument("--wind-mps", type=clikit.nonneg_float, default=2.0, metavar="MPS",
                   help="mean wind at 10 m, m/s (default: %(default)s)")
    p.add_argument("--gust-mps", type=clikit.nonneg_float, default=0.5, metavar="MPS",
                   help="gust standard deviation at 10 m, m/s (default: %(default)s)")
    p.add_argument("--blind-liftoff-m", type=clikit.nonneg_float, default=0.0, metavar="M",
                   help="lift off without a fix up to this height, metres (for lenses that cannot see the pad from "
                        "the ground)")
    args = parse(p, argv)
    cfg = sim_config(args, vehicle=MulticopterParams(
        wind=WindConfig(mean_north_mps=args.wind_mps * 0.8, mean_east_mps=args.wind_mps * 0.6, gust_std_mps=args.gust_mps),
        local_heading_offset_rad=0.6))
    cfg = cfg.replace(guidance=cfg.guidance.replace(takeoff_height_m=args.height_m,
                                                    blind_liftoff_height_m=args.blind_liftoff_m))
    loop = new_loop(args, cfg)
    w0 = time.perf_counter()
    loop.guidance.start_takeoff()
    r1 = loop.run(60.0, until=lambda l: l.guidance.phase is GuidancePhase.HANDOVER)
    progress(1, 3, "takeoff")
    a = loop.trace.arrays()
    air = -a["truth_p"][:, 2] > cfg.vehicle.gear_height_m + 0.02
    takeoff_dev = float(np.max(np.linalg.norm(a["truth_p"][air, :2], axis=1))) if air.any() else math.nan
    takeoff_s = r1.sim_duration_s
    max_climb = float(np.max(-a["truth_v"][:, 2]))
    max_climb_sp = float(np.max(-a["sp_pad"][:, 2]))
    loop.run(5.0, until=lambda l: False)
    progress(2, 3, "hover")
    t_land0 = loop.t_s
    wall_land0 = time.perf_counter()
    loop.guidance.start_landing()
    res = loop.run(120.0)
    wall_land = time.perf_counter() - wall_land0
    progress(3, 3, "landed" if res.landed else res.final_phase.value)
    wall = time.perf_counter() - w0
    a = loop.trace.arrays()
    k = a["t_s"] >= t_land0
    max_descent = float(np.max(a["truth_v"][k, 2]))
    max_descent_sp = float(np.max(a["sp_pad"][k, 2]))
    make_out_dir(args)
    plot_estimates(loop, args.out / "takeoff_landing.png", "takeoff to 15 m and landing")
    phases: dict[str, float] = {}
    tr = res.transitions
    for i, t in enumerate(tr):
        t_next = tr[i + 1]["t_s"] if i + 1 < len(tr) else res.sim_duration_s
        phases[t["to"]] = phases.get(t["to"], 0.0) + (t_next - t["t_s"])
    rows = [
        ["takeoff: max horizontal deviation (truth)", f"{100 * takeoff_dev:.1f} cm", "<= 10 cm", takeoff_dev <= 0.10],
        ["takeoff: max climb rate commanded / true", f"{max_climb_sp:.2f} / {max_climb:.2f} m/s", "<= 1 m/s commanded",
         max_climb_sp <= 1.0 + 1e-9],
        ["landing: touchdown error", f"{100 * (res.touchdown_error_m or math.nan):.1f} cm", "<= 5 cm",
         (res.touchdown_error_m or 1.0) <= 0.05],
        ["landing: max descent rate commanded / true", f"{max_descent_sp:.2f} / {max_descent:.2f} m/s",
         "<= 1 m/s commanded", max_descent_sp <= 1.0 + 1e-9],
        ["landing: sim time / wall time", f"{res.sim_duration_s - t_land0:.1f} s / {wall_land:.1f} s",
         "wall <= 10 s per 60 s", wall_land <= 10.0 * max(res.sim_duration_s - t_land0, 1.0) / 60.0],
        ["whole flight: sim time / wall time", f"{res.sim_duration_s:.1f} s / {res.wall_s:.1f} s "
         f"({60.0 * res.wall_s / max(res.sim_duration_s, 1e-9):.1f} s wall per 60 s)", "<= 10 s per 60 s",
         60.0 * res.wall_s / max(res.sim_duration_s, 1e-9) <= 10.0],
        ["outcome", res.final_phase.value, "landed", res.landed],
    ]
    text = table(f"takeoff-landing: wind {args.wind_mps:.1f} m/s + gusts {args.gust_mps:.1f} m/s, "
                  f"heading offset 34 deg", ["figure", "value", "target", "met"], rows)
    text += "\n\nphase durations: " + ", ".join(f"{k} {v:.1f} s" for k, v in phases.items())
    return finish(args, "takeoff-landing", {
        "takeoff_max_dev_m": takeoff_dev, "takeoff_s": takeoff_s, "max_climb_mps": max_climb,
        "max_climb_sp_mps": max_climb_sp, "max_descent_sp_mps": max_descent_sp, "max_descent_mps": max_descent, "landing_sim_s": res.sim_duration_s - t_land0, "landing_wall_s": wall_land,
        "wall_s": wall, "wall_s_per_60s_flight": 60.0 * res.wall_s / max(res.sim_duration_s, 1e-9),
        "phase_s": phases, "result": res.to_dict()}, text)
