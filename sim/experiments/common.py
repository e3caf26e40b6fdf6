"""What the closed-loop experiments share: the command line every one of them takes, the models
it names, the closed loop it builds, error statistics over a run, the plots and the output
(a table, ``metrics.json`` in ``--out``, and with ``--json`` stdout is one JSON object, the table on stderr).

Also the paper's figures (section 5) that the tables print beside ours, in one place for the
closed-loop and the open-loop (:mod:`sim.experiments.perception`) experiments.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import math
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
from protocol import clikit
from protocol.messages import PadInfo, default_pad_info, parse
from sim.closedloop import ClosedLoop, SimConfig, VisionKind
from sim.vehicle import AttitudeSample

# Paper figures (section 5), for the side-by-side tables.
# Table 2: mean absolute error x, y, z (m) and yaw (deg) of a hover at 0.5-2 m, per method.
PAPER_TABLE2 = {"PnP": (0.05, 0.02, 0.01, 1.67), "IMU": (0.02, 0.03, 0.03, 0.59)}
# Fig. 10b: the IMU-aided estimate on the 8 m circle.
PAPER_CIRCLE = {"pos_mean_m": 0.13, "pos_max_m": 0.4, "yaw_mean_deg": 0.35, "yaw_max_deg": 2.0}


def parser(name: str, description: str) -> argparse.ArgumentParser:
    p = clikit.parser(f"tland experiment {name}", description)
    p.add_argument("--out", type=Path, default=clikit.default_out("experiments", name), metavar="DIR",
                   help="directory for metrics.json and the PNG plots, printed at start")
    clikit.add_json(p, "the metrics")
    p.add_argument("--camera", type=Path, metavar="FILE",
                   help="camera model JSON (onboard.camera.CameraModel) (default: Boson 640, 8.7 mm lens)")
    p.add_argument("--pad", type=Path, metavar="FILE", help="pad geometry JSON (protocol PadInfo) (default: the paper's pad)")
    p.add_argument("--seed", type=int, default=1, help="seed of every random generator")
    p.add_argument("--geometric", action="store_true",
                   help="truth + noise instead of rendering and detection (fast; not the target path)")
    p.add_argument("--latency-s", type=clikit.nonneg_float, default=0.08, metavar="S",
                   help="camera exposure-to-EKF latency, seconds")
    return p


_JSON_OUT: list[clikit.JsonOutput] = []


def parse(p: argparse.ArgumentParser, argv: Sequence[str]) -> argparse.Namespace:
    """Parse, say where the results go, and with ``--json`` send the printed text to stderr
    until :func:`finish` writes the one JSON document (a :func:`command` closes it on error)."""
    args = p.parse_args(list(argv))
    out = clikit.JsonOutput(args.json)
    _JSON_OUT.append(out.__enter__())
    args.json_out = out
    clikit.announce(p.prog, "metrics and plots", args.out)
    return args


def command(fn: Callable[[list[str]], int]) -> Callable[[list[str]], int]:
    """A ``tland experiment NAME`` entry: stdout is restored however it ends."""
    @functools.wraps(fn)
    def run(argv: list[str]) -> int:
        depth = len(_JSON_OUT)
        try:
            return fn(argv)
        finally:
            while len(_JSON_OUT) > depth:
                _JSON_OUT.pop().__exit__(None, None, None)
    return run


def metres(v: float | None, digits: int = 3) -> str:
    """A distance for the table: ``0.010 m`` (mm resolution), ``-`` for none."""
    return "-" if v is None or not math.isfinite(v) else f"{v:.{digits}f} m"


def load_models(args: argparse.Namespace) -> tuple[Any, PadInfo]:
    camera = None
    if args.camera is not None:
        from onboard.camera import CameraModel
        camera = CameraModel.from_json(args.camera)
    pad = parse(PadInfo, args.pad.read_bytes()) if args.pad is not None else default_pad_info()
    if camera is None and not args.geometric:
        from onboard.camera import boson640
        camera = boson640()
    return camera, pad


def sim_config(args: argparse.Namespace, **changes: Any) -> SimConfig:
    cfg = SimConfig(vision=VisionKind.GEOMETRIC if args.geometric else VisionKind.RENDERED,
                    camera_latency_s=args.latency_s)
    return cfg.replace(**changes) if changes else cfg


def progress(i: int, n: int, label: str = "") -> None:
    width = 30
    done = int(width * i / max(n, 1))
    sys.stderr.write(f"\r[{'#' * done}{'.' * (width - done)}] {i}/{n} {label}")
    if i >= n:
        sys.stderr.write("\n")
    sys.stderr.flush()


# Decimals a column's numbers are printed with, by the unit in its header: the resolution the
# figures mean something at (a millimetre, a hundredth of a degree, a tenth of a hertz or second).
UNIT_DECIMALS = {"m": 3, "cm": 1, "deg": 2, "Hz": 1, "s": 1, "m/s": 2, "W": 2, "K": 2, "ms": 2}


def _unit(header: str) -> str | None:
    if "[" in header and header.endswith("]"):
        return header[header.rindex("[") + 1:-1]
    last = header.split()[-1] if header.split() else ""
    return last if last in UNIT_DECIMALS else None


def table(title: str, header: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    def fmt(v: Any, unit: str | None) -> str:
        if isinstance(v, float):
            if not math.isfinite(v):
                return "-"
            if unit in UNIT_DECIMALS:
                text = f"{v:.{UNIT_DECIMALS[unit]}f}"
                return text[1:] if text.startswith("-") and not text.strip("-0.") else text  # never -0.000
            return f"{v:.4g}" if abs(v) < 1e4 else f"{v:.3e}"
        return str(v)
    units = [_unit(h) for h in header]
    cells = [[fmt(v, units[i] if i < len(units) else None) for i, v in enumerate(r)] for r in rows]
    widths = [max(len(h), *(len(r[i]) for r in cells)) if cells else len(h) for i, h in enumerate(header)]
    line = "  ".join(h.ljust(w) for h, w in zip(header, widths))
    out = [title, line, "-" * len(line)]
    out += ["  ".join(c.ljust(w) for c, w in zip(r, widths)) for r in cells]
    return "\n".join(out)


STARTED_S = time.time()
"""When this process started its experiment: the PNGs written since are its run's."""


