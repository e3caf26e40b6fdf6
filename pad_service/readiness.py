"""Thermal readiness: may a vehicle land on this pad right now?

The decision is a pure function, :func:`assess`, of one snapshot of the pad
(:class:`ReadinessInputs`) and a small memory of the previous call (:class:`ReadinessMemory`:
since when each marker has held its contrast, and its contrast rate). :class:`ReadinessTracker`
is the thin stateful wrapper the service uses.

For marker i with polarity s_i (+1 hot, -1 cold), face temperature T_i and background T_bg
(the MLX90614 looking at the ground), the signed contrast is c_i = T_i - T_bg and the effective
contrast e_i = s_i * c_i. A marker is *at contrast* when c_target - tolerance <= e_i <= c_target + max_excess_k (entering the band
takes ``hysteresis_k`` more than the lower edge), and
*held* when it has been at contrast without a break for ``hold_s``.

State, first match wins (a later state is never claimed while an earlier one applies):

    STALE     no firmware data, or the last good poll is older than ``stale_after_s``
    FAULT     a latched firmware fault (pad-wide or on a required marker)
    OFF       heating is off (operator, standby, budget policy)
    DEGRADED  background unknown, a required marker disabled or without a face reading,
              supply power (INA226) and firmware power disagree by more than
              ``power_mismatch_w``, a required marker lost its contrast after the pad was
              READY, or cannot reach it (its distance to the band has not shrunk by 0.2 K
              within ``converge_timeout_s``)
    WARMING   a required marker is not yet held at contrast
    READY     every required marker held at contrast; nothing above applies

``time_to_ready_s`` (while WARMING) is the largest over required markers of
(distance to the tolerance band) / (contrast rate toward it) + the hold time still needed.
That raw figure is a linear extrapolation: it starts high while the drive ramps up and falls fast
once the markers heat, so the published value is :func:`smooth_eta` of it, a countdown that
follows the raw figure down (time constant ``ETA_TAU_S``) and never goes up, except for a
setback (the raw figure more than ``ETA_SETBACK_FRAC`` of the countdown plus ``ETA_SETBACK_S``
above it, e.g. a budget cut), where it jumps to the new figure once.
Times here are the thermal clock's seconds: simulated seconds when padfw-sim runs time-scaled
(the service divides ``time_to_ready_s`` by the time scale before publishing it, so
``PadStatus.time_to_ready_s`` is always real seconds).
"""

from __future__ import annotations

import dataclasses
import math

from protocol.messages import PadState, Polarity

RATE_SMOOTHING = 0.3  # EWMA weight of the newest contrast-rate sample
MIN_RATE_K_PER_S = 1e-3  # below this no time to ready is estimated
PROGRESS_K = 0.2  # closing the gap by less than this in converge_timeout_s: "cannot reach"
ETA_TAU_S = 3.0  # time constant of the countdown following the raw time to ready down (thermal s)
ETA_SETBACK_S = 10.0  # the raw time to ready this far above the countdown, plus ETA_SETBACK_FRAC
ETA_SETBACK_FRAC = 0.5  # of it, is a setback: the countdown restarts from the raw figure


@dataclasses.dataclass(frozen=True, kw_only=True)
class ReadinessConfig:
    contrast_target_k: float = 8.0
    tolerance_k: float = 1.0
    hold_s: float = 3.0
    stale_after_s: float = 1.0
    power_mismatch_w: float = 1.0
    converge_timeout_s: float = 120.0
    hysteresis_k: float = 0.3
    """A marker enters the band only ``hysteresis_k`` inside its lower edge and leaves it at the
    edge, so sensor noise at the boundary does not flap the state."""
    max_excess_k: float = 40.0
    """How far beyond the target a contrast may be and still count. More contrast only makes a
    marker easier to see (a cold channel over sun-heated ground sits passively at the air
    temperature, well beyond its target), so by default only absurd readings are refused."""

    def __post_init__(self) -> None:
        for name in ("contrast_target_k", "tolerance_k", "stale_after_s", "power_mismatch_w", "converge_timeout_s", "max_excess_k"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 <= self.hysteresis_k < self.tolerance_k:
            raise ValueError(f"hysteresis_k must be in [0, tolerance_k), got {self.hysteresis_k}")
        if self.hold_s < 0:
            raise ValueError(f"hold_s must be >= 0, got {self.hold_s}")
        if self.tolerance_k >= self.contrast_target_k:
            raise ValueError(f"tolerance_k ({self.tolerance_k}) must be smaller than contrast_target_k ({self.contrast_target_k})")


@dataclasses.dataclass(frozen=True, kw_only=True)
class MarkerSample:
    marker_id: int
    polarity: Polarity = Polarity.HOT
    required: bool = True
    enabled: bool = True
    face_temp_c: float | None = None
    faults: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True, kw_only=True)
