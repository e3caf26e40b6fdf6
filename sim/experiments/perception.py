"""``tland experiment perception``: the paper's perception experiments, open loop, side by side.

Each scenario (sim.scenarios) is rendered in memory and run through the onboard pipeline
(onboard.perception) with the stated, seeded sensor noise; errors are against the rendered truth.

    hover        mean absolute error per axis and yaw, IMU and PnP, beside paper Table 2
    step         error over height for PnP and IMU (paper Fig. 10a), PNG plot in --out
    circle       8 m circle with yaw through 360 deg: error norm mean/max, yaw mean/max (Fig. 10b)
    range        detection rate by height band (targets: >= 99 % up to 15 m, >= 90 % at 20 m),
                 wrong associations (a point farther from its marker's true projection than 4 px or a
                 quarter of the smallest marker's image size, whichever is larger)
    clutter      the same with 12 hot spots around the pad
    aruco-range  maximum ArUco detection height per plate size beside paper Table 1
    ffc          frozen frames during flat-field correction give no measurement
    pnp-bands    PnP's error against its own claimed sigma by height band (sim.experiments.pnp_bands)
    matrix       lenses 32/50/95 deg (95 deg with k1 = -0.3) x hot/cold x two pad geometries, each a
                 descent 20 -> 0.4 m with yaw through 360 deg: detection rate, wrong associations,
                 IMU and PnP error per cell beside the targets (sim.experiments.matrix)
    bias         the autopilot's roll/pitch error in short passes: descent from 20 m and take-over
                 at 12 m with 0.2 and 0.5 deg, learning off and on (sim.experiments.bias)

Horizontal error norms are the vision's own figures; z comes from the radar (fused with the
pattern scale), so the 3-D norm is printed beside them.
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from onboard.camera.model import CameraModel, boson640
from onboard.detect.detector import DetectorConfig
from onboard.estimate.measurement import EstimateMethod
from onboard.estimate.projection import project_pad_points
from onboard.perception import AttitudeBiasConfig, Perception, PerceptionResult
from protocol import clikit
from protocol.messages import PadInfo
from sim.experiments import common as PAPER
from sim.experiments.pnp_bands import exp_pnp_bands
from sim.report import captured_stdout, write_experiment_report
from sim.scenarios import (
    ARUCO_RANGE_SIZES_M,
    PAPER_ARUCO_RANGE_M,
    Sample,
    Scenario,
    SensorNoiseModel,
    frames,
    make_scenario,
)

WRONG_ASSOCIATION_PX = 4.0  # or a quarter of the smallest marker's image size, if larger
# the paper's figures, keyed as this experiment's rows
PAPER_TABLE2 = {"pnp": PAPER.PAPER_TABLE2["PnP"], "imu": PAPER.PAPER_TABLE2["IMU"]}
PAPER_CIRCLE = {"norm_mean_m": PAPER.PAPER_CIRCLE["pos_mean_m"], "norm_max_m": PAPER.PAPER_CIRCLE["pos_max_m"],
                "yaw_mean_deg": PAPER.PAPER_CIRCLE["yaw_mean_deg"], "yaw_max_deg": PAPER.PAPER_CIRCLE["yaw_max_deg"]}
EXPERIMENTS = ("hover", "step", "circle", "range", "clutter", "aruco-range", "ffc", "pnp-bands", "matrix", "bias")


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def miscalibrated(camera: CameraModel, seed: int) -> CameraModel:
    """The camera as it really is when ``camera`` is its calibration: focal length off by 0.3 %,
    principal point by 0.5 px, k1 by 0.005 and the mounting by 0.2 deg (one sigma each, seeded)."""
    rng = np.random.default_rng([seed, 23])
    K = camera.K.copy()
    K[0, 0] *= 1 + 0.003 * rng.standard_normal()
    K[1, 1] = K[0, 0] * (1 + 0.0005 * rng.standard_normal())
    K[0, 2] += 0.5 * rng.standard_normal()
    K[1, 2] += 0.5 * rng.standard_normal()
    dist = camera.dist.copy()
    dist[0] += 0.005 * rng.standard_normal()
    axis = rng.standard_normal(3)
    axis *= np.radians(0.2) / np.linalg.norm(axis)
    R, _ = cv2.Rodrigues(axis)
    return CameraModel(width_px=camera.width_px, height_px=camera.height_px, K=K, dist=dist, C_b_c=R @ camera.C_b_c,
                       r_b_c_m=camera.r_b_c_m, name=camera.name + "-true", pixel_pitch_m=camera.pixel_pitch_m)


# set by --calib-error: the camera the renderer uses differs from the calibration perception uses
RENDER_CAMERA: dict[str, CameraModel] = {}
# set by --no-attitude-bias
OPTIONS: dict[str, bool] = {}


def run(scn: Scenario, camera: CameraModel, methods: tuple[EstimateMethod, ...], seed: int,
        noise: SensorNoiseModel | None = None) -> list[dict[str, Any]]:
    """One row per frame: truth, sensors, and per method the result."""
    cfg = DetectorConfig(**scn.detector_overrides) if scn.detector_overrides else None
    bias = AttitudeBiasConfig(enabled=OPTIONS.get("attitude_bias", True))
    pipes = {m: Perception(camera, scn.pad_info, m, detector_config=cfg, attitude_bias=bias) for m in methods}
    rows: list[dict[str, Any]] = []
    render_camera = RENDER_CAMERA.get("true", camera)
    for s, img in frames(scn, render_camera, seed, noise):
        row: dict[str, Any] = {"t_s": s.t_s, "h_m": s.pose.height_m, "frozen": s.frozen, "pose": s.pose}
        for m, p in pipes.items():
            res = p.process(img, s.t_s, s.height_meas_m, s.roll_meas_rad, s.pitch_meas_rad, s.index)
            row[m.value] = _score(res, s, camera, scn.pad_info)
        rows.append(row)
    return rows


def _score(res: PerceptionResult, s: Sample, camera: CameraModel, pad_info: PadInfo) -> dict[str, Any]:
    out: dict[str, Any] = {"ok": res.measurement is not None, "repeated": res.repeated, "mode": res.detection.mode.value,
                           "reason": res.reason, "time_s": res.timings_s.get("total", math.nan)}
    det = res.detection
    if det.ok and det.n_points:
        p = s.pose
        true_cam = RENDER_CAMERA.get("true", camera)
        uv, front = project_pad_points(true_cam, det.world_points_m, p.position_m, p.roll_rad, p.pitch_rad, p.yaw_rad)
        d = np.hypot(*(uv - det.image_points_px).T) if np.all(front) else np.array([np.inf])
        out["assoc_err_px"] = float(np.max(d))
        # wrong = attributed to the wrong thing: farther from its marker than 4 px or a quarter of the
        # smallest marker's image size, whichever is larger (close up, 4 px is a mm)
        smallest_m = min(m.size_m for m in pad_info.markers)
        limit = max(WRONG_ASSOCIATION_PX, 0.25 * smallest_m * camera.focal_px / max(p.height_m, 0.1))
        out["wrong"] = bool(np.max(d) > limit)
    m = res.measurement
    if m is not None:
        e = m.position_m - s.pose.position_m
        out.update(ex=float(e[0]), ey=float(e[1]), ez=float(e[2]), eyaw=_wrap(m.yaw_rad - s.pose.yaw_rad))
    return out


def _errors(rows: list[dict[str, Any]], method: str, hmin: float = -1.0, hmax: float = 1e9) -> np.ndarray:
    e = [[r[method]["ex"], r[method]["ey"], r[method]["ez"], r[method]["eyaw"]] for r in rows
         if r[method]["ok"] and hmin <= r["h_m"] < hmax]
    return np.array(e).reshape(-1, 4)


def _mae(e: np.ndarray) -> dict[str, float]:
    if len(e) == 0:
        return {"n": 0}
    return {"n": len(e), "mae_x_m": float(np.mean(np.abs(e[:, 0]))), "mae_y_m": float(np.mean(np.abs(e[:, 1]))),
            "mae_z_m": float(np.mean(np.abs(e[:, 2]))), "mae_yaw_deg": float(np.degrees(np.mean(np.abs(e[:, 3])))),
            "horiz_mean_m": float(np.mean(np.hypot(e[:, 0], e[:, 1]))),
            "horiz_max_m": float(np.max(np.hypot(e[:, 0], e[:, 1]))),
            "norm3_mean_m": float(np.mean(np.linalg.norm(e[:, :3], axis=1))),
            "norm3_max_m": float(np.max(np.linalg.norm(e[:, :3], axis=1))),
            "yaw_max_deg": float(np.degrees(np.max(np.abs(e[:, 3]))))}


def _rate(rows: list[dict[str, Any]], method: str, hmin: float, hmax: float) -> tuple[float, int]:
    sel = [r for r in rows if hmin <= r["h_m"] < hmax and not r["frozen"]]
    if not sel:
        return math.nan, 0
    return float(np.mean([r[method]["ok"] for r in sel])), len(sel)


# ---- experiments -------------------------------------------------------------------------------
def exp_hover(camera: CameraModel, seed: int, out: Path | None) -> dict[str, Any]:
    scn = make_scenario("hover", seed)
    rows = run(scn, camera, (EstimateMethod.IMU, EstimateMethod.PNP), seed)
    res: dict[str, Any] = {"scenario": "hover", "frames": len(rows)}
    print(f"hover 0.5-2 m, {len(rows)} frames, noise: {SensorNoiseModel().describe()}")
    print(f"{'':14s}{'e_x m':>9s}{'e_y m':>9s}{'e_z m':>9s}{'e_yaw deg':>11s}{'detected':>10s}")
    for m in ("imu", "pnp"):
        s = _mae(_errors(rows, m))
        rate = float(np.mean([r[m]["ok"] for r in rows]))
        res[m] = {**s, "detection_rate": rate}
        if s["n"]:
            print(f"{'tland ' + m.upper():14s}{s['mae_x_m']:9.4f}{s['mae_y_m']:9.4f}{s['mae_z_m']:9.4f}{s['mae_yaw_deg']:11.3f}"
                  f"{100 * rate:9.1f}%")
        px = PAPER_TABLE2[m]
        print(f"{'paper ' + m.upper():14s}{px[0]:9.2f}{px[1]:9.2f}{px[2]:9.2f}{px[3]:11.2f}")
    i = res["imu"]
    res["targets"] = {"imu_mae_axis_le_0.01m": bool(i.get("n") and max(i["mae_x_m"], i["mae_y_m"], i["mae_z_m"]) <= 0.01),
                      "imu_mae_yaw_le_0.3deg": bool(i.get("n") and i["mae_yaw_deg"] <= 0.3)}
    return res


def exp_step(camera: CameraModel, seed: int, out: Path | None) -> dict[str, Any]:
    scn = make_scenario("step", seed)
    rows = run(scn, camera, (EstimateMethod.IMU, EstimateMethod.PNP), seed)
    res: dict[str, Any] = {"scenario": "step", "frames": len(rows), "by_height": []}
    print(f"step takeoff to 9 m and back, {len(rows)} frames (paper Fig. 10a)")
    print(f"{'height m':>9s}{'IMU horiz m':>13s}{'PnP horiz m':>13s}{'IMU yaw deg':>13s}{'PnP yaw deg':>13s}{'PnP/IMU':>9s}")
    for lvl in [0.3] + list(range(1, 10)):
        band = (lvl - 0.25, lvl + 0.25)
        a, b = _mae(_errors(rows, "imu", *band)), _mae(_errors(rows, "pnp", *band))
        if not a.get("n") or not b.get("n"):
            continue
        ratio = b["horiz_mean_m"] / max(a["horiz_mean_m"], 1e-9)
        res["by_height"].append({"height_m": lvl, "imu": a, "pnp": b})
        print(f"{lvl:9.1f}{a['horiz_mean_m']:13.4f}{b['horiz_mean_m']:13.4f}{a['mae_yaw_deg']:13.3f}{b['mae_yaw_deg']:13.3f}"
              f"{ratio:9.1f}")
    res["imu"] = _mae(_errors(rows, "imu"))
    res["pnp"] = _mae(_errors(rows, "pnp"))
    if out is not None:
        res["plot"] = str(_plot_step(rows, out))
        print(f"plot: {res['plot']}")
    return res


def _plot_step(rows: list[dict[str, Any]], out: Path) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    t = np.array([r["t_s"] for r in rows])
    h = np.array([r["h_m"] for r in rows])
    fig, ax = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    ax[0].plot(t, h, "k-")
    ax[0].set_ylabel("height (truth) [m]")
    for m, style in (("pnp", "r."), ("imu", "b.")):
        sel = [i for i, r in enumerate(rows) if r[m]["ok"]]
        tt = t[sel]
        ex = np.array([rows[i][m]["ex"] for i in sel])
        ey = np.array([rows[i][m]["ey"] for i in sel])
        ez = np.array([rows[i][m]["ez"] for i in sel])
        eyaw = np.degrees([rows[i][m]["eyaw"] for i in sel])
        ax[1].plot(tt, np.hypot(ex, ey), style, ms=3, label=m.upper())
        ax[2].plot(tt, np.abs(ez), style, ms=3, label=m.upper())
        ax[3].plot(tt, np.abs(eyaw), style, ms=3, label=m.upper())
    ax[1].set_ylabel("horizontal error [m]")
    ax[1].set_yscale("log")
    ax[2].set_ylabel("|z error| [m]")
    ax[2].set_yscale("log")
    ax[3].set_ylabel("|yaw error| [deg]")
    ax[3].set_yscale("log")
    ax[3].set_xlabel("simulated time [s]")
    for a in ax[1:]:
        a.legend(loc="upper right")
        a.grid(True, which="both", alpha=0.3)
    fig.suptitle("Step takeoff: PnP vs IMU-aided pose error over height (cf. paper Fig. 10a)")
    fig.tight_layout()
    path = out / "step_pnp_vs_imu.png"
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def exp_circle(camera: CameraModel, seed: int, out: Path | None) -> dict[str, Any]:
    scn = make_scenario("circle", seed)
    rows = [r for r in run(scn, camera, (EstimateMethod.IMU, EstimateMethod.PNP), seed) if r["t_s"] >= scn.eval_from_s]
    i, p = _mae(_errors(rows, "imu")), _mae(_errors(rows, "pnp"))
    rate = float(np.mean([r["imu"]["ok"] for r in rows]))
    yaw_cover = float(np.degrees(np.ptp(np.unwrap([r["pose"].yaw_rad for r in rows]))))
    print(f"circle at 8 m, r 1.5 m, yaw through {yaw_cover:.0f} deg, {len(rows)} frames, detected {100 * rate:.1f} %")
    print(f"{'':12s}{'horiz mean':>11s}{'horiz max':>11s}{'3-D mean':>10s}{'yaw mean':>10s}{'yaw max':>9s}")
    print(f"{'tland IMU':12s}{i['horiz_mean_m']:11.4f}{i['horiz_max_m']:11.4f}{i['norm3_mean_m']:10.4f}"
          f"{i['mae_yaw_deg']:10.3f}{i['yaw_max_deg']:9.3f}")
    if p.get("n"):
        print(f"{'tland PnP':12s}{p['horiz_mean_m']:11.4f}{p['horiz_max_m']:11.4f}{p['norm3_mean_m']:10.4f}"
              f"{p['mae_yaw_deg']:10.3f}{p['yaw_max_deg']:9.3f}")
    print(f"{'paper IMU':12s}{PAPER_CIRCLE['norm_mean_m']:11.2f}{'<' + str(PAPER_CIRCLE['norm_max_m']):>11s}{'':10s}"
          f"{PAPER_CIRCLE['yaw_mean_deg']:10.2f}{'<' + str(PAPER_CIRCLE['yaw_max_deg']):>9s}")
    return {"scenario": "circle", "frames": len(rows), "detection_rate": rate, "yaw_covered_deg": yaw_cover, "imu": i,
            "pnp": p, "paper": PAPER_CIRCLE,
            "targets": {"horiz_mean_le_0.08m": i["horiz_mean_m"] <= 0.08, "horiz_max_le_0.25m": i["horiz_max_m"] <= 0.25,
                        "yaw_mean_le_0.25deg": i["mae_yaw_deg"] <= 0.25, "yaw_max_le_1.5deg": i["yaw_max_deg"] <= 1.5}}


def exp_range(camera: CameraModel, seed: int, out: Path | None, name: str = "range", runs: int = 1) -> dict[str, Any]:
    rows: list[dict[str, Any]] = []
    for k in range(runs):  # each run: its own seed (trajectory phase, clutter layout, sensor noise)
        scn = make_scenario(name, seed + k)
        rows += run(scn, camera, (EstimateMethod.IMU,), seed + k)
    bands = [(0.8, 4.0), (4.0, 8.0), (8.0, 12.0), (12.0, 15.0), (15.0, 19.0), (19.0, 21.0), (21.0, 25.0)]
    print(f"{name}: climb 0.8-25 m, {runs} run(s), {len(rows)} frames"
          f"{', ' + str(len(scn.clutter)) + ' hot spots per run' if scn.clutter else ''}")
    print(f"{'height band m':>15s}{'frames':>8s}{'detected':>10s}{'wrong assoc':>13s}{'horiz MAE m':>13s}")
    res: dict[str, Any] = {"scenario": name, "runs": runs, "frames": len(rows), "bands": []}
    for lo, hi in bands:
        rate, n = _rate(rows, "imu", lo, hi)
        sel = [r for r in rows if lo <= r["h_m"] < hi]
        wrong = sum(1 for r in sel if r["imu"].get("wrong"))
        e = _mae(_errors(rows, "imu", lo, hi))
        res["bands"].append({"lo_m": lo, "hi_m": hi, "frames": n, "detection_rate": rate, "wrong": wrong,
                             "horiz_mean_m": e.get("horiz_mean_m")})
        print(f"{lo:7.1f}-{hi:<7.1f}{n:8d}{100 * rate:9.1f}%{wrong:13d}{e.get('horiz_mean_m', float('nan')):13.4f}")
    up15, n15 = _rate(rows, "imu", 0.0, 15.0)
    at20, n20 = _rate(rows, "imu", 19.0, 21.0)
    n_ok = sum(1 for r in rows if "wrong" in r["imu"])
    wrong_all = sum(1 for r in rows if r["imu"].get("wrong"))
    wrong_rate = wrong_all / max(1, len(rows))
    print(f"detected up to 15 m: {100 * up15:.1f} % (target >= 99 %), at 19-21 m: {100 * at20:.1f} % (target >= 90 %), "
          f"wrong associations: {wrong_all} of {len(rows)} frames = {100 * wrong_rate:.2f} % (target <= 0.1 %)")
    res.update(detected_up_to_15m=up15, detected_at_20m=at20, wrong_associations=wrong_all, associated_frames=n_ok,
               wrong_association_rate=wrong_rate,
               targets={"up_to_15m_ge_99pct": up15 >= 0.99, "at_20m_ge_90pct": at20 >= 0.90,
                        "wrong_le_0.1pct": wrong_rate <= 0.001})
    return res


def exp_aruco_range(camera: CameraModel, seed: int, out: Path | None) -> dict[str, Any]:
    print("ArUco plate alone, maximum detection height (highest 0.5 m band with >= 50 % detected, all lower bands too)")
    print(f"{'marker':>8s}{'tland m':>9s}{'px/side there':>15s}{'paper Table 1':>15s}")
    res: dict[str, Any] = {"scenario": "aruco-range", "sizes": []}
    for size in ARUCO_RANGE_SIZES_M:
        scn = make_scenario("aruco-range", seed, aruco_size_m=size)
        rows = run(scn, camera, (EstimateMethod.IMU,), seed)
        top = 0.0
        h = 0.75
        while h < rows[-1]["h_m"]:
            rate, n = _rate(rows, "imu", h, h + 0.5)
            if n == 0 or rate < 0.5:
                break
            top = h + 0.5
            h += 0.5
        px = size * camera.focal_px / top if top > 0 else float("nan")
        lo, hi = PAPER_ARUCO_RANGE_M[size]
        res["sizes"].append({"size_m": size, "max_height_m": top, "px_per_side": px, "paper_m": [lo, hi]})
        print(f"{100 * size:6.0f}cm{top:9.1f}{px:15.1f}{f'{lo:g}-{hi:g} m':>15s}")
    return res


def exp_ffc(camera: CameraModel, seed: int, out: Path | None) -> dict[str, Any]:
    scn = make_scenario("ffc", seed)
    rows = run(scn, camera, (EstimateMethod.IMU,), seed)
    frozen = [r for r in rows if r["frozen"]]
    flagged = sum(1 for r in frozen if r["imu"]["repeated"])
    meas_frozen = sum(1 for r in frozen if r["imu"]["ok"])
    false_flag = sum(1 for r in rows if not r["frozen"] and r["imu"]["repeated"])
    rate = float(np.mean([r["imu"]["ok"] for r in rows if not r["frozen"]]))
    print(f"ffc: {len(rows)} frames, {len(frozen)} frozen (2 x 0.5 s of flat-field correction)")
    print(f"  frozen frames flagged as repeated: {flagged} of {len(frozen)}; measurements made from frozen frames: "
          f"{meas_frozen} (target 0); fresh frames wrongly flagged: {false_flag}; detected on fresh frames: {100 * rate:.1f} %")
    return {"scenario": "ffc", "frames": len(rows), "frozen": len(frozen), "flagged": flagged,
            "measurements_from_frozen": meas_frozen, "fresh_flagged": false_flag, "fresh_detection_rate": rate}


def _matrix(seed: int, frames_per_cell: int) -> dict[str, Any]:
    from sim.experiments.matrix import exp_matrix  # it runs its cells through run() above

    if "true" in RENDER_CAMERA:
        print("matrix: --calib-error does not apply (each cell has its own lens)")
    saved = RENDER_CAMERA.pop("true", None)
    try:
        return exp_matrix(seed, frames_per_cell)
    finally:
        if saved is not None:
            RENDER_CAMERA["true"] = saved


def _bias(camera: CameraModel, seed: int, runs: int) -> dict[str, Any]:
    from sim.experiments.bias import exp_bias

    return exp_bias(camera, seed, runs)


def perception_main(argv: list[str]) -> int:
    ap = clikit.parser("tland experiment perception",
                                 description="Open-loop perception experiments vs the paper (hover = Table 2, step = "
                                             "Fig. 10a, circle = Fig. 10b, range/clutter = detection range, aruco-range "
                                             "= Table 1, ffc = frozen frames) and beyond it (pnp-bands = PnP's error vs "
                                             "its claimed sigma by height; matrix = lenses 32/50/95 deg (95 deg with "
                                             "k1 = -0.3) x hot/cold polarity x the paper's pad and a 15 cm-plate pad, "
                                             "descents 20 -> 0.4 m through a full yaw turn: detection, wrong "
                                             "associations, IMU/PnP/yaw error per cell vs the targets (0 wrong, IMU "
                                             "<= 1 cm below 2 m); bias = the attitude error in a descent from 20 m and "
                                             "a take-over at 12 m, 0.2/0.5 deg, learning off/on: error at 8 m, 2 m and "
                                             "touchdown, and why 8 m is hard). Noise: " + SensorNoiseModel().describe())
    ap.add_argument("--scenario", required=True, choices=EXPERIMENTS + ("all",),
                    help="which experiment; 'all' runs every one (matrix and bias take about a minute each)")
    ap.add_argument("--seed", type=int, default=0, help="seed of every random generator")
    ap.add_argument("--camera", type=Path, metavar="FILE", help="camera JSON (default: Boson 640, 8.7 mm lens)")
    ap.add_argument("--out", type=Path, default=clikit.default_out("experiments", "perception"), metavar="DIR",
                    help="directory for the plots and perception_SCENARIO.json, printed at start")
    ap.add_argument("--runs", type=clikit.positive_int, default=None, metavar="N",
                    help="range/clutter (default 1), bias (default 3): independent runs (seeds seed, seed+1, ...)")
    ap.add_argument("--frames", type=clikit.positive_int, default=300, metavar="N",
                    help="matrix: frames per cell (one descent each)")
    ap.add_argument("--calib-error", action="store_true",
                    help="render with a camera that differs from the calibration (f 0.3 %%, c 0.5 px, k1 0.005, "
                         "mounting 0.2 deg, one sigma, seeded): what a real calibration leaves")
    ap.add_argument("--no-attitude-bias", action="store_true",
                    help="do not learn the autopilot's roll/pitch error from PnP (onboard.estimate.attitude_bias); "
                         "the bias scenario runs both ways regardless")
    clikit.add_json(ap, "the results")
    args = ap.parse_args(argv)
    try:
        camera = CameraModel.from_json(args.camera) if args.camera else boson640()
    except ValueError as exc:
        print(f"tland experiment perception: {exc}", file=sys.stderr)
        return 2
    with clikit.JsonOutput(args.json) as out:
        clikit.announce(ap.prog, "plots and results", args.out)
        started_s = time.time()
        with captured_stdout() as printed:
            payload = _run(args, camera)
        page = write_experiment_report(args.out, f"tland experiment perception --scenario {args.scenario}",
                                       printed.getvalue(), since_s=started_s - 1.0)
        print(f"wrote {page}")
        out.emit(payload, default=float)
    return 0


def _run(args, camera: CameraModel) -> Any:
    table = {"hover": exp_hover, "step": exp_step, "circle": exp_circle,
             "range": lambda c, s, o: exp_range(c, s, o, "range", args.runs or 1),
             "clutter": lambda c, s, o: exp_range(c, s, o, "clutter", args.runs or 1), "aruco-range": exp_aruco_range,
             "ffc": exp_ffc, "pnp-bands": lambda c, s, o: exp_pnp_bands(c, s),
             "matrix": lambda c, s, o: _matrix(s, args.frames), "bias": lambda c, s, o: _bias(c, s, args.runs or 3)}
    OPTIONS["attitude_bias"] = not args.no_attitude_bias
    if args.no_attitude_bias:
        print("attitude bias learning off (the paper's IMU method as is)")
    if args.calib_error:
        RENDER_CAMERA["true"] = miscalibrated(camera, args.seed)
        print(f"calibration error: rendering with {RENDER_CAMERA['true']!r}, perception uses {camera!r}")
    names = EXPERIMENTS if args.scenario == "all" else (args.scenario,)
    results: dict[str, Any] = {}
    args.out.mkdir(parents=True, exist_ok=True)
    for n in names:
        results[n] = table[n](camera, args.seed, args.out)
        print()
    payload = results[names[0]] if len(names) == 1 else results
    path = args.out / f"perception_{args.scenario}.json"
    path.write_text(clikit.dumps(payload, default=float, indent=2))
    print(f"wrote {path}")
    return payload


__all__ = ["perception_main", "run"]
