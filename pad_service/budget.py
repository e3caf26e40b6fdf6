"""Power budget policy: how the pad spends its 10 W.

The policy decides, the firmware enforces: :func:`plan_budget` returns a :class:`BudgetPlan`
(total power limit, and per channel enable, polarity, contrast target and priority weight);
the service writes it to the firmware's holding registers, and the firmware shares the limit by
those weights whenever demand exceeds it (and clamps the limit to 10 W whatever we write).

Without a landing session (``IdleMode``):
    off        every channel off
    keep-warm  all markers at ``keep_warm_contrast_k`` within ``keep_warm_w`` (fast to ready)
    ready      full contrast, full budget: the pad is always ready (the paper's pad)

With a session, the vehicle's phase hints (height) pick a band (paper section 4.3: the detector
uses blobs only from 4 m, blobs and ArUco between 1 and 4 m, ArUco only below 1 m):
    HIGH (>= 4 m)  blobs favoured, and the plate (which the camera sees as one more blob) next
    MID  (1-4 m)   all markers equal
    LOW  (< 1 m)   the ArUco plate favoured

Polarity. A face at contrast c against background T_bg sits at T_bg + s c; holding it costs,
in steady state, roughly P = G |T_face - T_amb| / COP with G the marker's thermal conductance to
the air and back through its module, and COP the Peltier's heating (> 1: Joule heat helps) or
cooling (< 1) coefficient of performance. When a warm background (sun-heated ground, a warm
roof) makes the heated estimate exceed the budget and the cooled one is cheaper, every marker
switches to COLD; it switches back when the heated estimate falls below ``hot_return_fraction``
of the budget (hysteresis, so the pattern's polarity does not flicker under a vehicle).
"""

from __future__ import annotations

import dataclasses
import enum

from protocol.messages import MarkerKind, PadInfo, Polarity, VehiclePhase

MAX_POWER_W = 10.0


class IdleMode(str, enum.Enum):
    OFF = "off"
    KEEP_WARM = "keep-warm"
    READY = "ready"


class HeightBand(str, enum.Enum):
    HIGH = "high"
    MID = "mid"
    LOW = "low"