class ReadinessInputs:
    t_s: float
    """Thermal-clock time of this snapshot."""
    data_age_s: float | None
    """Seconds (real) since the last good firmware poll; None = never had one."""
    heating_on: bool
    background_temp_c: float | None
    markers: tuple[MarkerSample, ...]
    faults: tuple[str, ...] = ()
    """Latched pad-wide faults (firmware fault bits by name)."""
    firmware_power_w: float | None = None
    supply_power_w: float | None = None
    problems: tuple[str, ...] = ()
    """Other reasons that make the data untrustworthy (e.g. the INA226 failed): DEGRADED."""
    off_reason: str = "heating is off"
    contrast_target_k: float | None = None
    """Overrides the config's target (the operator's contrast control)."""


@dataclasses.dataclass(frozen=True)
class _MarkerMemory:
    held_since_s: float | None = None
    last_t_s: float | None = None
    last_effective_k: float | None = None
    rate_k_per_s: float | None = None
    best_gap_k: float | None = None
    """While short of the band: the smallest distance to it so far, and when it last shrank."""
    progress_t_s: float | None = None


@dataclasses.dataclass(frozen=True)
class ReadinessMemory:
    markers: dict[int, _MarkerMemory] = dataclasses.field(default_factory=dict)
    was_ready: bool = False
    eta_s: float | None = None
    """The time to ready last published, and the thermal time it was published at."""
    eta_t_s: float | None = None


@dataclasses.dataclass(frozen=True, kw_only=True)
class MarkerReadiness:
    marker_id: int
    contrast_k: float | None
    at_contrast: bool
    held: bool


@dataclasses.dataclass(frozen=True, kw_only=True)
class Readiness:
    state: PadState
    reasons: tuple[str, ...]
    time_to_ready_s: float | None
    markers: dict[int, MarkerReadiness]
    contrast_target_k: float

    @property
    def ready(self) -> bool:
        return self.state is PadState.READY


def effective_contrast_k(face_temp_c: float, background_temp_c: float, polarity: Polarity) -> float:
    sign = 1.0 if polarity is Polarity.HOT else -1.0
    return sign * (face_temp_c - background_temp_c)


def _k(kelvin: float) -> str:
    """A contrast in words, to 0.1 K, never "-0.0" (a face a hair below the ground at warm-up)."""
    return f"{round(kelvin, 1) + 0.0:.1f}"


def _finite(x: float | None) -> bool:
    return x is not None and math.isfinite(x)


def smooth_eta(prev_eta_s: float | None, prev_t_s: float | None, raw_eta_s: float | None, t_s: float) -> float | None:
    """The time to ready to publish at ``t_s``, from the one published at ``prev_t_s`` and the raw
    estimate now (all thermal seconds; None = no estimate). With the countdown
    c = max(0, prev - (t - t_prev)) and the gain k = 1 - exp(-(t - t_prev) / ETA_TAU_S):

        raw > (1 + ETA_SETBACK_FRAC) c + ETA_SETBACK_S      ->  raw          (setback)
        raw < c                                             ->  c + k (raw - c)
        otherwise                                           ->  c            (never up)
    """
    if raw_eta_s is None or not math.isfinite(raw_eta_s):
        return None
    raw = max(0.0, raw_eta_s)
    if prev_eta_s is None or prev_t_s is None:
        return raw
    dt = max(0.0, t_s - prev_t_s)
    countdown = max(0.0, prev_eta_s - dt)
    if raw > (1.0 + ETA_SETBACK_FRAC) * countdown + ETA_SETBACK_S:
        return raw
    if raw < countdown:
        return countdown + (1.0 - math.exp(-dt / ETA_TAU_S)) * (raw - countdown)
    return countdown


