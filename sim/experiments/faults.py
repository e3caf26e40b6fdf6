"""``tland experiment faults``: landings from 10 m with one fault each: the pad goes not-ready
mid-approach (above and below the hold height), a 3 s detection dropout at 5 m, 20 % outlier
fixes, radar dropouts, a camera frozen on one frame. Each scenario says whether it met its rule."""

from __future__ import annotations

import argparse
import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from onboard.guidance import GuidancePhase
from sim.closedloop import ClosedLoop, FirstOrderPadModel, RenderedVision, SimConfig
from protocol import clikit
from sim.experiments.common import (
    command,
    finish,
    jsonable,
    load_models,
    make_out_dir,
    new_loop,
    parser,
    progress,
    pyplot,
    sim_config,
    table,
)
from sim.experiments.common import parse as parse_cli
from sim.vehicle import MulticopterParams, WindConfig


def _fault_loop(args: argparse.Namespace, seed: int, height_m: float = 10.0, marker_temps: Any = None,
                **cfg_changes: Any) -> ClosedLoop:
    cfg = sim_config(args, vehicle=MulticopterParams(wind=WindConfig(mean_north_mps=1.5, mean_east_mps=-0.8, gust_std_mps=0.5),
                                                  local_heading_offset_rad=0.4), **cfg_changes)
    loop = new_loop(args, cfg, seed=seed, start_position_m=(0.5, -0.4, -height_m), marker_temps=marker_temps)
    loop.guidance.start_landing()
    return loop


def _fault_not_ready(args: argparse.Namespace, seed: int, trigger_m: float) -> dict[str, Any]:
    """The pad's heating stops when the vehicle passes ``trigger_m`` (the markers cool, the pad
    reports not ready) and restarts 15 s later; ready again once the contrast is back."""
    pad_model = FirstOrderPadModel(load_models(args)[1], tau_s=20.0)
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


@command
def faults_main(argv: list[str]) -> int:
    p = parser("faults", "Fault scenarios on landings from 10 m: the pad goes not-ready mid-approach (above and "
                          "below the hold height), a 3 s detection dropout at 5 m, 20 % outlier fixes, radar "
                          "dropouts, a camera frozen on one frame.")
    p.add_argument("--runs", type=clikit.positive_int, default=3, metavar="N", help="seeds per scenario (default: %(default)s)")
    p.add_argument("--only", choices=sorted(FAULTS), action="append",
                   help="run only this scenario (repeatable) (default: all)")
    args = parse_cli(p, argv)
    names = args.only or list(FAULTS)
    total = len(names) * args.runs
    out: list[dict[str, Any]] = []
    w0 = time.perf_counter()
    for name in names:
        for i in range(args.runs):
            r = FAULTS[name](args, args.seed * 1000 + i)
            r["name"] = name
            out.append(r)
            progress(len(out), total, name)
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
    make_out_dir(args)
    (args.out / "runs.json").write_text(clikit.dumps(out, default=jsonable, indent=1) + "\n")
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.bar(range(len(rows)), [100 * (summary[n]["max_touchdown_error_m"] or 0) for n in names])
    ax.set_xticks(range(len(rows)), names, rotation=20)
    ax.set_ylabel("max touchdown error [cm]")
    fig.tight_layout()
    fig.savefig(args.out / "faults.png", dpi=90)
    plt.close(fig)
    text = table(f"faults: {args.runs} seeds per scenario", ["scenario", "landed", "max error", "details", "ok"], rows)
    text += f"\nwall {wall:.0f} s"
    return finish(args, "faults", {"scenarios": summary, "all_ok": all(s["ok"] for s in summary.values()),
                                    "wall_s": wall}, text)
