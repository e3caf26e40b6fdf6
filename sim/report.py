"""Reports for a person: PNG plots and one self-contained ``report.html`` per run (the demo's and
each experiment's).

The page refers to nothing outside itself: CSS inline, every plot a base64 ``data:`` URI (the PNGs
are also written beside it), so it opens from a USB stick on the offline pad network. Axis labels
carry their unit in brackets, ``height [m]``, ``error [cm]``, ``simulated time [s]``, and each
figure's caption lists its axes, so a test can check them without reading pixels.

The demo's report (:func:`write_report`) draws, from the simulator's truth log, the onboard's and
the flight controller's events and the pad status the demo polled:

    flight.png          height and horizontal error over simulated time, guidance phases shaded
    track.png           the track from above, on the whole pad and zoomed to its extent, the pad's
                        markers to scale
    estimate_error.png  EKF estimate minus truth per axis with the EKF's own 1-sigma band
    pad.png             each marker's contrast and the pad's power over wall time
    latency.png         frame-to-command latency histogram (wall milliseconds)

Time bases are never mixed on one axis: the flight is in simulated seconds (the simulator's clock;
onboard events are moved onto it with the autopilot-clock times they carry), the pad in wall
seconds since the demo started (the pad's plant runs at its own speed-up).
"""

from __future__ import annotations

import base64
import contextlib
import html
import io
import json
import sys
import math
import re
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

UNIT_RE = re.compile(r"\[[^\]]+\]$")
"""An axis label ends with its unit in brackets."""

PAD_SIZE_M = 1.0
"""Edge of the landing pad (the paper's 1 m x 1 m pad)."""

AIRBORNE_HEIGHT_M = 0.25
"""Truth height above which the vehicle counts as airborne (the resting height is 0.15 m)."""

AUTOPILOT_TAKEOFF = "autopilot's takeoff"
"""The span from arming to tland's first guidance phase, flown by the autopilot's own takeoff."""

PHASE_COLOURS = {
    "takeoff": "#cfe3f7", "hover (handover)": "#e6e6e6", "handover": "#e6e6e6", "acquire": "#fde2c4",
    "approach": "#d8f0d0", "refine": "#f6d0e0", "touchdown": "#fff2b3", "landed": "#d9d2ec",
    "precision landing (autopilot)": "#d8f0d0", "hold": "#bfe3e3", "climb": "#cfe3f7",
    "failsafe": "#f7c6c6", "divert": "#f7c6c6", AUTOPILOT_TAKEOFF: "#e3eefa",
}


# -- numbers for people --------------------------------------------------------------------------

def num(value: float | None, digits: int = 1, signed: bool = False) -> str:
    """``value`` rounded to ``digits``, never ``-0.0`` (a rounded negative zero is zero); ``-`` for
    None or NaN."""
    if value is None or not math.isfinite(float(value)):
        return "-"
    r = round(float(value), digits)
    if r == 0.0:
        r = 0.0  # -0.0 == 0.0: drop the sign
    return f"{r:+.{digits}f}" if signed and r != 0.0 else f"{r:.{digits}f}"


def marker_names(markers: Iterable[dict]) -> dict[int, str]:
    """A name per marker id from the pad's info: the ArUco plate is ``plate``, the blobs ``blob 1``,
    ``blob 2``, ... in the order the pad lists them."""
    names: dict[int, str] = {}
    blobs = plates = 0
    for m in markers:
        if m.get("kind") == "aruco":
            plates += 1
            names[m["marker_id"]] = "plate" if plates == 1 else f"plate {plates}"
        else:
            blobs += 1
            names[m["marker_id"]] = f"blob {blobs}"
    return names


def contrast_text(status: dict, names: dict[int, str]) -> str:
    """``plate +8.4 K, blob 1 +3.2 K, ...`` from a pad status."""
    parts = []
    for m in status.get("markers", []):
        c = m.get("contrast_k")
        if c is None:
            continue
        parts.append(f"{names.get(m['marker_id'], 'marker %d' % m['marker_id'])} {num(c, 1, signed=True)} K")
    return ", ".join(parts) if parts else "no contrast reading"


# -- plotting helpers ----------------------------------------------------------------------------

def pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def axis_labels(fig: Any) -> list[str]:
    """Every non-empty x and y label of a figure's axes (twin axes included)."""
    out: list[str] = []
    for ax in fig.axes:
        for text in (ax.get_xlabel(), ax.get_ylabel()):
            if text and text not in out:
                out.append(text)
    return out


@dataclass
class Figure:
    """A PNG written for a report and what the page says about it."""

    path: Path
    title: str
    caption: str
    axes: list[str] = field(default_factory=list)


def save(fig: Any, path: Path, title: str, caption: str, dpi: int = 100) -> Figure:
    """Write ``fig`` as a PNG (no metadata: nothing in it points elsewhere) and close it. Raises
    ValueError for an axis label without a ``[unit]``: the report's convention is checked here."""
    plt = pyplot()
    labels = axis_labels(fig)
    bad = [t for t in labels if not UNIT_RE.search(t)]
    if bad:
        plt.close(fig)
        raise ValueError(f"{path.name}: axis labels without a [unit]: {bad}")
    fig.savefig(path, dpi=dpi, metadata={"Software": None})
    plt.close(fig)
    return Figure(Path(path), title, caption, labels)