def assess(inputs: ReadinessInputs, memory: ReadinessMemory, config: ReadinessConfig) -> tuple[Readiness, ReadinessMemory]:
    """Decide the pad state from one snapshot; returns the result and the memory for next time."""
    target = inputs.contrast_target_k if inputs.contrast_target_k is not None else config.contrast_target_k
    tol = min(config.tolerance_k, 0.5 * target)
    bg = inputs.background_temp_c if _finite(inputs.background_temp_c) else None
    t = inputs.t_s
    stale = inputs.data_age_s is None or not (inputs.data_age_s <= config.stale_after_s)

    new_mem: dict[int, _MarkerMemory] = {}
    per_marker: dict[int, MarkerReadiness] = {}
    etas: list[float | None] = []
    short: list[str] = []
    diverging: list[str] = []
    for m in inputs.markers:
        old = memory.markers.get(m.marker_id, _MarkerMemory())
        eff = None
        if not stale and bg is not None and _finite(m.face_temp_c) and m.enabled and not m.faults:
            eff = effective_contrast_k(m.face_temp_c, bg, m.polarity)  # type: ignore[arg-type]
        if eff is None:
            new_mem[m.marker_id] = _MarkerMemory()
            per_marker[m.marker_id] = MarkerReadiness(
                marker_id=m.marker_id, contrast_k=None if eff is None else eff, at_contrast=False, held=False)
            if m.required:
                etas.append(None)
            continue
        low, high = target - tol, target + max(tol, config.max_excess_k)
        was_at = old.held_since_s is not None
        enter_low = low if was_at else min(low + config.hysteresis_k, target)
        at = enter_low <= eff <= high
        held_since = (old.held_since_s if old.held_since_s is not None else t) if at else None
        held = at and (t - held_since) >= config.hold_s  # type: ignore[operator]
        rate = old.rate_k_per_s
        if old.last_t_s is not None and old.last_effective_k is not None and t > old.last_t_s:
            sample = (eff - old.last_effective_k) / (t - old.last_t_s)
            rate = sample if rate is None else (1 - RATE_SMOOTHING) * rate + RATE_SMOOTHING * sample
        below = eff < enter_low
        gap = max(0.0, enter_low - eff if below else eff - high)  # distance to the band
        best_gap, progress_t = None, None
        if not at:
            best_gap, progress_t = old.best_gap_k, old.progress_t_s
            if best_gap is None or progress_t is None or gap < best_gap - PROGRESS_K:
                best_gap, progress_t = gap, t
        new_mem[m.marker_id] = _MarkerMemory(held_since, t, eff, rate, best_gap, progress_t)
        sign = 1.0 if m.polarity is Polarity.HOT else -1.0
        per_marker[m.marker_id] = MarkerReadiness(marker_id=m.marker_id, contrast_k=sign * eff, at_contrast=at, held=held)
        if not m.required:
            continue
        if at:
            etas.append(max(0.0, config.hold_s - (t - held_since)))  # type: ignore[operator]
            if not held:
                short.append(f"marker {m.marker_id} at contrast, holding ({t - held_since:.1f}/{config.hold_s:g} s)")  # type: ignore[operator]
            continue
        toward = (rate if below else -rate) if rate is not None else None
        if toward is not None and toward > MIN_RATE_K_PER_S:
            etas.append(gap / toward + config.hold_s)
        else:
            etas.append(None)
        where = "below" if below else "above"
        short.append(f"marker {m.marker_id} contrast {_k(eff)} K {where} target {target:g} K (band {low:g}..{high:g} K)")
        if progress_t is not None and t - progress_t >= config.converge_timeout_s:
            diverging.append(f"marker {m.marker_id} cannot reach its contrast "
                             f"(stuck at {_k(eff)} K, no progress for {t - progress_t:.0f} s)")

    reasons: list[str] = []
    state: PadState
    if stale:
        state = PadState.STALE
        reasons.append("no data from the pad firmware" if inputs.data_age_s is None
                       else f"firmware data is {inputs.data_age_s:.1f} s old (limit {config.stale_after_s:g} s)")
    else:
        marker_faults = [f"marker {m.marker_id}: {f}" for m in inputs.markers if m.required for f in m.faults]
        if inputs.faults or marker_faults:
            state = PadState.FAULT
            reasons += [f"fault: {f}" for f in inputs.faults] + [f"fault {f}" for f in marker_faults]
        elif not inputs.heating_on:
            state = PadState.OFF
            reasons.append(inputs.off_reason)
        else:
            degraded: list[str] = list(inputs.problems)
            if bg is None:
                degraded.append("background temperature unknown (MLX90614)")
            for m in inputs.markers:
                if m.required and not m.enabled:
                    degraded.append(f"required marker {m.marker_id} is disabled")
                elif m.required and not _finite(m.face_temp_c):
                    degraded.append(f"marker {m.marker_id} has no face temperature")
            if _finite(inputs.supply_power_w) and _finite(inputs.firmware_power_w):
                diff = abs(inputs.supply_power_w - inputs.firmware_power_w)  # type: ignore[operator]
                if diff > config.power_mismatch_w:
                    degraded.append(
                        f"supply power {inputs.supply_power_w:.2f} W (INA226) disagrees with firmware "
                        f"{inputs.firmware_power_w:.2f} W by {diff:.2f} W (limit {config.power_mismatch_w:g} W)")
            lost = [r for r in short if memory.was_ready and "holding" not in r]
            degraded += [f"lost contrast: {r}" for r in lost] + diverging
            if degraded:
                state = PadState.DEGRADED
                reasons += degraded + [r for r in short if r not in lost]
            elif short:
                state = PadState.WARMING
                reasons += short
            else:
                state = PadState.READY
    ready = state is PadState.READY
    raw_eta = None
    if state is PadState.WARMING and etas and all(e is not None for e in etas):
        raw_eta = max(e for e in etas if e is not None)
    eta = smooth_eta(memory.eta_s, memory.eta_t_s, raw_eta, t)
    # The pad was READY: a marker that drops out afterwards is a loss (DEGRADED), until the pad
    # leaves the heating states (off, stale, fault) and warms up again from scratch.
    was_ready = ready or (memory.was_ready and state is PadState.DEGRADED)
    result = Readiness(state=state, reasons=tuple(reasons), time_to_ready_s=eta, markers=per_marker,
                       contrast_target_k=target)
    return result, ReadinessMemory(markers=new_mem, was_ready=was_ready, eta_s=eta, eta_t_s=None if eta is None else t)


class ReadinessTracker:
    """Holds the memory between calls of :func:`assess`."""

    def __init__(self, config: ReadinessConfig):
        self.config = config
        self._memory = ReadinessMemory()

    def update(self, inputs: ReadinessInputs) -> Readiness:
        result, self._memory = assess(inputs, self._memory, self.config)
        return result

    def peek(self, inputs: ReadinessInputs) -> Readiness:
        """The decision for ``inputs`` without keeping its memory (between two fresh samples)."""
        result, _ = assess(inputs, self._memory, self.config)
        return result

    def reset(self, *, keep_was_ready: bool = False) -> None:
        """Forget every marker's history. With ``keep_was_ready`` a pad that was READY stays
        DEGRADED (contrast lost) until its markers are at contrast again: a polarity flip forced
        by a warmer ground is a loss of contrast, not a warm-up from cold."""
        self._memory = ReadinessMemory(was_ready=keep_was_ready and self._memory.was_ready)
