"""What ``tland onboard`` tells its operator: JSON events, the one-line status, latency figures,
and the EKF's estimate with its 1-sigma as ``ekf`` events (5 Hz simulated, from the first fix on).

Events are one JSON object per line (NaN and infinities written as null, so every line parses);
the status line is for a person and goes to the error stream once a second, and so do errors,
warnings and a failed result, as plain lines (``tland onboard: error: ...``).
"""

from __future__ import annotations

import json
import math
import sys
import threading
from dataclasses import dataclass, field
from typing import TextIO

import numpy as np


def _finite(value: object) -> object:
    """JSON has no NaN: non-finite floats become None, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_finite(v) for v in value]
    return value


_PROBLEM_OUTCOMES = {"error", "failsafe", "link_lost", "refused"}


def readable(event: str, fields: dict) -> str | None:
    """The stderr line for an event a person must see (errors, warnings, a failed result), else None."""
    outcome = fields.get("outcome")
    if event == "result":
        if outcome not in _PROBLEM_OUTCOMES:
            return None
        return f"tland onboard: {outcome}: {fields.get('reason') or 'no reason given'}"
    if event not in ("error", "warning") and not event.endswith("_error"):
        return None
    text = fields.get("message") or fields.get("reason") or fields.get("error")
    if text is None:
        text = ", ".join(f"{k}={v}" for k, v in fields.items() if k != "t_s")
    kind = "warning" if event == "warning" else "error" if event == "error" else event.replace("_", " ")
    return f"tland onboard: {kind}: {text}"


class Reporter:
    """Writes events as JSON lines; safe to call from any thread. Errors, warnings and a failed result
    are also written for a person to ``err`` (stderr unless given), one plain line each."""

    def __init__(self, out: TextIO, clock, err: TextIO | None = None) -> None:
        self.out = out
        self.err = err
        self._clock = clock
        self._lock = threading.Lock()
        self._said: set[str] = set()

    def emit(self, event: str, **fields: object) -> None:
        rec = _finite({"event": event, "t_s": round(self._clock(), 3), **fields})
        line = json.dumps(rec, default=str, allow_nan=False)
        human = readable(event, fields)
        if human is not None:  # a result whose reason was already said as an error is not said twice
            said = str(fields.get("message") or fields.get("reason") or "")
            if event == "result" and said in self._said:
                human = None
            elif said:
                self._said.add(said)
        with self._lock:
            self.out.write(line + "\n")
            self.out.flush()
            if human is not None:
                err = self.err if self.err is not None else sys.stderr
                try:
                    err.write(human + "\n")
                    err.flush()
                except (OSError, ValueError):
                    pass  # a closed stderr must not end the run


@dataclass
class LatencyStats:
    """Frame capture -> the first command that used the fix (seconds of the process clock): the
    velocity setpoint (own guidance) or the LANDING_TARGET (the autopilot's precision landing)."""

    frame_to_setpoint_s: list[float] = field(default_factory=list)
    frame_to_measurement_s: list[float] = field(default_factory=list)
    frame_to_landing_target_s: list[float] = field(default_factory=list)
    setpoint_times_s: list[float] = field(default_factory=list)

    def summary(self, speed: float) -> dict[str, float]:
        def pct(v: list[float], q: float) -> float:
            return float(np.percentile(np.asarray(v) / speed, q)) if v else float("nan")

        rate = float("nan")
        ts = self.setpoint_times_s
        if len(ts) > 10:
            dts = np.diff(np.asarray(ts)) / speed
            rate = float(1.0 / np.mean(dts))
        return {
            "frame_to_setpoint_p50_ms": 1e3 * pct(self.frame_to_setpoint_s, 50),
            "frame_to_setpoint_p99_ms": 1e3 * pct(self.frame_to_setpoint_s, 99),
            "frame_to_measurement_p50_ms": 1e3 * pct(self.frame_to_measurement_s, 50),
            "frame_to_measurement_p99_ms": 1e3 * pct(self.frame_to_measurement_s, 99),
            "frame_to_landing_target_p50_ms": 1e3 * pct(self.frame_to_landing_target_s, 50),
            "frame_to_landing_target_p99_ms": 1e3 * pct(self.frame_to_landing_target_s, 99),
            "landing_targets": float(len(self.frame_to_landing_target_s)),
            "setpoint_rate_wall_hz": rate,
            "setpoint_rate_sim_hz": rate / speed if rate == rate else rate,
            "fused_fixes": float(len(self.frame_to_setpoint_s)),
        }

    def samples_ms(self, speed: float) -> dict[str, list[float]]:
        """Every frame-to-command latency in wall milliseconds (0.1 ms), for a histogram."""
        return {"frame_to_setpoint_ms": [round(1e3 * v / speed, 1) for v in self.frame_to_setpoint_s],
                "frame_to_landing_target_ms": [round(1e3 * v / speed, 1) for v in self.frame_to_landing_target_s]}


ESTIMATE_EVENT_PERIOD_S = 0.2
"""Simulated seconds between two ``ekf`` events."""


def estimate_fields(est, t_ap_s: float | None = None) -> dict[str, object]:
    """An ``ekf`` event's fields from an EkfOutput: the position and velocity in the pad frame P
    with their 1-sigma per axis (the square roots of the covariance's diagonal), the yaw and its
    1-sigma, the accelerometer bias (body axes), and the time on the autopilot's clock
    (``t_ap_s``) so a log can be laid over the simulator's truth."""
    from onboard.estimate.ekf import IP, IV, IYAW

    var = np.diag(est.cov)
    return {"t_ap_s": None if t_ap_s is None else round(float(t_ap_s), 3),
            "position_m": [round(float(v), 4) for v in est.position_m],  # x north, y right, z down (P)
            "sigma_m": [round(float(v), 4) for v in np.sqrt(np.clip(var[IP], 0.0, None))],
            "velocity_mps": [round(float(v), 4) for v in est.velocity_mps],
            "sigma_velocity_mps": [round(float(v), 4) for v in np.sqrt(np.clip(var[IV], 0.0, None))],
            "accel_bias_mps2": [round(float(v), 4) for v in est.accel_bias_mps2],
            "yaw_rad": round(float(est.yaw_rad), 4),
            "sigma_yaw_rad": round(float(math.sqrt(max(float(var[IYAW]), 0.0))), 5),
            "healthy": bool(est.healthy), "blind_s": round(min(float(est.blind_s), 1e6), 3)}


def log_estimates(ekf, clock, emit, stop: threading.Event, *, to_autopilot_s=None,
                  period_s: float = ESTIMATE_EVENT_PERIOD_S) -> None:
    """Until ``stop`` is set, one ``ekf`` event every ``period_s`` simulated seconds once the EKF
    is initialised (nothing before the first fix: there is no estimate to draw). Meant for its own
    thread: the control loop replaces the EKF's arrays rather than changing them in place, so a
    read here sees a whole state."""
    while not stop.wait(clock.wall_s(period_s)):
        t = clock()
        try:
            est = ekf.output(t)
            if est.initialised:
                emit("ekf", **estimate_fields(est, to_autopilot_s(t) if to_autopilot_s else None))
        except Exception as exc:  # noqa: BLE001 - a log must never end the flight
            emit("warning", message=f"ekf event: {type(exc).__name__}: {exc}")
            return


def status_line(*, t_s: float, phase: str, height_m: float | None, est, pad_state: str, session: str,
                link_state: str, fc_mode: str, armed: bool, fixes: int, frames: int,
                compensation_mps: tuple[float, float] | None = None) -> str:
    """One line a person can read at a glance (``est`` is an EkfOutput; ``compensation_mps``: what
    the guidance adds for the autopilot's velocity error, pad frame)."""
    xy = f"({est.position_m[0]:+.2f},{est.position_m[1]:+.2f})" if est.initialised else "(----)"
    h = f"{height_m:6.2f}" if height_m is not None else "  ----"
    return (f"[{t_s:7.1f}s] {phase.upper():9s} h={h}m xy={xy} est={'ok' if est.healthy else 'no'} "
            f"blind={min(est.blind_s, 99):4.1f}s pad={pad_state} session={session} link={link_state} "
            f"fc={fc_mode}{' armed' if armed else ''} fixes={fixes}/{frames}"
            + (f" comp=({compensation_mps[0]:+.2f},{compensation_mps[1]:+.2f})" if compensation_mps is not None else ""))
