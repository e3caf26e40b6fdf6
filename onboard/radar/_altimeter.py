"""Height above ground from the radar's frames, with a plausibility filter.

Mounted looking down, the ground's nearest return lies at the vertical below the sensor whatever
the tilt (as long as the vertical is inside the beam), so the height is the range of the nearest
*consistent* ground return: the nearest range with at least ``min_points`` detections within
``cluster_m`` of it, inside a cone of ``cone_half_angle_rad`` around the boresight (radar +y).

Static clutter removal (the demo's ``clutterRemoval`` CLI option) subtracts the zero-Doppler
return, and a hovering vehicle's ground *is* zero-Doppler: with it on, the point cloud loses the
ground exactly when hovering. So when no consistent points are present the height comes from the
range-profile peak (the profile TLV is the zero-Doppler bin, before clutter removal), refined
with a parabola through the peak and its neighbours. Configure the sensor with clutter removal
off where possible.

Plausibility: a height must lie in [min_height_m, max_height_m] and move no faster than
``max_rate_mps`` (plus ``jump_margin_m``) from the last accepted one; ``reacquire_count``
consecutive mutually consistent rejected readings are accepted as the new truth (the previous
track was wrong, e.g. locked on a wall).
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass

import numpy as np

from onboard.radar._tlv import RadarFrame


class HeightSource(enum.Enum):
    POINTS = "points"
    RANGE_PROFILE = "range_profile"
    NONE = "none"


class ReadingStatus(enum.Enum):
    OK = "ok"
    REACQUIRED = "reacquired"
    NO_RETURN = "no_return"
    IMPLAUSIBLE = "implausible"


@dataclass(frozen=True, kw_only=True)
class AltimeterConfig:
    min_height_m: float = 0.05
    max_height_m: float = 60.0
    cone_half_angle_rad: float = math.radians(25.0)
    min_points: int = 2
    cluster_m: float = 0.15
    range_bin_m: float = 0.044
    """Range resolution of the chirp configuration (profile bin spacing); IWR1443 BoosterPack demo ~4.4 cm."""
    profile_min_bin: int = 2
    """Bins next to the sensor carry the TX-RX leakage: ignore them."""
    profile_min_db: float = 0.0
    """Required peak height above the profile median, in profile counts converted to dB."""
    max_rate_mps: float = 8.0
    jump_margin_m: float = 0.3
    reacquire_count: int = 3
    offset_m: float = 0.0
    """Added to the measured range: sensor height above the body origin's ground contact point."""

    def __post_init__(self) -> None:
        problems = []
        if not 0.0 <= self.min_height_m < self.max_height_m:
            problems.append(f"min_height_m/max_height_m must satisfy 0 <= min < max, got {self.min_height_m}, {self.max_height_m}")
        if not 0.0 < self.cone_half_angle_rad < math.pi / 2:
            problems.append(f"cone_half_angle_rad must be in (0, pi/2), got {self.cone_half_angle_rad}")
        if self.min_points < 1:
            problems.append(f"min_points must be >= 1, got {self.min_points}")
        if self.range_bin_m <= 0.0:
            problems.append(f"range_bin_m must be > 0, got {self.range_bin_m}")
        if self.max_rate_mps <= 0.0 or self.jump_margin_m < 0.0:
            problems.append("max_rate_mps must be > 0 and jump_margin_m >= 0")
        if self.reacquire_count < 1:
            problems.append(f"reacquire_count must be >= 1, got {self.reacquire_count}")
        if problems:
            raise ValueError("AltimeterConfig: " + "; ".join(problems))


@dataclass(frozen=True, kw_only=True)
class AltimeterReading:
    t_s: float
    height_m: float | None
    source: HeightSource
    status: ReadingStatus
    frame_number: int = -1
    reason: str = ""

    @property
    def valid(self) -> bool:
        return self.height_m is not None and self.status in (ReadingStatus.OK, ReadingStatus.REACQUIRED)


# log2 Q9 magnitude to dB: 20*log10(2) / 2^9 per count (TI demo visualiser convention)
_COUNTS_TO_DB = 20.0 * math.log10(2.0) / 512.0


