"""The paper's closed-loop flight experiments (section 5) and the Monte Carlo / fault campaigns.

Each ``*_main(argv)`` is a ``tland experiment NAME`` entry: it flies the lockstep closed loop
(:mod:`sim.closedloop`) through the real path (thermal renderer -> detector -> estimator -> EKF ->
guidance -> vehicle), prints a table (beside the paper's figures where the paper has them),
writes PNG plots and ``metrics.json`` into ``--out DIR``, and with ``--json`` prints one JSON
object as its last line. All accept ``--camera FILE`` (CameraModel JSON) and ``--pad FILE``
(PadInfo JSON), ``--seed`` and ``--geometric`` (truth + noise instead of rendering: fast, for
tests and cross-checks).

Noise model (every run; see sim.vehicle.sensors and sim.vehicle.multicopter): IMU 100 Hz with
accelerometer noise 0.03 m/s^2 and bias std 0.05 m/s^2 per axis, gyro noise 0.002 rad/s and bias
0.002 rad/s; autopilot roll/pitch offset up to 0.3 deg (random direction) plus 0.1 deg noise; radar
20 Hz, 2 cm + 1 %, 2 % dropouts; camera 10 Hz, 80 ms exposure-to-EKF latency; renderer NETD 50 mK
with fixed-pattern noise (sim.render); autopilot velocity estimate noise 1 cm/s plus a random-walk
bias up to 5 cm/s; wind mean + Gauss-Markov gusts with a 1/7 power-law profile (at 10 m).

    tland experiment step-takeoff      Fig. 10a: 1 m steps every 3 s to 9 m, PnP vs IMU vs EKF
    tland experiment circle            Fig. 10b: circle at 8 m with yaw through 360 deg
    tland experiment hover-mocap       Table 2: 30 s hover at 0.5-2 m
    tland experiment takeoff-landing   pad -> 15 m -> pad
    tland experiment landing-mc        Monte Carlo landings from 15 m (--runs N --seed S --jobs 2)
    tland experiment faults            not-ready pad, 3 s dropout, 20 % outliers, radar dropouts, frozen camera
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from onboard.estimate.ekf import EkfOutput
from onboard.estimate.ekf_math import rot_2d, wrap_pi
from onboard.estimate.measurement import EstimateMethod
from onboard.guidance import GuidanceOutput, GuidancePhase
from protocol.messages import PadInfo, default_pad_info, parse
from sim.closedloop import ClosedLoop, FirstOrderPadModel, RenderedVision, SimConfig, VisionKind
from sim.vehicle import AttitudeSample, ControllerParams, MulticopterParams, WindConfig

# Paper figures (section 5), for the side-by-side tables.
PAPER_TABLE2 = {"PnP": (0.05, 0.02, 0.01, 1.67), "IMU": (0.02, 0.03, 0.03, 0.59)}
PAPER_CIRCLE = {"pos_mean_m": 0.13, "pos_max_m": 0.4, "yaw_mean_deg": 0.35, "yaw_max_deg": 2.0}


# -- shared plumbing ------------------------------------------------------------------------------

def _parser(name: str, description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"tland experiment {name}", description=description,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--out", type=Path, default=Path("out") / "experiments" / name,
                   help="directory for metrics.json and the PNG plots (default: %(default)s)")
    p.add_argument("--json", action="store_true", help="print one JSON object with the metrics as the last line")
    p.add_argument("--camera", type=Path, help="camera model JSON (onboard.camera.CameraModel); default Boson 640 8.7 mm")
    p.add_argument("--pad", type=Path, help="pad geometry JSON (protocol PadInfo); default: the paper's pad")
    p.add_argument("--seed", type=int, default=1, help="seed of every random generator (default: %(default)s)")
    p.add_argument("--geometric", action="store_true",
                   help="truth + noise instead of rendering and detection (fast; not the target path)")
    p.add_argument("--latency-s", type=float, default=0.08, help="camera exposure-to-EKF latency (default: %(default)s)")
    return p


def _load(args: argparse.Namespace) -> tuple[Any, PadInfo]:
    camera = None
    if args.camera is not None:
        from onboard.camera import CameraModel
        camera = CameraModel.from_json(args.camera)
    pad = parse(PadInfo, args.pad.read_bytes()) if args.pad is not None else default_pad_info()
    if camera is None and not args.geometric:
        from onboard.camera import boson640
        camera = boson640()
    return camera, pad


def _config(args: argparse.Namespace, **changes: Any) -> SimConfig:
    cfg = SimConfig(vision=VisionKind.GEOMETRIC if args.geometric else VisionKind.RENDERED,
                    camera_latency_s=args.latency_s)
    return cfg.replace(**changes) if changes else cfg


def _progress(i: int, n: int, label: str = "") -> None:
    width = 30
    done = int(width * i / max(n, 1))
    sys.stderr.write(f"\r[{'#' * done}{'.' * (width - done)}] {i}/{n} {label}")
    if i >= n:
        sys.stderr.write("\n")
    sys.stderr.flush()


def _table(title: str, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def fmt(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.4g}" if abs(v) < 1e4 else f"{v:.3e}"
        return str(v)
    cells = [[fmt(v) for v in r] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(header)]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths))
    out = [title, line, "-" * len(line)]
    out += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in cells]
    return "\n".join(out)


def _finish(args: argparse.Namespace, name: str, metrics: dict[str, Any], text: str) -> int:
    args.out.mkdir(parents=True, exist_ok=True)
    metrics = {"experiment": name, "seed": args.seed, "vision": "geometric" if args.geometric else "rendered",
               **metrics}
    (args.out / "metrics.json").write_text(json.dumps(metrics, indent=2, default=_jsonable) + "\n")
    print(text)
    print(f"\nwrote {args.out / 'metrics.json'} and plots in {args.out}")
    if args.json:
        print(json.dumps(metrics, default=_jsonable))
    return 0


def _jsonable(o: Any) -> Any:
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    if dataclasses.is_dataclass(o):
        return dataclasses.asdict(o)  # type: ignore[arg-type]
    if hasattr(o, "value"):
        return o.value
    return str(o)


def _plt() -> Any:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _yaw_err_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi))


def _errors(loop: ClosedLoop, t_from_s: float = -math.inf, t_to_s: float = math.inf) -> dict[str, Any]:
    """Perception-only vs EKF errors over a window (EKF at every IMU step, fixes at exposure)."""
    a = loop.trace.arrays()
    m = (a["t_s"] >= t_from_s) & (a["t_s"] <= t_to_s) & np.isfinite(a["blind_s"]) & (a["blind_s"] < 1e5)
    out: dict[str, Any] = {}
    if m.any():
        d = a["est_p"][m] - a["truth_p"][m]
        out["ekf"] = _err_stats(d, _yaw_err_deg(a["est_yaw"][m], a["truth_yaw"][m]))
        dt = np.diff(a["t_s"][m])
        out["ekf"]["rate_hz"] = float(1.0 / np.median(dt)) if dt.size else 0.0
    if len(a["meas_t_s"]):
        mm = (a["meas_t_s"] >= t_from_s) & (a["meas_t_s"] <= t_to_s) & ~a["meas_outlier"]
        if mm.any():
            d = a["meas_p"][mm] - a["meas_truth_p"][mm]
            out["perception"] = _err_stats(d, _yaw_err_deg(a["meas_yaw"][mm], a["meas_truth_yaw"][mm]))
            span = max(float(a["meas_t_s"][mm][-1] - a["meas_t_s"][mm][0]), 1e-9)
            out["perception"]["rate_hz"] = float((mm.sum() - 1) / span)
    if len(a["shadow_t_s"]):
        ms = (a["shadow_t_s"] >= t_from_s) & (a["shadow_t_s"] <= t_to_s)
        if ms.any():
            d = a["shadow_p"][ms] - a["shadow_truth_p"][ms]
            out["pnp"] = _err_stats(d, _yaw_err_deg(a["shadow_yaw"][ms], a["shadow_truth_yaw"][ms]))
    return out


def _err_stats(d: np.ndarray, yaw_deg: np.ndarray) -> dict[str, float]:
    n = np.linalg.norm(d, axis=1)
    nh = np.linalg.norm(d[:, :2], axis=1)
    return {
        "n": int(len(n)),
        "mae_x_m": float(np.mean(np.abs(d[:, 0]))), "mae_y_m": float(np.mean(np.abs(d[:, 1]))),
        "mae_z_m": float(np.mean(np.abs(d[:, 2]))),
        "pos_mean_m": float(n.mean()), "pos_max_m": float(n.max()),
        "horiz_mean_m": float(nh.mean()), "horiz_max_m": float(nh.max()),
        "yaw_mean_deg": float(yaw_deg.mean()), "yaw_max_deg": float(yaw_deg.max()),
    }


def _heading_offset(est: EkfOutput, att: AttitudeSample) -> float:
    return wrap_pi(att.yaw_local_rad - est.yaw_rad)


def _scripted(loop: ClosedLoop, est: EkfOutput, att: AttitudeSample, v_pad: np.ndarray,
              yaw_pad_rad: float | None, reason: str) -> GuidanceOutput:
    """A setpoint computed in the pad frame, rotated into the local frame like the guidance does."""
    off = _heading_offset(est, att)
    v_loc = np.concatenate([rot_2d(off) @ v_pad[:2], [v_pad[2]]])
    return GuidanceOutput(t_s=loop.t_s, velocity_sp_local_ned_mps=v_loc,
                          yaw_sp_rad=None if yaw_pad_rad is None else wrap_pi(yaw_pad_rad + off),
                          yaw_rate_sp_rps=None, phase=GuidancePhase.HANDOVER, reason=reason, velocity_sp_pad_mps=v_pad)


def _plot_estimates(loop: ClosedLoop, path: Path, title: str) -> None:
    plt = _plt()
    a = loop.trace.arrays()
    fig, ax = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    ax[0].plot(a["t_s"], -a["truth_p"][:, 2], "k", label="truth height")
    ax[0].plot(a["t_s"], -a["est_p"][:, 2], "C0--", label="EKF")
    ax[0].set_ylabel("height m")
    ax[0].legend()
    ax[0].set_title(title)
    ok = np.isfinite(a["blind_s"]) & (a["blind_s"] < 1e5)
    ekf_e = np.linalg.norm(a["est_p"] - a["truth_p"], axis=1)
    ax[1].plot(a["t_s"][ok], ekf_e[ok], "C0", lw=0.8, label="EKF")
    if len(a["meas_t_s"]):
        me = np.linalg.norm(a["meas_p"] - a["meas_truth_p"], axis=1)
        ax[1].plot(a["meas_t_s"], me, "C1.", ms=2, label="perception (IMU-aided)")
    if len(a["shadow_t_s"]):
        se = np.linalg.norm(a["shadow_p"] - a["shadow_truth_p"], axis=1)
        ax[1].plot(a["shadow_t_s"], se, "C3.", ms=2, label="PnP")
    ax[1].set_ylabel("|position error| m")
    ax[1].set_yscale("log")
    ax[1].legend()
    hor = np.linalg.norm(a["truth_p"][:, :2], axis=1)
    ax[2].plot(a["t_s"], hor, "k", lw=0.8)
    ax[2].set_ylabel("true horizontal offset m")
    ax[3].plot(a["t_s"][ok], _yaw_err_deg(a["est_yaw"], a["truth_yaw"])[ok], "C0", lw=0.8, label="EKF")
    if len(a["meas_t_s"]):
        ax[3].plot(a["meas_t_s"], _yaw_err_deg(a["meas_yaw"], a["meas_truth_yaw"]), "C1.", ms=2, label="perception")
    if len(a["shadow_t_s"]):
        ax[3].plot(a["shadow_t_s"], _yaw_err_deg(a["shadow_yaw"], a["shadow_truth_yaw"]), "C3.", ms=2, label="PnP")
    ax[3].set_ylabel("|yaw error| deg")
    ax[3].set_xlabel("t s")
    ax[3].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def _error_rows(errs: dict[str, Any]) -> list[list[Any]]:
    rows = []
    for k in ("pnp", "perception", "ekf"):
        if k in errs:
            e = errs[k]
            label = {"pnp": "PnP (perception)", "perception": "IMU-aided (perception)", "ekf": "EKF fused"}[k]
            rows.append([label, e["mae_x_m"], e["mae_y_m"], e["mae_z_m"], e["pos_mean_m"], e["pos_max_m"],
                         e["yaw_mean_deg"], e["yaw_max_deg"], e.get("rate_hz", float("nan"))])
    return rows


ERR_HEADER = ["estimate", "e_x m", "e_y m", "e_z m", "|e| mean m", "|e| max m", "yaw mean deg", "yaw max deg", "rate Hz"]


def _new_loop(args: argparse.Namespace, cfg: SimConfig, *, seed: int | None = None, shadow: bool = False,
              **kw: Any) -> ClosedLoop:
    camera, pad = _load(args)
    return ClosedLoop(cfg, seed=args.seed if seed is None else seed, pad_info=pad, camera=camera,
                      shadow_method=EstimateMethod.PNP if shadow and not args.geometric else None, **kw)


# -- step-takeoff (Fig. 10a) ------------------------------------------------------------------------

def step_takeoff_main(argv: list[str]) -> int:
    p = _parser("step-takeoff", "Closed-loop stepwise takeoff (paper Fig. 10a): from the pad in 1 m steps every "
                                "3 s to 9 m, then a landing; PnP (logged on the same frames) vs IMU-aided vs EKF.")
    p.add_argument("--step-m", type=float, default=1.0)
    p.add_argument("--step-s", type=float, default=3.0)
    p.add_argument("--max-m", type=float, default=9.0)
    args = p.parse_args(argv)
    cfg = _config(args, vehicle=MulticopterParams(wind=WindConfig(mean_north_mps=1.0, gust_std_mps=0.3)))
    loop = _new_loop(args, cfg, shadow=True)
    w0 = time.perf_counter()
    # on the pad until the estimate is up
    loop.run(1.0, until=lambda l: False)
    h = 0.0
    n_steps = int(round(args.max_m / args.step_m))
    for i in range(n_steps):
        h += args.step_m
        loop.guidance.start_takeoff(target_height_m=h)
        loop.run(args.step_s, until=lambda l: False)
        _progress(i + 1, n_steps + 1, f"step to {h:.0f} m")
    loop.guidance.start_landing()
    res = loop.run(90.0)
    _progress(n_steps + 1, n_steps + 1, "landed" if res.landed else res.final_phase.value)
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
            y = _yaw_err_deg(a[yk][k], a[tyk][k])
            row += [float(e.mean()), float(y.mean())]
            entry[key] = {"pos_mean_m": float(e.mean()), "yaw_mean_deg": float(y.mean()), "n": int(k.sum())}
        hh = -a["truth_p"][:, 2]
        k = (hh >= lo) & (hh < hi) & (a["blind_s"] < 1e5)
        if k.any():
            e = np.linalg.norm(a["est_p"][k] - a["truth_p"][k], axis=1)
            y = _yaw_err_deg(a["est_yaw"][k], a["truth_yaw"][k])
            row += [float(e.mean()), float(y.mean())]
            entry["ekf"] = {"pos_mean_m": float(e.mean()), "yaw_mean_deg": float(y.mean())}
        else:
            row += ["-", "-"]
        rows.append(row)
        band_metrics.append(entry)
    hi_bands = [b for b in band_metrics if b["band_m"][0] >= 4 and "pnp" in b and "imu" in b]
    ratio = float(np.mean([b["pnp"]["pos_mean_m"] / max(b["imu"]["pos_mean_m"], 1e-9) for b in hi_bands])) if hi_bands else None
    _mk(args)
    _plot_estimates(loop, args.out / "step_takeoff.png", "step takeoff (Fig. 10a)")
    text = _table("step takeoff: mean errors by true height (paper Fig. 10a: IMU-aided about 10x better than PnP "
                  "above 4 m, errors growing with height)",
                  ["height", "PnP |e| m", "PnP yaw deg", "IMU |e| m", "IMU yaw deg", "EKF |e| m", "EKF yaw deg"], rows)
    text += f"\n\nPnP / IMU-aided mean position error above 4 m: {ratio:.1f}x (paper: ~10x)" if ratio else ""
    text += f"\nlanded: {res.landed}, touchdown error {res.touchdown_error_m}, wall {wall:.1f} s for {res.sim_duration_s:.0f} s"
    return _finish(args, "step-takeoff", {"bands": band_metrics, "pnp_over_imu_above_4m": ratio,
                                          "result": res.to_dict(), "wall_s": wall}, text)


def _mk(args: argparse.Namespace) -> bool:
    args.out.mkdir(parents=True, exist_ok=True)
    return True


# -- circle (Fig. 10b) --------------------------------------------------------------------------------

def circle_main(argv: list[str]) -> int:
    p = _parser("circle", "Closed-loop circle at 8 m with the nose along the track, so yaw runs through 360 deg "
                          "(paper Fig. 10b). The trajectory is tracked on the EKF estimate.")
    p.add_argument("--height-m", type=float, default=8.0)
    p.add_argument("--radius-m", type=float, default=2.0)
    p.add_argument("--speed-mps", type=float, default=0.6)
    p.add_argument("--laps", type=float, default=1.1, help="laps (default: %(default)s, so the yaw covers 360 deg)")
    args = p.parse_args(argv)
    cfg = _config(args, vehicle=MulticopterParams(wind=WindConfig(mean_north_mps=1.0, gust_std_mps=0.3)))
    loop = _new_loop(args, cfg, start_position_m=(0.0, 0.0, -args.height_m))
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
        return _scripted(l, est, att, np.array([v_xy[0], v_xy[1], vz]), wrap_pi(yaw), "circle")

    loop.setpoint_override = override
    total = t_out + args.laps * lap_s
    n = 10
    for i in range(n):
        loop.run(total / n, until=lambda l: False)
        _progress(i + 1, n, "circle")
    wall = time.perf_counter() - w0
    errs = _errors(loop, t_start + t_out, t_start + total)
    a = loop.trace.arrays()
    k = a["t_s"] >= t_start + t_out
    yaw_span = float(np.degrees(np.ptp(np.unwrap(a["truth_yaw"][k])))) if k.any() else 0.0
    plt = _plt()
    _mk(args)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(a["truth_p"][:, 1], a["truth_p"][:, 0], "k", label="truth")
    ax.plot(a["est_p"][:, 1], a["est_p"][:, 0], "C0--", lw=0.8, label="EKF")
    if len(a["meas_t_s"]):
        ax.plot(a["meas_p"][:, 1], a["meas_p"][:, 0], "C1.", ms=2, label="perception")
    ax.set_xlabel("y (right) m")
    ax.set_ylabel("x (pad north) m")
    ax.set_aspect("equal")
    ax.legend()
    fig.savefig(args.out / "circle_track.png", dpi=90)
    plt.close(fig)
    _plot_estimates(loop, args.out / "circle_errors.png", "circle (Fig. 10b)")
    rows = _error_rows(errs)
    rows.append(["paper (IMU-aided, Fig. 10b)", "-", "-", "-", PAPER_CIRCLE["pos_mean_m"], PAPER_CIRCLE["pos_max_m"],
                 PAPER_CIRCLE["yaw_mean_deg"], PAPER_CIRCLE["yaw_max_deg"], 10.0])
    text = _table(f"circle: {args.height_m:.0f} m high, radius {R:.1f} m, {V:.1f} m/s, yaw span {yaw_span:.0f} deg",
                  ERR_HEADER, rows)
    ok = "ekf" in errs and "perception" in errs and errs["ekf"]["pos_mean_m"] <= errs["perception"]["pos_mean_m"] \
        and errs["ekf"]["yaw_mean_deg"] <= errs["perception"]["yaw_mean_deg"]
    text += f"\n\nfused at least as good as perception-only (mean position and yaw): {ok}; wall {wall:.1f} s"
    return _finish(args, "circle", {"errors": errs, "yaw_span_deg": yaw_span, "fused_not_worse": ok,
                                    "paper": PAPER_CIRCLE, "wall_s": wall}, text)


# -- hover-mocap (Table 2) ------------------------------------------------------------------------------

def hover_mocap_main(argv: list[str]) -> int:
    p = _parser("hover-mocap", "30 s hover close to the pad with the height varied between 0.5 and 2 m "
                               "(paper section 5.3, Table 2): mean absolute errors of PnP, IMU-aided and the EKF.")
    p.add_argument("--duration-s", type=float, default=30.0)
    args = p.parse_args(argv)
    cfg = _config(args, vehicle=MulticopterParams(wind=WindConfig(mean_north_mps=0.5, gust_std_mps=0.2)))
    loop = _new_loop(args, cfg, shadow=True, start_position_m=(0.0, 0.0, -1.0))
    w0 = time.perf_counter()
    loop.guidance.hold_at(1.0)
    loop.run(3.0, until=lambda l: False)
    t0 = loop.t_s
    heights = [2.0, 0.5, 1.5, 0.7, 2.0, 1.0]
    seg = args.duration_s / len(heights)
    for i, h in enumerate(heights):
        loop.guidance.hold_at(h)
        loop.run(seg, until=lambda l: False)
        _progress(i + 1, len(heights), f"hover at {h:.1f} m")
    wall = time.perf_counter() - w0
    errs = _errors(loop, t0, loop.t_s)
    _mk(args)
    _plot_estimates(loop, args.out / "hover_mocap.png", "hover 0.5-2 m (Table 2)")
    rows = _error_rows(errs)
    for k, (ex, ey, ez, ey_deg) in PAPER_TABLE2.items():
        rows.append([f"paper {k} (Table 2, real flight)", ex, ey, ez, "-", "-", ey_deg, "-", 10.0])
    text = _table(f"hover-mocap: {args.duration_s:.0f} s at 0.5-2 m, mean absolute errors", ERR_HEADER, rows)
    ok = "ekf" in errs and "perception" in errs and errs["ekf"]["pos_mean_m"] <= errs["perception"]["pos_mean_m"] \
        and errs["ekf"]["yaw_mean_deg"] <= errs["perception"]["yaw_mean_deg"]
    text += f"\n\nfused at least as good as perception-only (mean position and yaw): {ok}; EKF output at " \
            f"{errs.get('ekf', {}).get('rate_hz', 0):.0f} Hz; wall {wall:.1f} s"
    return _finish(args, "hover-mocap", {"errors": errs, "fused_not_worse": ok, "paper_table2": PAPER_TABLE2,
                                         "wall_s": wall}, text)


# -- takeoff-landing --------------------------------------------------------------------------------------

def takeoff_landing_main(argv: list[str]) -> int:
    p = _parser("takeoff-landing", "From the pad to 15 m (centred, <= 1 m/s), hover, and back down onto the centre.")
    p.add_argument("--height-m", type=float, default=15.0)
    p.add_argument("--wind-mps", type=float, default=2.0, help="mean wind at 10 m (default: %(default)s)")
    p.add_argument("--gust-mps", type=float, default=0.5, help="gust std at 10 m (default: %(default)s)")
    p.add_argument("--blind-liftoff-m", type=float, default=0.0,
                   help="lift off without a fix up to this height (for lenses that cannot see the pad from the ground)")
    args = p.parse_args(argv)
    cfg = _config(args, vehicle=MulticopterParams(
        wind=WindConfig(mean_north_mps=args.wind_mps * 0.8, mean_east_mps=args.wind_mps * 0.6, gust_std_mps=args.gust_mps),
        local_heading_offset_rad=0.6))
    cfg = cfg.replace(guidance=cfg.guidance.replace(takeoff_height_m=args.height_m,
                                                    blind_liftoff_height_m=args.blind_liftoff_m))
    loop = _new_loop(args, cfg)
    w0 = time.perf_counter()
    loop.guidance.start_takeoff()
    r1 = loop.run(60.0, until=lambda l: l.guidance.phase is GuidancePhase.HANDOVER)
    _progress(1, 3, "takeoff")
    a = loop.trace.arrays()
    air = -a["truth_p"][:, 2] > cfg.vehicle.gear_height_m + 0.02
    takeoff_dev = float(np.max(np.linalg.norm(a["truth_p"][air, :2], axis=1))) if air.any() else math.nan
    takeoff_s = r1.sim_duration_s
    max_climb = float(np.max(-a["truth_v"][:, 2]))
    max_climb_sp = float(np.max(-a["sp_pad"][:, 2]))
    loop.run(5.0, until=lambda l: False)
    _progress(2, 3, "hover")
    t_land0 = loop.t_s
    wall_land0 = time.perf_counter()
    loop.guidance.start_landing()
    res = loop.run(120.0)
    wall_land = time.perf_counter() - wall_land0
    _progress(3, 3, "landed" if res.landed else res.final_phase.value)
    wall = time.perf_counter() - w0
    a = loop.trace.arrays()
    k = a["t_s"] >= t_land0
    max_descent = float(np.max(a["truth_v"][k, 2]))
    max_descent_sp = float(np.max(a["sp_pad"][k, 2]))
    _mk(args)
    _plot_estimates(loop, args.out / "takeoff_landing.png", "takeoff to 15 m and landing")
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
    text = _table(f"takeoff-landing: wind {args.wind_mps:.1f} m/s + gusts {args.gust_mps:.1f} m/s, "
                  f"heading offset 34 deg", ["figure", "value", "target", "met"], rows)
    text += "\n\nphase durations: " + ", ".join(f"{k} {v:.1f} s" for k, v in phases.items())
    return _finish(args, "takeoff-landing", {
        "takeoff_max_dev_m": takeoff_dev, "takeoff_s": takeoff_s, "max_climb_mps": max_climb,
        "max_climb_sp_mps": max_climb_sp, "max_descent_sp_mps": max_descent_sp, "max_descent_mps": max_descent, "landing_sim_s": res.sim_duration_s - t_land0, "landing_wall_s": wall_land,
        "wall_s": wall, "wall_s_per_60s_flight": 60.0 * res.wall_s / max(res.sim_duration_s, 1e-9),
        "phase_s": phases, "result": res.to_dict()}, text)


# -- landing Monte Carlo --------------------------------------------------------------------------------------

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


def landing_mc_main(argv: list[str]) -> int:
    p = _parser("landing-mc", "Monte Carlo landings from 15 m: random wind (mean up to 3 m/s at 10 m, gust std up "
                              "to 1 m/s: gusts up to about 5 m/s), start offsets up to 3 m, random yaw and heading "
                              "offset, random sensor biases per run.")
    p.add_argument("--runs", type=int, default=200)
    p.add_argument("--jobs", type=int, default=2, help="worker processes (default: %(default)s; at most 2 on this machine)")
    p.add_argument("--height-m", type=float, default=15.0)
    p.add_argument("--max-wind-mps", type=float, default=3.0)
    p.add_argument("--max-gust-mps", type=float, default=1.0)
    p.add_argument("--max-offset-m", type=float, default=3.0)
    p.add_argument("--vel-kp", type=float, default=5.0,
                   help="autopilot stand-in horizontal velocity P gain, 1/s (default: %(default)s; PX4's default is 1.8)")
    p.add_argument("--vel-ki", type=float, default=3.0,
                   help="autopilot stand-in horizontal velocity I gain, 1/s^2 (default: %(default)s; PX4's is 0.4)")
    args = p.parse_args(argv)
    jobs = [_McJob(i, args.seed, args.geometric, str(args.camera) if args.camera else None,
                   args.pad.read_text() if args.pad else None, args.latency_s, args.max_wind_mps, args.max_gust_mps,
                   args.max_offset_m, args.height_m, args.vel_kp, args.vel_ki) for i in range(args.runs)]
    w0 = time.perf_counter()
    results: list[dict[str, Any]] = []
    n_jobs = max(1, min(args.jobs, 2))
    if n_jobs == 1:
        for j in jobs:
            results.append(_mc_run(j))
            _progress(len(results), len(jobs), "landings")
    else:
        ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        with ctx.Pool(n_jobs) as pool:
            for r in pool.imap_unordered(_mc_run, jobs):
                results.append(r)
                _progress(len(results), len(jobs), "landings")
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
    _mk(args)
    (args.out / "runs.json").write_text(json.dumps(results, indent=1, default=_jsonable) + "\n")
    plt = _plt()
    fig, ax = plt.subplots(1, 2, figsize=(11, 5))
    if errs.size:
        ax[0].hist(100 * errs, bins=30)
        ax[0].axvline(5.0, color="r", ls="--", label="5 cm")
        ax[0].set_xlabel("touchdown error cm")
        ax[0].legend()
        xy = np.array([r["touchdown_xy_m"] for r in results if r["touchdown_xy_m"] is not None])
        ax[1].plot(100 * xy[:, 1], 100 * xy[:, 0], "C0.", ms=4)
        ax[1].add_patch(plt.Circle((0, 0), 5.0, fill=False, color="r", ls="--"))
        ax[1].set_aspect("equal")
        ax[1].set_xlabel("y (right) cm")
        ax[1].set_ylabel("x (pad north) cm")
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
    text = _table(f"landing-mc: {len(results)} landings from {args.height_m:.0f} m (paper: 10 indoor flights from "
                  f"2-5 m, all 'close to the centre', no figure)", ["figure", "value", "target"], rows)
    if failsafes:
        text += "\n\nfailsafes: " + "; ".join(f"{k}: {v}" for k, v in failsafes.items())
    text += f"\nwall {wall:.0f} s with {n_jobs} processes"
    return _finish(args, "landing-mc", m, text)


# -- faults ----------------------------------------------------------------------------------------------------

def _fault_loop(args: argparse.Namespace, seed: int, height_m: float = 10.0, marker_temps: Any = None,
                **cfg_changes: Any) -> ClosedLoop:
    cfg = _config(args, vehicle=MulticopterParams(wind=WindConfig(mean_north_mps=1.5, mean_east_mps=-0.8, gust_std_mps=0.5),
                                                  local_heading_offset_rad=0.4), **cfg_changes)
    loop = _new_loop(args, cfg, seed=seed, start_position_m=(0.5, -0.4, -height_m), marker_temps=marker_temps)
    loop.guidance.start_landing()
    return loop


def _fault_not_ready(args: argparse.Namespace, seed: int, trigger_m: float) -> dict[str, Any]:
    """The pad's heating stops when the vehicle passes ``trigger_m`` (the markers cool, the pad
    reports not ready) and restarts 15 s later; ready again once the contrast is back."""
    pad_model = FirstOrderPadModel(_load(args)[1], tau_s=20.0)
    loop = _fault_loop(args, seed, marker_temps=pad_model.temps)
    hold = loop.config.guidance.hold_height_m
    state: dict[str, Any] = {"t_off": None}

    def on_step(l: ClosedLoop) -> None:
        if state["t_off"] is None and l.truth.height_m < trigger_m and l.guidance.phase is GuidancePhase.APPROACH:
            state["t_off"] = l.t_s
            pad_model.set_heating(False)
        elif state["t_off"] is not None and l.t_s - state["t_off"] > 15.0:
            pad_model.set_heating(True)
        l.pad_ready = pad_model.ready(l.t_s)

    res = loop.run(200.0, on_step=on_step)
    a = loop.trace.arrays()
    nr = ~a["pad_ready"]
    h = -a["truth_p"][:, 2]
    min_h_nr = float(h[nr].min()) if nr.any() else math.nan
    # the rule: while not ready, never below the hold height; if it went not-ready lower than
    # that, no descent may be commanded (the vehicle climbs back; its stopping dip is reported)
    h_at = float(h[np.argmax(nr)]) if nr.any() else math.nan
    floor = min(h_at, hold)
    sp_down = a["sp_pad"][:, 2] > 1e-6
    # the guidance sees the change at its next cycle (20 Hz): skip that one period
    t_onset = float(a["t_s"][np.argmax(nr)]) if nr.any() else math.inf
    seen = nr & (a["t_s"] > t_onset + 1.0 / loop.config.guidance_rate_hz + 1e-9)
    commanded_descent_low = bool(np.any(seen & sp_down & (h <= hold + 1e-6)))
    dip_m = float(max(0.0, floor - min_h_nr)) if nr.any() else 0.0
    violation = bool(commanded_descent_low or (h_at > hold and min_h_nr < hold))
    return {"scenario": f"pad heating off at {trigger_m:.0f} m for 15 s", "seed": seed, "landed": res.landed,
            "final_phase": res.final_phase.value, "failsafe_reason": res.failsafe_reason,
            "touchdown_error_m": res.touchdown_error_m, "min_height_not_ready_m": min_h_nr, "floor_m": floor,
            "stopping_dip_m": dip_m, "descent_commanded_below_hold": commanded_descent_low,
            "ok": (not violation) and res.landed, "descent_violation": violation,
            "transitions": [f"{t['t_s']:.1f} {t['to']}: {t['reason']}" for t in res.transitions]}


def _fault_dropout(args: argparse.Namespace, seed: int) -> dict[str, Any]:
    loop = _fault_loop(args, seed)
    state: dict[str, Any] = {"t0": None}

    def on_step(l: ClosedLoop) -> None:
        if state["t0"] is None and l.truth.height_m < 5.0:
            state["t0"] = l.t_s
            l.faults.vision_dropout = True
        elif state["t0"] is not None and l.faults.vision_dropout and l.t_s - state["t0"] >= 3.0:
            l.faults.vision_dropout = False
            state["t_end"] = l.t_s

    res = loop.run(150.0, on_step=on_step)
    a = loop.trace.arrays()
    k = (a["t_s"] >= (state["t0"] or 0)) & (a["t_s"] <= state.get("t_end", 0))
    max_blind = float(a["blind_s"][k].max()) if k.any() else math.nan
    ok = res.landed and (res.touchdown_error_m or 1.0) <= 0.05
    return {"scenario": "3 s detection dropout at 5 m", "seed": seed, "landed": res.landed,
            "final_phase": res.final_phase.value, "touchdown_error_m": res.touchdown_error_m,
            "max_blind_s": max_blind, "ok": ok, "failsafe_reason": res.failsafe_reason,
            "transitions": [f"{t['t_s']:.1f} {t['to']}: {t['reason']}" for t in res.transitions]}


def _fault_outliers(args: argparse.Namespace, seed: int) -> dict[str, Any]:
    loop = _fault_loop(args, seed)
    loop.faults.outlier_probability = 0.2
    res = loop.run(150.0)
    a = loop.trace.arrays()
    n_out = int(a["meas_outlier"].sum()) if len(a["meas_outlier"]) else 0
    ok = res.landed and (res.touchdown_error_m or 1.0) <= 0.10
    return {"scenario": "20 % outlier fixes (0.5-3 m off)", "seed": seed, "landed": res.landed,
            "final_phase": res.final_phase.value, "touchdown_error_m": res.touchdown_error_m,
            "outliers_injected": n_out, "gate_rejections": res.counters.get("vision_rejected_gate", 0),
            "resets": res.counters.get("resets", 0), "ok": ok, "failsafe_reason": res.failsafe_reason}


def _fault_radar(args: argparse.Namespace, seed: int) -> dict[str, Any]:
    loop = _fault_loop(args, seed, radar=dataclasses.replace(SimConfig().radar, dropout_probability=0.3))

    def on_step(l: ClosedLoop) -> None:  # plus a 2 s total radar outage every 10 s
        l.faults.radar_dropout = (l.t_s % 10.0) < 2.0

    res = loop.run(150.0, on_step=on_step)
    ok = res.landed and (res.touchdown_error_m or 1.0) <= 0.05
    return {"scenario": "radar: 30 % dropouts + 2 s outage every 10 s", "seed": seed, "landed": res.landed,
            "final_phase": res.final_phase.value, "touchdown_error_m": res.touchdown_error_m,
            "radar_updates": res.counters.get("radar_accepted", 0), "ok": ok, "failsafe_reason": res.failsafe_reason}


def _fault_frozen(args: argparse.Namespace, seed: int) -> dict[str, Any]:
    loop = _fault_loop(args, seed)
    state: dict[str, Any] = {"t0": None}

    def on_step(l: ClosedLoop) -> None:
        if state["t0"] is None and l.truth.height_m < 4.0:
            state["t0"] = l.t_s
            l.faults.camera_frozen = True
        elif state["t0"] is not None and l.faults.camera_frozen and l.t_s - state["t0"] >= 4.0:
            l.faults.camera_frozen = False

    res = loop.run(150.0, on_step=on_step)
    repeated = loop.vision.repeated_frames if isinstance(loop.vision, RenderedVision) else res.counters.get("vision_rejected_stale", 0)
    went_hold = any(t["to"] == "hold" and "target lost" in t["reason"] for t in res.transitions)
    ok = repeated >= 30 and went_hold and res.landed
    return {"scenario": "camera frozen on one frame for 4 s at 4 m", "seed": seed, "landed": res.landed,
            "final_phase": res.final_phase.value, "touchdown_error_m": res.touchdown_error_m,
            "repeated_frames_detected": repeated, "treated_as_loss": went_hold, "ok": ok,
            "failsafe_reason": res.failsafe_reason,
            "transitions": [f"{t['t_s']:.1f} {t['to']}: {t['reason']}" for t in res.transitions]}


FAULTS: dict[str, Callable[[argparse.Namespace, int], dict[str, Any]]] = {
    "not-ready-high": lambda a, s: _fault_not_ready(a, s, 8.0),
    "not-ready-low": lambda a, s: _fault_not_ready(a, s, 2.0),
    "dropout": _fault_dropout,
    "outliers": _fault_outliers,
    "radar": _fault_radar,
    "frozen": _fault_frozen,
}


def faults_main(argv: list[str]) -> int:
    p = _parser("faults", "Fault scenarios on landings from 10 m: the pad goes not-ready mid-approach (above and "
                          "below the hold height), a 3 s detection dropout at 5 m, 20 % outlier fixes, radar "
                          "dropouts, a camera frozen on one frame.")
    p.add_argument("--runs", type=int, default=3, help="seeds per scenario (default: %(default)s)")
    p.add_argument("--only", choices=sorted(FAULTS), action="append", help="run only these scenarios")
    args = p.parse_args(argv)
    names = args.only or list(FAULTS)
    total = len(names) * args.runs
    out: list[dict[str, Any]] = []
    w0 = time.perf_counter()
    for name in names:
        for i in range(args.runs):
            r = FAULTS[name](args, args.seed * 1000 + i)
            r["name"] = name
            out.append(r)
            _progress(len(out), total, name)
    wall = time.perf_counter() - w0
    rows = []
    summary: dict[str, Any] = {}
    for name in names:
        rs = [r for r in out if r["name"] == name]
        errs = [r["touchdown_error_m"] for r in rs if r.get("touchdown_error_m") is not None]
        extra = ""
        if name.startswith("not-ready"):
            extra = f"min h not ready {min(r['min_height_not_ready_m'] for r in rs):.2f} m (floor {rs[0]['floor_m']:.1f} m, " \
                    f"stopping dip {100 * max(r['stopping_dip_m'] for r in rs):.0f} cm); " \
                    f"violations {sum(r['descent_violation'] for r in rs)}"
        elif name == "dropout":
            extra = f"max blind {max(r['max_blind_s'] for r in rs):.1f} s"
        elif name == "outliers":
            extra = f"injected {sum(r['outliers_injected'] for r in rs)}, gated {sum(r['gate_rejections'] for r in rs)}, " \
                    f"resets {sum(r['resets'] for r in rs)}"
        elif name == "frozen":
            extra = f"repeated frames flagged {sum(r['repeated_frames_detected'] for r in rs)}, " \
                    f"treated as loss {sum(r['treated_as_loss'] for r in rs)}/{len(rs)}"
        elif name == "radar":
            extra = f"radar updates {sum(r['radar_updates'] for r in rs)}"
        ok = all(r["ok"] for r in rs)
        rows.append([rs[0]["scenario"], f"{sum(r['landed'] for r in rs)}/{len(rs)}",
                     f"{100 * max(errs):.1f} cm" if errs else "-", extra, ok])
        summary[name] = {"ok": ok, "runs": len(rs), "landed": sum(r["landed"] for r in rs),
                         "max_touchdown_error_m": max(errs) if errs else None}
    _mk(args)
    (args.out / "runs.json").write_text(json.dumps(out, indent=1, default=_jsonable) + "\n")
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.bar(range(len(rows)), [100 * (summary[n]["max_touchdown_error_m"] or 0) for n in names])
    ax.set_xticks(range(len(rows)), names, rotation=20)
    ax.set_ylabel("max touchdown error cm")
    fig.tight_layout()
    fig.savefig(args.out / "faults.png", dpi=90)
    plt.close(fig)
    text = _table(f"faults: {args.runs} seeds per scenario", ["scenario", "landed", "max error", "details", "ok"], rows)
    text += f"\nwall {wall:.0f} s"
    return _finish(args, "faults", {"scenarios": summary, "all_ok": all(s["ok"] for s in summary.values()),
                                    "wall_s": wall}, text)