def figures_from_dir(out: Path, since_s: float = 0.0, captions: dict[str, str] | None = None) -> list[Figure]:
    """The PNGs in ``out`` written at or after ``since_s`` (epoch seconds), oldest first, as report
    figures titled by their file names (for reports of code that wrote its PNGs itself)."""
    captions = captions or {}
    pngs = sorted((p for p in Path(out).glob("*.png") if p.stat().st_mtime >= since_s),
                  key=lambda p: (p.stat().st_mtime, p.name))
    return [Figure(p, p.stem.replace("_", " "), captions.get(p.name, "")) for p in pngs]


def shade_phases(ax: Any, spans: Sequence[tuple[float, float, str]], label: bool = True) -> None:
    """Shade each (t0, t1, name) span; name the ones wide enough to read at the top of ``ax``."""
    lo, hi = ax.get_xlim()
    width = max(hi - lo, 1e-9)
    for t0, t1, name in spans:
        ax.axvspan(t0, t1, color=PHASE_COLOURS.get(name, "#eeeeee"), lw=0, zorder=0)
        if label and (t1 - t0) / width > 0.06:
            ax.text(0.5 * (t0 + t1), 0.98, name, transform=ax.get_xaxis_transform(), ha="center", va="top",
                    fontsize=7, color="#333333", clip_on=True)


def phase_legend(fig: Any, spans: Sequence[tuple[float, float, str]]) -> None:
    """A legend of every phase (narrow ones included) with its duration, above the axes (call
    before ``tight_layout(rect=LEGEND_RECT)``)."""
    from matplotlib.patches import Patch

    seen: dict[str, float] = {}
    for t0, t1, name in spans:
        seen[name] = seen.get(name, 0.0) + (t1 - t0)
    handles = [Patch(color=PHASE_COLOURS.get(n, "#eeeeee"), label=f"{n} {num(d, 1)} s") for n, d in seen.items()]
    if handles:
        fig.legend(handles=handles, loc="upper center", ncol=min(len(handles), 4), fontsize=7, frameon=False,
                   title="phases (shaded; simulated seconds)", title_fontsize=7)


LEGEND_RECT = (0.0, 0.0, 1.0, 0.9)
"""The part of a figure left to the axes below :func:`phase_legend`."""


# -- the page ------------------------------------------------------------------------------------