def height_from_points(frame: RadarFrame, cfg: AltimeterConfig) -> float | None:
    pts = frame.points
    if pts is None or len(pts) == 0:
        return None
    r = pts.range_m
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_off = np.where(r > 0, pts.y_m / r, -1.0)
    ok = (cos_off >= math.cos(cfg.cone_half_angle_rad)) & (r >= cfg.min_height_m)
    cand = np.sort(r[ok])
    for i in range(len(cand)):
        j = np.searchsorted(cand, cand[i] + cfg.cluster_m, side="right")
        if j - i >= cfg.min_points:
            return float(np.median(cand[i:j]))
    return None


def height_from_profile(frame: RadarFrame, cfg: AltimeterConfig) -> float | None:
    prof = frame.range_profile
    if prof is None or len(prof) <= cfg.profile_min_bin + 1:
        return None
    p = prof.astype(np.float64)
    k0 = cfg.profile_min_bin
    k = k0 + int(np.argmax(p[k0:]))
    if (p[k] - np.median(p[k0:])) * _COUNTS_TO_DB < cfg.profile_min_db or p[k] <= 0:
        return None
    delta = 0.0
    if 0 < k < len(p) - 1:
        a, b, c = p[k - 1], p[k], p[k + 1]
        den = a - 2 * b + c
        if den < 0:
            delta = 0.5 * (a - c) / den
    return (k + delta) * cfg.range_bin_m


class RadarAltimeter:
    """Turns frames into :class:`AltimeterReading` s; keeps the plausibility state."""

    def __init__(self, config: AltimeterConfig | None = None) -> None:
        self.config = config or AltimeterConfig()
        self._last_h: float | None = None
        self._last_t: float | None = None
        self._pending: list[float] = []

    def update(self, frame: RadarFrame, t_s: float) -> AltimeterReading:
        cfg = self.config
        h = height_from_points(frame, cfg)
        source = HeightSource.POINTS
        if h is None:
            h = height_from_profile(frame, cfg)
            source = HeightSource.RANGE_PROFILE
        if h is None:
            return AltimeterReading(t_s=t_s, height_m=None, source=HeightSource.NONE, status=ReadingStatus.NO_RETURN,
                                    frame_number=frame.frame_number, reason="no consistent ground return and no profile peak")
        h += cfg.offset_m
        if not cfg.min_height_m <= h <= cfg.max_height_m:
            return AltimeterReading(t_s=t_s, height_m=h, source=source, status=ReadingStatus.IMPLAUSIBLE,
                                    frame_number=frame.frame_number,
                                    reason=f"{h:.2f} m outside [{cfg.min_height_m}, {cfg.max_height_m}] m")
        if self._last_h is not None and self._last_t is not None:
            dt = max(0.0, t_s - self._last_t)
            allowed = cfg.max_rate_mps * dt + cfg.jump_margin_m
            if abs(h - self._last_h) > allowed:
                if self._pending and abs(h - self._pending[-1]) > cfg.jump_margin_m:
                    self._pending = []
                self._pending.append(h)
                if len(self._pending) >= cfg.reacquire_count:
                    self._accept(h, t_s)
                    return AltimeterReading(t_s=t_s, height_m=h, source=source, status=ReadingStatus.REACQUIRED,
                                            frame_number=frame.frame_number,
                                            reason=f"{cfg.reacquire_count} consistent readings away from the old track")
                return AltimeterReading(t_s=t_s, height_m=h, source=source, status=ReadingStatus.IMPLAUSIBLE,
                                        frame_number=frame.frame_number,
                                        reason=f"jump {h - self._last_h:+.2f} m in {dt:.2f} s exceeds {allowed:.2f} m")
        self._accept(h, t_s)
        return AltimeterReading(t_s=t_s, height_m=h, source=source, status=ReadingStatus.OK, frame_number=frame.frame_number)

    def _accept(self, h: float, t_s: float) -> None:
        self._last_h, self._last_t = h, t_s
        self._pending = []