def finish(args: argparse.Namespace, name: str, metrics: dict[str, Any], text: str) -> int:
    """Write ``metrics.json`` (strict JSON: NaN is null), print the table, and with ``--json``
    the metrics as the one JSON document on stdout."""
    args.out.mkdir(parents=True, exist_ok=True)
    metrics = {"experiment": name, "seed": args.seed, "vision": "geometric" if args.geometric else "rendered",
               **metrics}
    (args.out / "metrics.json").write_text(clikit.dumps(metrics, default=jsonable, indent=2) + "\n")
    from sim.report import write_experiment_report

    page = write_experiment_report(args.out, f"tland experiment {name}", text, since_s=STARTED_S,
                                   intro=f"seed {args.seed}, vision {metrics['vision']}; the figures are in "
                                         "metrics.json beside this page.")
    print(text)
    print(f"\nwrote {args.out / 'metrics.json'}, {page.name} and plots in {args.out}")
    out: clikit.JsonOutput | None = getattr(args, "json_out", None)
    if out is not None:
        out.emit(metrics, default=jsonable)
        if out in _JSON_OUT:
            _JSON_OUT.remove(out)
        out.__exit__(None, None, None)
    elif args.json:
        print(clikit.dumps(metrics, default=jsonable))
    return 0


def jsonable(o: Any) -> Any:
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


def pyplot() -> Any:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def make_out_dir(args: argparse.Namespace) -> bool:
    args.out.mkdir(parents=True, exist_ok=True)
    return True


def yaw_err_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.degrees(np.abs((np.asarray(a) - np.asarray(b) + np.pi) % (2 * np.pi) - np.pi))


def estimate_errors(loop: ClosedLoop, t_from_s: float = -math.inf, t_to_s: float = math.inf) -> dict[str, Any]:
    """Perception-only vs EKF errors over a window (EKF at every IMU step, fixes at exposure)."""
    a = loop.trace.arrays()
    m = (a["t_s"] >= t_from_s) & (a["t_s"] <= t_to_s) & np.isfinite(a["blind_s"]) & (a["blind_s"] < 1e5)
    out: dict[str, Any] = {}
    if m.any():
        d = a["est_p"][m] - a["truth_p"][m]
        out["ekf"] = err_stats(d, yaw_err_deg(a["est_yaw"][m], a["truth_yaw"][m]))
        dt = np.diff(a["t_s"][m])
        out["ekf"]["rate_hz"] = float(1.0 / np.median(dt)) if dt.size else 0.0
    if len(a["meas_t_s"]):
        mm = (a["meas_t_s"] >= t_from_s) & (a["meas_t_s"] <= t_to_s) & ~a["meas_outlier"]
        if mm.any():
            d = a["meas_p"][mm] - a["meas_truth_p"][mm]
            out["perception"] = err_stats(d, yaw_err_deg(a["meas_yaw"][mm], a["meas_truth_yaw"][mm]))
            span = max(float(a["meas_t_s"][mm][-1] - a["meas_t_s"][mm][0]), 1e-9)
            out["perception"]["rate_hz"] = float((mm.sum() - 1) / span)
    if len(a["shadow_t_s"]):
        ms = (a["shadow_t_s"] >= t_from_s) & (a["shadow_t_s"] <= t_to_s)
        if ms.any():
            d = a["shadow_p"][ms] - a["shadow_truth_p"][ms]
            out["pnp"] = err_stats(d, yaw_err_deg(a["shadow_yaw"][ms], a["shadow_truth_yaw"][ms]))
    return out


def err_stats(d: np.ndarray, yaw_deg: np.ndarray) -> dict[str, float]:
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


def heading_offset(est: EkfOutput, att: AttitudeSample) -> float:
    return wrap_pi(att.yaw_local_rad - est.yaw_rad)