CSS = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 1000px; color: #222; padding: 0 1em; }
h1 { font-size: 1.5em; } h2 { font-size: 1.15em; margin-top: 2em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0; }
th, td { padding: 0.2em 0.8em; border-bottom: 1px solid #eee; text-align: left; vertical-align: top; }
th.section { background: #f3f3f3; font-weight: 600; }
td.sub { padding-left: 2em; } td.value { text-align: right; font-variant-numeric: tabular-nums; white-space: nowrap; }
figure { margin: 0.5em 0 1.5em 0; } img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; } .axes { color: #777; font-size: 0.85em; }
pre { background: #f7f7f7; padding: 0.8em; overflow-x: auto; font-size: 0.85em; }
nav a { margin-right: 1em; }
"""

Row = tuple[str, str, str, str]
"""(section, label, value, unit) of a summary table."""


def _anchor(title: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-")


def table_html(rows: Sequence[Row]) -> str:
    out = ['<table class="summary">']
    section = None
    for sec, label, value, unit in rows:
        if sec != section:
            section = sec
            out.append(f'<tr><th class="section" colspan="3">{html.escape(sec)}</th></tr>')
        indent = ' class="sub"' if label.startswith(" ") else ""
        out.append(f"<tr><td{indent}>{html.escape(label.strip())}</td><td class=\"value\">{html.escape(value)}</td>"
                   f"<td>{html.escape(unit)}</td></tr>")
    out.append("</table>")
    return "\n".join(out)


def write_html(path: Path, title: str, *, intro: str = "", rows: Sequence[Row] = (), figures: Sequence[Figure] = (),
               text: str = "") -> Path:
    """One self-contained page: the title, an introduction, the summary table (``rows``), ``text``
    (a printed table) as preformatted text, and every figure embedded as a data URI with its
    caption and axes."""
    body = [f"<h1>{html.escape(title)}</h1>"]
    nav = (["summary"] if rows else []) + (["printed output"] if text else []) + [f.title for f in figures]
    body.append("<nav>" + "".join(f'<a href="#{_anchor(n)}">{html.escape(n)}</a>' for n in nav) + "</nav>")
    if intro:
        body.append(f"<p>{html.escape(intro)}</p>")
    if rows:
        body.append(f'<h2 id="summary">summary</h2>\n{table_html(rows)}')
    if text:
        body.append(f'<h2 id="printed-output">printed output</h2>\n<pre>{html.escape(text)}</pre>')
    for f in figures:
        data = base64.b64encode(Path(f.path).read_bytes()).decode("ascii")
        axes = "; ".join(f.axes)
        body.append(f'<h2 id="{_anchor(f.title)}">{html.escape(f.title)}</h2>\n<figure>'
                    f'<img alt="{html.escape(f.title)}" src="data:image/png;base64,{data}">'
                    f"<figcaption>{html.escape(f.caption)} <span class=\"file\">({html.escape(Path(f.path).name)})</span>"
                    + (f'<br><span class="axes">axes: {html.escape(axes)}</span>' if axes else "")
                    + "</figcaption></figure>")
    page = (f'<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8"><title>{html.escape(title)}</title>'
            f"<style>{CSS}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")
    path = Path(path)
    path.write_text(page, encoding="utf-8")
    return path


# -- the demo's flight ---------------------------------------------------------------------------

def read_jsonl(path: Path) -> list[dict]:
    """The JSON objects of a JSON-lines file (unparsable lines, a torn last one, skipped)."""
    rows: list[dict] = []
    try:
        text = Path(path).read_text(errors="replace")
    except OSError:
        return rows
    for line in text.splitlines():
        try:
            rows.append(json.loads(line))
        except ValueError:
            pass
    return rows


def phase_marks(ob_events: Sequence[dict]) -> list[tuple[float, str]]:
    """(onboard time, name) of each phase start: the guidance's phases, and the autopilot's
    precision landing when it flies the landing."""
    marks = []
    for e in ob_events:
        if e["event"] == "phase":
            marks.append((e["t_s"], "hover (handover)" if e["to"] == "handover" else e["to"]))
        elif e["event"] == "landing_start" and e.get("mode") == "autopilot":
            marks.append((e["t_s"], "precision landing (autopilot)"))
    return marks


def phase_spans(ob_events: Sequence[dict], end_s: float | None = None,
                extra: Sequence[tuple[float, str]] = ()) -> list[tuple[float, float, str]]:
    """(start, end, name) per phase visit in onboard time; the last runs to the ground contact or
    the result (or ``end_s``). ``extra`` marks (time, name) are phases the onboard does not report."""
    marks = sorted([*phase_marks(ob_events), *extra], key=lambda m: m[0])
    end = next((e["t_s"] for e in ob_events if e["event"] in ("ground_contact", "result")), end_s)
    spans = []
    for i, (t, name) in enumerate(marks):
        t_next = marks[i + 1][0] if i + 1 < len(marks) else end
        if t_next is not None:
            spans.append((t, max(t, t_next), name))
    return spans


def phase_durations(spans: Sequence[tuple[float, float, str]]) -> dict[str, float]:
    """Simulated seconds spent in each phase (summed over visits), in order of first visit."""
    out: dict[str, float] = {}
    for t0, t1, name in spans:
        out[name] = out.get(name, 0.0) + (t1 - t0)
    return out


def onboard_to_sim_offset(ob_events: Sequence[dict], fc_events: Sequence[dict]) -> float:
    """Seconds to add to an onboard event's ``t_s`` to put it on the simulator's clock: from the
    autopilot-clock times the ``ekf`` events carry, else from the arm command both sides log."""
    d = [e["t_ap_s"] - e["t_s"] for e in ob_events if e["event"] == "ekf" and e.get("t_ap_s") is not None]
    if d:
        return float(np.median(d))
    ob_arm = next((e["t_s"] for e in ob_events if e["event"] == "command" and e.get("command") == "arm"
                   and e.get("result") == "accepted"), None)
    fc_arm = next((e["t_s"] for e in fc_events if e["event"] == "command" and e.get("command") == "MAV_CMD_COMPONENT_ARM_DISARM"
                   and e.get("result") == "MAV_RESULT_ACCEPTED"), None)
    return fc_arm - ob_arm if ob_arm is not None and fc_arm is not None else 0.0


@dataclass
class FlightLog:
    """What a demo run leaves for its report. ``pad_status`` are the demo's polls of the pad's
    ``/api/status``, each with ``wall_s`` (seconds since the demo started); ``marks`` are wall
    seconds since the start of named moments (``pad_ready``, ``takeoff``, ``touchdown``)."""

    truth: list[dict]
    ob_events: list[dict]
    fc_events: list[dict]
    pad_status: list[dict] = field(default_factory=list)
    pad_info: dict | None = None
    marks: dict[str, float] = field(default_factory=dict)
    speed: float = 1.0
    mode: str = "own"
    wall_s: float | None = None

    @classmethod
    def from_dir(cls, out: Path, **kw: Any) -> FlightLog:
        """The log a demo run left in ``out`` (its files; ``marks`` and the rest from ``kw``, else
        from an earlier ``summary.json``)."""
        out = Path(out)
        try:
            old = json.loads((out / "summary.json").read_text())
        except (OSError, ValueError):
            old = {}
        try:
            info = json.loads((out / "pad-info.json").read_text())
        except (OSError, ValueError):
            info = None
        kw.setdefault("marks", old.get("marks_wall_s") or {})
        kw.setdefault("speed", old.get("speed", 1.0))
        kw.setdefault("mode", old.get("mode", "own"))
        kw.setdefault("wall_s", old.get("wall_s"))
        return cls(truth=read_jsonl(out / "truth.jsonl"), ob_events=read_jsonl(out / "onboard.events.jsonl"),
                   fc_events=read_jsonl(out / "sim-fc.events.jsonl"), pad_status=read_jsonl(out / "pad-status.jsonl"),
                   pad_info=info, **kw)

    @property
    def result(self) -> dict:
        return next((e for e in reversed(self.ob_events) if e["event"] == "result"), {})

    @property
    def touchdown(self) -> dict | None:
        return next((e for e in self.fc_events if e["event"] == "touchdown"), None)

    @property
    def offset_s(self) -> float:
        """Onboard time + this = simulator time."""
        return onboard_to_sim_offset(self.ob_events, self.fc_events)

    def phases(self) -> list[tuple[float, float, str]]:
        """(start, end, name) of each phase on the simulator's clock: the onboard's phases, and
        when the autopilot flies the landing, ``landed`` from the simulator's touchdown on (the
        onboard reports no phases of the autopilot's landing)."""
        off = self.offset_s
        td = self.touchdown
        extra = [(td["t_s"] - off, "landed")] if td and self.mode == "autopilot" else []
        t_end = self.truth[-1]["t_s"] - off if self.truth else None
        spans = [(t0 + off, t1 + off, n) for t0, t1, n in phase_spans(self.ob_events, t_end, extra)]
        t_arm = next((r["t_s"] for r in self.truth if r.get("armed")), None)
        if spans and t_arm is not None and t_arm < spans[0][0]:
            spans.insert(0, (t_arm, spans[0][0], AUTOPILOT_TAKEOFF))
        return spans


def summarise(log: FlightLog) -> dict:
    """The figures of ``summary.json`` (simulated and wall seconds under separate keys)."""
    td, res = log.touchdown, log.result
    s: dict[str, Any] = {
        "outcome": res.get("outcome"), "reason": res.get("reason"), "mode": log.mode,
        "touchdown_error_cm": 100 * td["error_m"] if td else None,
        "touchdown_speed_mps": td["speed_mps"] if td else None,
        "max_height_m": 0.0, "max_horizontal_deviation_cm": None,
        "takeoff_max_deviation_cm": None, "landing_max_deviation_cm": None,
        "phase_durations_s": phase_durations(log.phases()),
        "wall_durations_s": {},
        "latency": res.get("latency") or {}, "speed": log.speed,
    }
    if log.truth:
        h = -np.array([r["z_m"] for r in log.truth])
        e = np.hypot([r["x_m"] for r in log.truth], [r["y_m"] for r in log.truth])
        air = h > AIRBORNE_HEIGHT_M
        top = float(h.max())
        near_top = h > top - 0.3
        i_top = int(np.argmax(near_top))
        i_top_end = int(len(h) - 1 - np.argmax(near_top[::-1]))
        s["max_height_m"] = top
        if air.any():
            s["max_horizontal_deviation_cm"] = 100 * float(e[air].max())
            up = air[: i_top + 1]
            s["takeoff_max_deviation_cm"] = 100 * float(e[: i_top + 1][up].max()) if up.any() else None
            land = air.copy()
            land[:i_top_end] = False
            s["landing_max_deviation_cm"] = 100 * float(e[land].max()) if land.any() else None
    lat = s["latency"]
    if log.mode == "autopilot":
        prec = s["phase_durations_s"].get("precision landing (autopilot)")
        n = lat.get("landing_targets")
        s["landing_target_rate_hz"] = n / prec if n and prec else None
    m = log.marks
    wall = s["wall_durations_s"]
    if "pad_up" in m:
        wall["pad service start"] = m["pad_up"]
    if "pad_up" in m and "pad_ready" in m:
        wall["pad warm-up"] = m["pad_ready"] - m["pad_up"]
    if "takeoff" in m and "touchdown" in m:
        wall["flight (arm to touchdown)"] = m["touchdown"] - m["takeoff"]
    if log.wall_s is not None:
        wall["whole demo"] = log.wall_s
    s["wall_s"] = log.wall_s
    s["marks_wall_s"] = dict(log.marks)
    last = log.pad_status[-1] if log.pad_status else None
    if last is not None:
        names = marker_names((log.pad_info or {}).get("markers", []))
        s["pad"] = {"state": last.get("state"), "total_power_w": last.get("total_power_w"),
                    "contrast_k": {names.get(mk["marker_id"], f"marker {mk['marker_id']}"): mk.get("contrast_k")
                                   for mk in last.get("markers", [])}}
    return s


def summary_rows(s: dict) -> list[Row]:
    """The summary table (printed by the demo and on the page): result, simulated seconds, wall
    seconds, latency, pad, each in its own labelled section."""
    rows: list[Row] = []
    r = "result"
    rows.append((r, "outcome", str(s.get("outcome") or "unknown (no result from the onboard)"), ""))
    if s.get("reason") and s.get("outcome") != "landed":
        rows.append((r, "reason", str(s["reason"]), ""))
    rows.append((r, "landing flown by", "tland's own guidance" if s.get("mode") != "autopilot" else
                 "the autopilot's precision landing", ""))
    if s.get("touchdown_error_cm") is not None:
        rows.append((r, "touchdown error", num(s["touchdown_error_cm"], 1), "cm"))
    else:
        rows.append((r, "touchdown error", "no touchdown", ""))
    if s.get("touchdown_speed_mps") is not None:
        rows.append((r, "touchdown speed", num(s["touchdown_speed_mps"], 2), "m/s"))
    rows.append((r, "largest horizontal deviation", num(s.get("max_horizontal_deviation_cm"), 1), "cm"))
    rows.append((r, "  during the takeoff", num(s.get("takeoff_max_deviation_cm"), 1), "cm"))
    rows.append((r, "  during the landing", num(s.get("landing_max_deviation_cm"), 1), "cm"))
    rows.append((r, "top height", num(s.get("max_height_m"), 2), "m"))
    sim = f"simulated time (the simulation ran at {s.get('speed', 1.0):g}x wall-clock speed)"
    for name, dur in (s.get("phase_durations_s") or {}).items():
        rows.append((sim, name, num(dur, 1), "s"))
    if s.get("phase_durations_s"):
        rows.append((sim, "all phases", num(sum(s["phase_durations_s"].values()), 1), "s"))
    for name, dur in (s.get("wall_durations_s") or {}).items():
        rows.append(("wall-clock time", name, num(dur, 1), "s"))
    lat = s.get("latency") or {}
    sec = "latency (wall) and rates (simulated)"
    if s.get("mode") == "autopilot":
        rows.append((sec, "frame to LANDING_TARGET p50", num(lat.get("frame_to_landing_target_p50_ms"), 1), "ms"))
        rows.append((sec, "frame to LANDING_TARGET p99", num(lat.get("frame_to_landing_target_p99_ms"), 1), "ms"))
        rows.append((sec, "LANDING_TARGET messages", num(lat.get("landing_targets"), 0), ""))
        rows.append((sec, "LANDING_TARGET rate", num(s.get("landing_target_rate_hz"), 1), "Hz"))
    elif lat:
        rows.append((sec, "frame to setpoint p50", num(lat.get("frame_to_setpoint_p50_ms"), 1), "ms"))
        rows.append((sec, "frame to setpoint p99", num(lat.get("frame_to_setpoint_p99_ms"), 1), "ms"))
        rows.append((sec, "setpoint rate", num(lat.get("setpoint_rate_sim_hz"), 1), "Hz"))
    pad = s.get("pad")
    if pad:
        rows.append(("pad (last reading)", "state", str(pad.get("state")), ""))
        for name, c in (pad.get("contrast_k") or {}).items():
            rows.append(("pad (last reading)", f"{name} contrast", num(c, 1, signed=True), "K"))
        rows.append(("pad (last reading)", "total power", num(pad.get("total_power_w"), 1), "W"))
    return rows


TEXT_VALUE_MAX = 24
"""Longer values (sentences) are not right-aligned in the printed table."""


def rows_text(rows: Sequence[Row], title: str = "") -> str:
    """The summary table as text: one block per section, values right-aligned."""
    w_label = max((len(r[1]) for r in rows), default=10)
    w_value = max((len(r[2]) for r in rows if len(r[2]) <= TEXT_VALUE_MAX), default=5)
    out = [title] if title else []
    section = None
    for sec, label, value, unit in rows:
        if sec != section:
            section = sec
            out.append(f"  {sec}:")
        if len(value) > TEXT_VALUE_MAX:  # a sentence (a reason): after the label, not aligned
            out.append(f"    {label:<{w_label}s}  {value} {unit}".rstrip())
        else:
            out.append(f"    {label:<{w_label}s}  {value:>{w_value}s} {unit}".rstrip())
    return "\n".join(out)


def flight_window(truth: Sequence[dict], lead_s: float = 2.0) -> tuple[float, float]:
    """Simulated seconds from shortly before arming to the end of the truth log (the minutes of
    start-up on the ground before it are not part of the flight)."""
    t_arm = next((r["t_s"] for r in truth if r.get("armed")), truth[0]["t_s"])
    return max(truth[0]["t_s"], t_arm - lead_s), truth[-1]["t_s"]


def _arrays(truth: Sequence[dict]) -> dict[str, np.ndarray]:
    return {k: np.array([r[k] for r in truth], dtype=float) for k in ("t_s", "x_m", "y_m", "z_m")}


def _phase_time_axes(fig, ax, spans, log) -> None:
    """Stacked axes over the flight's simulated time (shared x): the time axis, every panel shaded
    with the guidance phases (labelled once), the phase legend above, the layout left room for it."""
    ax[-1].set_xlabel("simulated time [s]")
    ax[-1].set_xlim(*flight_window(log.truth))
    for k, axis in enumerate(ax):
        shade_phases(axis, spans, label=k == 0)
    phase_legend(fig, spans)
    fig.tight_layout(rect=LEGEND_RECT)


def _ekf_end_s(log: FlightLog) -> float:
    """Where the EKF's curves end (simulated s): at touchdown. Standing on the pad the camera sees
    too little of it and the filter dead-reckons on the IMU alone; drawn on, its height climbed
    back up to 0.5 m in the demo's plot, which reads as the vehicle lifting off again."""
    td = log.touchdown
    return float(td["t_s"]) if td else math.inf


def plot_flight(log: FlightLog, out: Path, spans: Sequence[tuple[float, float, str]]) -> Figure | None:
    if not log.truth:
        return None
    plt = pyplot()
    a = _arrays(log.truth)
    t, h = a["t_s"], -a["z_m"]
    e_cm = 100 * np.hypot(a["x_m"], a["y_m"])
    fig, ax = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    ax[0].plot(t, h, "k", lw=1.2, label="truth")
    off = onboard_to_sim_offset(log.ob_events, log.fc_events)
    ekf = [e for e in log.ob_events if e["event"] == "ekf" and e["t_s"] + off <= _ekf_end_s(log)]
    if ekf:
        ax[0].plot([e["t_s"] + off for e in ekf], [-e["position_m"][2] for e in ekf], "C0--", lw=1.0,
                   label="EKF (first fix to touchdown)")
    ax[0].set_ylabel("height [m]")
    ax[0].legend(loc="center left", fontsize=8)
    ax[1].plot(t, e_cm, "k", lw=1.0)
    td = log.touchdown
    if td:
        ax[1].plot(td["t_s"], 100 * td["error_m"], "rx", ms=9, label=f"touchdown {num(100 * td['error_m'], 1)} cm")
        ax[1].legend(loc="upper right", fontsize=8)
    ax[1].set_ylabel("horizontal error [cm]")
    _phase_time_axes(fig, ax, spans, log)
    return save(fig, out / "flight.png", "flight: height and horizontal error",
                "Truth from the simulator (10 Hz): the height above the pad and the horizontal distance from "
                "the landing point; the EKF's height from its first fix to touchdown. Shaded: the phases the onboard "
                "reported, moved onto the simulator's clock; before them the autopilot's own takeoff.")


def _draw_markers(ax: Any, markers: Sequence[dict], names: dict[int, str]) -> None:
    from matplotlib.patches import Rectangle

    for m in markers:
        size = m["size_m"] + 2 * m.get("margin_m", 0.0)
        x, y = m["x_m"], m["y_m"]
        hot = m.get("polarity", "hot") == "hot"
        ax.add_patch(Rectangle((100 * (y - size / 2), 100 * (x - size / 2)), 100 * size, 100 * size,
                               facecolor="#f4a582" if hot else "#92c5de", edgecolor="#b2182b" if hot else "#2166ac",
                               lw=0.8, alpha=0.45, zorder=1))
        ax.annotate(names.get(m["marker_id"], str(m["marker_id"])), (100 * y, 100 * (x + size / 2)),
                    ha="center", va="bottom", fontsize=7, zorder=3, annotation_clip=True)


def plot_track(log: FlightLog, out: Path) -> Figure | None:
    if not log.truth:
        return None
    plt = pyplot()
    from matplotlib.patches import Rectangle

    a = _arrays(log.truth)
    h = -a["z_m"]
    air = h > AIRBORNE_HEIGHT_M
    x_cm, y_cm = 100 * a["x_m"], 100 * a["y_m"]
    markers = (log.pad_info or {}).get("markers", [])
    names = marker_names(markers)
    fig, ax = plt.subplots(1, 2, figsize=(11, 5.4))
    half = 50 * PAD_SIZE_M
    for k, axis in enumerate(ax):
        axis.add_patch(Rectangle((-half, -half), 2 * half, 2 * half, fill=False, color="k", lw=1.0, zorder=1))
        _draw_markers(axis, markers, names)
        axis.plot(y_cm, x_cm, color="#bbbbbb", lw=0.8, zorder=2, label="path (dots: airborne, by height)")
        if air.any():
            sc = axis.scatter(y_cm[air], x_cm[air], c=h[air], s=4, cmap="viridis", zorder=2)
        axis.plot(y_cm[0], x_cm[0], "o", mfc="none", mec="C0", ms=8, zorder=4, label="start")
        axis.plot(0, 0, "k+", ms=14, zorder=4, label="landing point")
        td = log.touchdown
        if td:
            axis.plot(100 * td["y_m"], 100 * td["x_m"], "rx", ms=10, mew=2, zorder=5,
                      label=f"touchdown {num(100 * td['error_m'], 1)} cm")
        axis.set_aspect("equal")
        axis.set_xlabel("pad y (right) [cm]")
        axis.set_ylabel("pad x (pad north) [cm]")
    ax[0].set_xlim(-half - 5, half + 5)
    ax[0].set_ylim(-half - 5, half + 5)
    ax[0].set_title("the whole pad (1 m x 1 m)", fontsize=9)
    pts_x = np.concatenate([x_cm, [0.0]])
    pts_y = np.concatenate([y_cm, [0.0]])
    span = max(float(np.ptp(pts_x)), float(np.ptp(pts_y)), 2.0)
    cx, cy = 0.5 * (pts_x.max() + pts_x.min()), 0.5 * (pts_y.max() + pts_y.min())
    r = 0.5 * span * 1.25
    ax[1].set_xlim(cy - r, cy + r)
    ax[1].set_ylim(cx - r, cx + r)
    ax[1].set_title(f"zoomed to the track ({num(span, 1)} cm across); markers to scale", fontsize=9)
    from matplotlib.patches import Patch

    handles, _ = ax[1].get_legend_handles_labels()
    handles.append(Patch(facecolor="#f4a582", edgecolor="#b2182b", alpha=0.45, label="heated marker (to scale)"))
    ax[1].legend(handles=handles, loc="upper right", fontsize=7)
    if air.any():
        fig.colorbar(sc, ax=ax[1], label="height [m]", shrink=0.8)
    fig.tight_layout()
    return save(fig, out / "track.png", "track over the pad",
                "The vehicle's true position seen from above (x pad north up, y right), coloured by height "
                "while airborne; the pad's edge and its heated markers drawn to scale (red: hot).")


def plot_estimate_error(log: FlightLog, out: Path, spans: Sequence[tuple[float, float, str]]) -> Figure | None:
    ekf = [e for e in log.ob_events if e["event"] == "ekf"]
    if not ekf or not log.truth:
        return None
    plt = pyplot()
    a = _arrays(log.truth)
    off = onboard_to_sim_offset(log.ob_events, log.fc_events)
    t = np.array([e["t_s"] for e in ekf]) + off
    inside = (t >= a["t_s"][0]) & (t <= min(a["t_s"][-1], _ekf_end_s(log)))
    if not inside.any():
        return None
    t = t[inside]
    est = np.array([e["position_m"] for e in ekf])[inside]
    sig = np.array([e["sigma_m"] for e in ekf])[inside]
    air = -np.interp(t, a["t_s"], a["z_m"]) > AIRBORNE_HEIGHT_M
    fig, ax = plt.subplots(3, 1, figsize=(9, 7.5), sharex=True)
    axes = (("x (pad north)", "x_m"), ("y (right)", "y_m"), ("z (down)", "z_m"))
    for k, (name, key) in enumerate(axes):
        truth = np.interp(t, a["t_s"], a[key])
        err_cm = 100 * (est[:, k] - truth)
        ax[k].fill_between(t, -100 * sig[:, k], 100 * sig[:, k], color="C0", alpha=0.2, lw=0, label="EKF 1-sigma")
        ax[k].plot(t, err_cm, "C0", lw=0.9, label="estimate - truth")
        ax[k].axhline(0.0, color="k", lw=0.5)
        ax[k].set_ylabel(f"{name} error [cm]")
        # the scale from the airborne part: on the ground the camera sees too little and the band widens
        sel = air if air.any() else np.ones_like(air)
        lim = max(float(np.percentile(np.abs(err_cm[sel]), 99)), float(np.percentile(100 * sig[sel, k], 95)), 1.0) * 1.5
        ax[k].set_ylim(-lim, lim)
    ax[0].legend(loc="lower left", fontsize=8)
    _phase_time_axes(fig, ax, spans, log)
    return save(fig, out / "estimate_error.png", "EKF estimate minus truth",
                "The onboard EKF's position (5 Hz ekf events, from its first fix to touchdown) minus the simulator's truth, "
                "per axis of the pad frame, with the EKF's own 1-sigma band: an honest filter keeps the error "
                "inside the band about two thirds of the time. The vertical scale is set by the airborne part "
                "(99th percentile of the error): on the ground the camera sees too little of the pad and the "
                "band widens beyond it.")


def plot_pad(log: FlightLog, out: Path) -> Figure | None:
    polls = [p for p in log.pad_status if p.get("markers")]
    if not polls:
        return None
    plt = pyplot()
    names = marker_names((log.pad_info or {}).get("markers", []))
    t = np.array([p["wall_s"] for p in polls])
    fig, ax = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    ids = sorted({m["marker_id"] for p in polls for m in p["markers"]})
    for k, mid in enumerate(ids):
        c = [next((m.get("contrast_k") for m in p["markers"] if m["marker_id"] == mid), None) for p in polls]
        c = np.array([np.nan if v is None else v for v in c], dtype=float)
        target = next((m.get("target_contrast_k") for m in polls[-1]["markers"] if m["marker_id"] == mid), None)
        ax[0].plot(t, c, f"C{k}", lw=1.2, label=names.get(mid, f"marker {mid}"))
        if target is not None:
            ax[0].axhline(target, color=f"C{k}", lw=0.6, ls=":")
        pw = [next((m.get("power_w", 0.0) for m in p["markers"] if m["marker_id"] == mid), 0.0) for p in polls]
        ax[1].plot(t, pw, f"C{k}", lw=0.8, label=names.get(mid, f"marker {mid}"))
    lo, hi = ax[0].get_ylim()
    ax[0].set_ylim(min(lo, 0.0), max(hi, 0.0) * 1.1)  # from zero: small wiggles must not look like swings
    ax[0].set_ylabel("contrast (face - background) [K]")
    ax[0].legend(loc="lower right", fontsize=8, ncol=2, title="dotted: target", title_fontsize=7)
    ax[1].plot(t, [p.get("total_power_w", 0.0) for p in polls], "k", lw=1.4, label="total")
    budget = polls[-1].get("budget_w")
    if budget:
        ax[1].axhline(budget, color="r", lw=0.8, ls="--", label=f"budget {num(budget, 0)} W")
    ax[1].set_ylabel("power [W]")
    ax[1].set_xlabel("wall time since the demo started [s]")
    ax[1].legend(loc="upper right", fontsize=8, ncol=3)
    states = [p.get("state") for p in polls]
    state_colours = {"WARMING": "#fde2c4", "READY": "#d8f0d0", "DEGRADED": "#f6d0e0", "FAULT": "#f7c6c6",
                     "OFF": "#eeeeee", "STALE": "#eeeeee"}
    i0 = 0
    for i in range(1, len(states) + 1):
        if i == len(states) or states[i] != states[i0]:
            t1 = t[i] if i < len(states) else t[-1]
            for axis in ax:
                axis.axvspan(t[i0], t1, color=state_colours.get(states[i0], "#eeeeee"), lw=0, zorder=0)
            if t1 - t[i0] > 0.06 * max(t[-1] - t[0], 1e-9):
                ax[0].text(0.5 * (t[i0] + t1), 0.98, f"pad {states[i0]}", transform=ax[0].get_xaxis_transform(),
                           ha="center", va="top", fontsize=7)
            i0 = i
    for key, label in (("takeoff", "arm"), ("touchdown", "touchdown")):
        if key in log.marks:
            for axis in ax:
                axis.axvline(log.marks[key], color="k", lw=0.7, ls="--")
            ax[1].text(log.marks[key], 0.02, f" {label}", transform=ax[1].get_xaxis_transform(), fontsize=7,
                       rotation=90, va="bottom")
    fig.tight_layout()
    return save(fig, out / "pad.png", "pad: marker contrast and power",
                "The pad's own status (polled by the demo about once a second): each marker's contrast against "
                "the background with its target, and the heating power per marker and in total. Wall time: the "
                "pad's plant runs at its own speed-up (--pad-time-scale).")


def plot_latency(log: FlightLog, out: Path) -> Figure | None:
    samples = log.result.get("latency_samples_ms") or {}
    key, what = (("frame_to_landing_target_ms", "frame to LANDING_TARGET") if log.mode == "autopilot"
                 else ("frame_to_setpoint_ms", "frame to setpoint"))
    v = np.array(samples.get(key) or [], dtype=float)
    if not v.size:
        return None
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(8, 4))
    hi = float(np.percentile(v, 99.5))
    bins = np.linspace(0.0, max(hi * 1.05, 1.0), 40)
    ax.hist(np.clip(v, 0, bins[-1]), bins=bins, color="C0")
    lat = log.result.get("latency") or {}
    for q, ls in ((50, "-"), (99, "--")):
        p = lat.get(f"{key[:-3]}_p{q}_ms")  # the summary's own figure, so the two never differ
        p = float(np.percentile(v, q)) if p is None else float(p)
        ax.axvline(p, color="k", ls=ls, lw=0.9, label=f"p{q} {num(p, 1)} ms")
    ax.set_xlabel(f"{what} latency (wall) [ms]")
    ax.set_ylabel("fixes [count]")
    ax.legend(fontsize=8)
    counted = "LANDING_TARGETs sent" if log.mode == "autopilot" else "fused fixes"
    ax.set_title(f"{v.size} {counted}; the last bin holds everything beyond it", fontsize=9)
    fig.tight_layout()
    return save(fig, out / "latency.png", "latency: frame to command",
                f"Wall milliseconds from a camera frame's capture to the first {'LANDING_TARGET' if log.mode == 'autopilot' else 'velocity setpoint'} "
                "that used its fix.")


def write_report(out: Path, log: FlightLog, title: str = "tland demo") -> dict:
    """``summary.json``, the plots and ``report.html`` in ``out``; returns the summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(log)
    spans = log.phases()
    figures = [f for f in (plot_flight(log, out, spans), plot_track(log, out), plot_estimate_error(log, out, spans),
                           plot_pad(log, out), plot_latency(log, out)) if f is not None]
    summary["plots"] = [f.path.name for f in figures]
    summary["report"] = "report.html"
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=str))
    rows = summary_rows(summary)
    write_html(out / "report.html", f"{title}: {summary.get('outcome')}", rows=rows, figures=figures,
               intro=f"{'Own guidance' if log.mode != 'autopilot' else 'Autopilot precision landing'}, "
                     f"simulation speed x{log.speed:g}. Flight plots in simulated seconds, the pad's in wall "
                     "seconds; the logs and event files are beside this page.")
    return summary


# -- experiments ---------------------------------------------------------------------------------

def write_experiment_report(out: Path, title: str, text: str, *, since_s: float = 0.0, intro: str = "") -> Path:
    """``report.html`` for an experiment: its printed table and the PNGs it wrote into ``out``
    since ``since_s`` (epoch seconds; older PNGs there belong to an earlier run)."""
    return write_html(Path(out) / "report.html", title, intro=intro, text=text,
                      figures=figures_from_dir(out, since_s=since_s))


class _Tee(io.TextIOBase):
    """Writes go to ``stream`` and are kept."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream
        self.kept = io.StringIO()

    def write(self, text: str) -> int:
        self.kept.write(text)
        return self.stream.write(text)

    def flush(self) -> None:
        self.stream.flush()


@contextlib.contextmanager
def captured_stdout() -> Iterator[io.StringIO]:
    """What is printed inside still reaches ``sys.stdout`` and is also kept (``.getvalue()``),
    for a report of code that prints its tables as it goes."""
    tee = _Tee(sys.stdout)
    with contextlib.redirect_stdout(tee):
        yield tee.kept