@dataclasses.dataclass(frozen=True, kw_only=True)
class BudgetConfig:
    total_w: float = MAX_POWER_W
    idle: IdleMode = IdleMode.READY
    keep_warm_w: float = 4.0
    keep_warm_contrast_k: float = 4.0
    high_band_m: float = 4.0
    low_band_m: float = 1.0
    favoured_weight: int = 200
    second_weight: int = 120
    normal_weight: int = 100
    disfavoured_weight: int = 40
    # Steady-state conductance of a marker face to ambient, W/K (convection + radiation +
    # back-leak through the module: ~0.11 W/K for a 20x20 mm module, ~0.57 W/K for 40x40 mm).
    blob_conductance_w_per_k: float = 0.13
    plate_conductance_w_per_k: float = 0.75
    heat_cop: float = 1.6
    cool_cop: float = 0.55
    hot_return_fraction: float = 0.8

    def __post_init__(self) -> None:
        if not 0 < self.total_w <= MAX_POWER_W:
            raise ValueError(f"total_w must be in (0, {MAX_POWER_W}] W, got {self.total_w}")
        if not 0 <= self.keep_warm_w <= self.total_w:
            raise ValueError(f"keep_warm_w must be in [0, total_w={self.total_w}] W, got {self.keep_warm_w}")
        if not self.keep_warm_contrast_k > 0:
            raise ValueError(f"keep_warm_contrast_k must be > 0, got {self.keep_warm_contrast_k}")
        if not 0 < self.low_band_m < self.high_band_m:
            raise ValueError(f"need 0 < low_band_m < high_band_m, got {self.low_band_m}, {self.high_band_m}")
        for name in ("heat_cop", "cool_cop", "blob_conductance_w_per_k", "plate_conductance_w_per_k"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.hot_return_fraction < 1:
            raise ValueError(f"hot_return_fraction must be in (0, 1), got {self.hot_return_fraction}")


@dataclasses.dataclass(frozen=True, kw_only=True)
class ChannelCommand:
    channel: int
    marker_id: int
    enabled: bool
    polarity: Polarity
    contrast_k: float
    priority: int


@dataclasses.dataclass(frozen=True, kw_only=True)
class BudgetPlan:
    power_limit_w: float
    channels: tuple[ChannelCommand, ...]
    heating_on: bool
    band: HeightBand | None
    polarity: Polarity
    reason: str
    estimated_power_w: dict[str, float]

    def channel(self, channel: int) -> ChannelCommand:
        for c in self.channels:
            if c.channel == channel:
                return c
        raise KeyError(channel)


_HIGH_PHASES = {VehiclePhase.TAKEOFF, VehiclePhase.ACQUIRE, VehiclePhase.CLIMB, VehiclePhase.DIVERT, VehiclePhase.HOLD}
_LOW_PHASES = {VehiclePhase.REFINE, VehiclePhase.TOUCHDOWN, VehiclePhase.LANDED}


def height_band(height_m: float | None, phase: VehiclePhase | None, cfg: BudgetConfig) -> HeightBand:
    if height_m is not None:
        if height_m >= cfg.high_band_m:
            return HeightBand.HIGH
        return HeightBand.LOW if height_m < cfg.low_band_m else HeightBand.MID
    if phase in _LOW_PHASES:
        return HeightBand.LOW
    if phase in _HIGH_PHASES:
        return HeightBand.HIGH
    return HeightBand.MID


def estimate_power_w(pad: PadInfo, cfg: BudgetConfig, *, polarity: Polarity, contrast_k: float,
                     background_c: float, ambient_c: float) -> float:
    """Steady-state electrical power to hold every marker at ``contrast_k`` with ``polarity``."""
    total = 0.0
    sign = 1.0 if polarity is Polarity.HOT else -1.0
    for m in pad.markers:
        g = cfg.plate_conductance_w_per_k if m.kind is MarkerKind.ARUCO else cfg.blob_conductance_w_per_k
        lift_k = background_c + sign * contrast_k - ambient_c  # face above (+) or below (-) the air
        if polarity is Polarity.COLD and lift_k >= 0:
            continue  # a cold channel only cools: passively at ambient it already exceeds the contrast
        if polarity is Polarity.HOT and lift_k <= 0:
            continue  # likewise a hot channel over a cold background
        total += g * abs(lift_k) / (cfg.heat_cop if lift_k >= 0 else cfg.cool_cop)
    return total


def choose_polarity(pad: PadInfo, cfg: BudgetConfig, *, contrast_k: float, background_c: float | None,
                    ambient_c: float | None, current: Polarity) -> tuple[Polarity, dict[str, float]]:
    if background_c is None or ambient_c is None:
        return current, {}
    hot = estimate_power_w(pad, cfg, polarity=Polarity.HOT, contrast_k=contrast_k, background_c=background_c, ambient_c=ambient_c)
    cold = estimate_power_w(pad, cfg, polarity=Polarity.COLD, contrast_k=contrast_k, background_c=background_c, ambient_c=ambient_c)
    est = {"hot_w": round(hot, 3), "cold_w": round(cold, 3)}
    if current is Polarity.HOT and hot > cfg.total_w and cold < hot:
        return Polarity.COLD, est
    if current is Polarity.COLD and (hot < cfg.hot_return_fraction * cfg.total_w or cold >= hot):
        return Polarity.HOT, est
    return current, est


def plan_budget(pad: PadInfo, cfg: BudgetConfig, *, heating_on: bool, session_active: bool,
                height_m: float | None = None, phase: VehiclePhase | None = None,
                contrast_target_k: float, background_c: float | None = None, ambient_c: float | None = None,
                current_polarity: Polarity = Polarity.HOT) -> BudgetPlan:
    """The plan for this moment (pure)."""
    polarity, est = choose_polarity(pad, cfg, contrast_k=contrast_target_k, background_c=background_c,
                                    ambient_c=ambient_c, current=current_polarity)
    band: HeightBand | None = None
    weights = {m.marker_id: cfg.normal_weight for m in pad.markers}
    contrast = contrast_target_k
    limit = cfg.total_w
    on = heating_on
    if not heating_on:
        reason = "heating off"
    elif session_active:
        band = height_band(height_m, phase, cfg)
        for m in pad.markers:
            aruco = m.kind is MarkerKind.ARUCO
            if band is HeightBand.HIGH:
                weights[m.marker_id] = cfg.second_weight if aruco else cfg.favoured_weight
            elif band is HeightBand.LOW:
                weights[m.marker_id] = cfg.favoured_weight if aruco else cfg.disfavoured_weight
        reason = f"session, {band.value} band: " + {
            HeightBand.HIGH: "blobs favoured, plate next", HeightBand.MID: "all markers equal",
            HeightBand.LOW: "ArUco plate favoured"}[band]
    elif cfg.idle is IdleMode.OFF:
        on = False
        reason = "no session and idle mode is off"
    elif cfg.idle is IdleMode.KEEP_WARM:
        contrast = min(cfg.keep_warm_contrast_k, contrast_target_k)
        limit = cfg.keep_warm_w
        reason = f"no session: keeping warm at {contrast:g} K within {limit:g} W"
    else:
        reason = "no session: holding full contrast (idle mode ready)"
    channels = tuple(
        ChannelCommand(channel=m.fw_channel, marker_id=m.marker_id, enabled=on, polarity=polarity,
                       contrast_k=contrast, priority=weights[m.marker_id])
        for m in pad.markers
    )
    if polarity is Polarity.COLD:
        reason += "; cold polarity (background too warm for a heated contrast within budget)"
    return BudgetPlan(power_limit_w=limit if on else 0.0, channels=channels, heating_on=on, band=band,
                      polarity=polarity, reason=reason, estimated_power_w=est)