def scripted_setpoint(loop: ClosedLoop, est: EkfOutput, att: AttitudeSample, v_pad: np.ndarray,
              yaw_pad_rad: float | None, reason: str) -> GuidanceOutput:
    """A setpoint computed in the pad frame, rotated into the local frame like the guidance does."""
    off = heading_offset(est, att)
    v_loc = np.concatenate([rot_2d(off) @ v_pad[:2], [v_pad[2]]])
    return GuidanceOutput(t_s=loop.t_s, velocity_sp_local_ned_mps=v_loc,
                          yaw_sp_rad=None if yaw_pad_rad is None else wrap_pi(yaw_pad_rad + off),
                          yaw_rate_sp_rps=None, phase=GuidancePhase.HANDOVER, reason=reason, velocity_sp_pad_mps=v_pad)


def ekf_valid(a: dict[str, np.ndarray]) -> np.ndarray:
    """The trace samples where the EKF has an estimate: from its first fix on (before it, the
    trace holds the filter's zero initial state, not an estimate)."""
    return np.isfinite(a["blind_s"]) & (a["blind_s"] < 1e5)


def plot_estimates(loop: ClosedLoop, path: Path, title: str) -> None:
    plot_estimate_arrays(loop.trace.arrays(), path, title)


def plot_estimate_arrays(a: dict[str, np.ndarray], path: Path, title: str) -> Any:
    """Height, position error, true offset and yaw error over time (:meth:`ClosedLoop.trace`
    arrays); the EKF drawn from its first fix on. Returns the :class:`sim.report.Figure`."""
    from sim.report import save

    plt = pyplot()
    fig, ax = plt.subplots(4, 1, figsize=(9, 10), sharex=True)
    ok = ekf_valid(a)
    ax[0].plot(a["t_s"], -a["truth_p"][:, 2], "k", label="truth height")
    ax[0].plot(a["t_s"][ok], -a["est_p"][ok, 2], "C0--", label="EKF (from its first fix)")
    ax[0].set_ylabel("height [m]")
    ax[0].legend()
    ax[0].set_title(title)
    ekf_e = np.linalg.norm(a["est_p"] - a["truth_p"], axis=1)
    ax[1].plot(a["t_s"][ok], ekf_e[ok], "C0", lw=0.8, label="EKF")
    if len(a["meas_t_s"]):
        me = np.linalg.norm(a["meas_p"] - a["meas_truth_p"], axis=1)
        ax[1].plot(a["meas_t_s"], me, "C1.", ms=2, label="perception (IMU-aided)")
    if len(a["shadow_t_s"]):
        se = np.linalg.norm(a["shadow_p"] - a["shadow_truth_p"], axis=1)
        ax[1].plot(a["shadow_t_s"], se, "C3.", ms=2, label="PnP")
    ax[1].set_ylabel("|position error| [m]")
    ax[1].set_yscale("log")
    ax[1].legend()
    hor = np.linalg.norm(a["truth_p"][:, :2], axis=1)
    ax[2].plot(a["t_s"], hor, "k", lw=0.8)
    ax[2].set_ylabel("true horizontal offset [m]")
    ax[3].plot(a["t_s"][ok], yaw_err_deg(a["est_yaw"], a["truth_yaw"])[ok], "C0", lw=0.8, label="EKF")
    if len(a["meas_t_s"]):
        ax[3].plot(a["meas_t_s"], yaw_err_deg(a["meas_yaw"], a["meas_truth_yaw"]), "C1.", ms=2, label="perception")
    if len(a["shadow_t_s"]):
        ax[3].plot(a["shadow_t_s"], yaw_err_deg(a["shadow_yaw"], a["shadow_truth_yaw"]), "C3.", ms=2, label="PnP")
    ax[3].set_ylabel("|yaw error| [deg]")
    ax[3].set_xlabel("simulated time [s]")
    ax[3].legend()
    fig.tight_layout()
    return save(fig, Path(path), title, "Truth and the EKF (from its first fix), the estimates' errors against the "
                "truth, the true horizontal offset from the landing point and the yaw errors.", dpi=90)


def error_rows(errs: dict[str, Any]) -> list[list[Any]]:
    rows = []
    for k in ("pnp", "perception", "ekf"):
        if k in errs:
            e = errs[k]
            label = {"pnp": "PnP (perception)", "perception": "IMU-aided (perception)", "ekf": "EKF fused"}[k]
            rows.append([label, e["mae_x_m"], e["mae_y_m"], e["mae_z_m"], e["pos_mean_m"], e["pos_max_m"],
                         e["yaw_mean_deg"], e["yaw_max_deg"], e.get("rate_hz", float("nan"))])
    return rows


ERR_HEADER = ["estimate", "e_x [m]", "e_y [m]", "e_z [m]", "|e| mean [m]", "|e| max [m]", "yaw mean [deg]",
              "yaw max [deg]", "rate [Hz]"]


def new_loop(args: argparse.Namespace, cfg: SimConfig, *, seed: int | None = None, shadow: bool = False,
              **kw: Any) -> ClosedLoop:
    camera, pad = load_models(args)
    return ClosedLoop(cfg, seed=args.seed if seed is None else seed, pad_info=pad, camera=camera,
                      shadow_method=EstimateMethod.PNP if shadow and not args.geometric else None, **kw)
