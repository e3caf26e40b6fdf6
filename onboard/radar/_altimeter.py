"""Height above ground from the radar's frames: one fused height, a plausibility filter.

Model (radar axes: y boresight, looking down; x right; z up the sensor face)::

    h_pts  = median range of the nearest consistent cluster of detected points       (1)
             sigma_pts^2 = d_bin^2 / 12 + var(cluster ranges) / n
    h_prof = (k* + delta) * d_bin - b, k* the range-profile peak beyond the blanking,  (2)
             delta the parabolic refinement, b the demo's rangeBias;  sigma_prof = d_bin / 2
    d      = h_pts - h_prof,  sigma_d = sqrt(sigma_pts^2 + sigma_prof^2)              (3)
    |d| <= gate_sigma * sigma_d:  h = (h_pts/sigma_pts^2 + h_prof/sigma_prof^2)        (4)
                                      / (1/sigma_pts^2 + 1/sigma_prof^2)
    otherwise: status DISAGREE, counted, not valid (both heights reported)

One source alone gives its own height with its own sigma; there is never a frame-by-frame choice
between the two. ``d_bin`` is the range-bin spacing of the chirp configuration: take it from the
demo's ``.cfg`` (:func:`altimeter_config_from_cfg`), never a default, when the profile is used.

Stages of :meth:`RadarAltimeter.update`:

1. Range scale check: on SDK 1.x/2.x points, range / rangeIdx (median over points with rangeIdx
   >= ``scale_min_idx``) must be within ``scale_tolerance`` of ``range_bin_m``; otherwise the
   configured scale is wrong: status SCALE_FAULT, counted.
2. Points: inside the cone of ``cone_half_angle_rad`` around the boresight and beyond
   ``blank_m`` (the vehicle's own landing gear), grouped by 3-D single linkage (two points are
   neighbours when closer than ``cluster_m + cluster_rad * range`` in space, not merely in range). The nearest group of
   at least ``min_points`` is the ground; a single point suffices when its SNR (side-info TLV)
   is at least ``single_point_snr_db``.
3. Profile: normalised before any threshold, so one threshold means the same on every SDK and
   platform (whose log-magnitude scales differ): z = (p - median) / (1.4826 * MAD) over the bins
   beyond the blanking; the peak must reach ``profile_min_z``.
4. Fusion and disagreement gate, eq. (3)-(4). With a profile, the points' height is the nearest
   group the profile confirms (a clump of rain drops nearer than the ground is not the ground);
   when none does, the nearest group is reported as disagreeing. Without a profile, the group that
   continues the accepted track wins over a nearer one that comes and goes.
5. Plausibility: a height must lie in [min_height_m, max_height_m] and move no faster than
   ``max_rate_mps`` (plus ``jump_margin_m``) from the last accepted one; ``reacquire_count``
   consecutive mutually consistent rejected readings are accepted as the new truth.

Static clutter removal (the demo's ``clutterRemoval``) subtracts the zero-Doppler return, and a
hovering vehicle's ground *is* zero-Doppler: with it on the points lose the ground while hovering
and the profile alone carries the height. Configure the sensor with clutter removal off.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from onboard.radar._profile import ChirpProfile, parse_profile
from onboard.radar._tlv import RadarFrame

DEFAULT_RANGE_BIN_M = 0.044
"""Only for frames without a configuration; a real sensor's comes from its .cfg."""


class HeightSource(enum.Enum):
    POINTS = "points"
    RANGE_PROFILE = "range_profile"
    FUSED = "fused"
    NONE = "none"


class ReadingStatus(enum.Enum):
    OK = "ok"
    REACQUIRED = "reacquired"
    NO_RETURN = "no_return"
    IMPLAUSIBLE = "implausible"
    DISAGREE = "disagree"
    """Points and profile differ by more than their combined uncertainty."""
    SCALE_FAULT = "scale_fault"
    """The points' range / rangeIdx contradicts the configured bin spacing."""


@dataclass(frozen=True, kw_only=True)
class AltimeterConfig:
    min_height_m: float = 0.05
    max_height_m: float = 60.0
    cone_half_angle_rad: float = math.radians(25.0)
    min_points: int = 2
    cluster_m: float = 0.5
    cluster_rad: float = 0.05
    """3-D single-linkage: two points are one return when closer in space than
    cluster_m + cluster_rad * range (the angle estimate's error grows the position error with range)."""
    single_point_snr_db: float = 25.0
    """A lone point is the ground when its SNR (side-info TLV) is at least this."""
    blank_m: float = 0.0
    """Returns nearer than this are the vehicle itself (landing gear, radome): ignored."""
    range_bin_m: float = DEFAULT_RANGE_BIN_M
    """Range-profile bin spacing (m/bin) of the chirp configuration: from the .cfg."""
    profile_bias_m: float = 0.0
    """Subtracted from the profile's range: the demo's rangeBias, already taken off the points."""
    profile_min_bin: int = 2
    """Bins next to the sensor carry the TX-RX leakage: ignore them."""
    profile_min_z: float = 6.0
    """Required profile peak above the median, in robust noise sigmas (1.4826 * MAD)."""
    gate_sigma: float = 3.0
    """Points and profile disagree beyond gate_sigma * their combined sigma."""
    scale_tolerance: float = 0.05
    scale_min_idx: int = 16
    """Range-scale check uses points with rangeIdx >= this (quantisation <= 1/(2*idx))."""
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
        if self.cluster_m <= 0.0 or self.cluster_rad < 0.0:
            problems.append(f"cluster_m must be > 0 and cluster_rad >= 0, got {self.cluster_m}, {self.cluster_rad}")
        if self.range_bin_m <= 0.0:
            problems.append(f"range_bin_m must be > 0, got {self.range_bin_m}")
        if self.blank_m < 0.0:
            problems.append(f"blank_m must be >= 0, got {self.blank_m}")
        if self.gate_sigma <= 0.0 or self.profile_min_z <= 0.0:
            problems.append("gate_sigma and profile_min_z must be > 0")
        if not 0.0 < self.scale_tolerance < 1.0 or self.scale_min_idx < 1:
            problems.append(f"scale_tolerance must be in (0, 1) and scale_min_idx >= 1, got {self.scale_tolerance}, {self.scale_min_idx}")
        if self.max_rate_mps <= 0.0 or self.jump_margin_m < 0.0:
            problems.append("max_rate_mps must be > 0 and jump_margin_m >= 0")
        if self.reacquire_count < 1:
            problems.append(f"reacquire_count must be >= 1, got {self.reacquire_count}")
        if problems:
            raise ValueError("AltimeterConfig: " + "; ".join(problems))

    @classmethod
    def from_profile(cls, profile: ChirpProfile, **overrides: object) -> AltimeterConfig:
        """The range scale (and the maximum height) of a chirp profile, other fields default."""
        kw: dict[str, object] = {"range_bin_m": profile.range_bin_m, "profile_bias_m": profile.range_bias_m,
                                 "max_height_m": min(60.0, 0.95 * profile.max_range_m)}
        kw.update(overrides)
        return cls(**kw)  # type: ignore[arg-type]


def altimeter_config_from_cfg(path: str | Path, **overrides: object) -> AltimeterConfig:
    """AltimeterConfig from the demo's .cfg file (RadarConfigError naming line and field)."""
    return AltimeterConfig.from_profile(parse_profile(path), **overrides)


@dataclass(frozen=True, kw_only=True)
class Estimate:
    height_m: float
    sigma_m: float
    n_points: int = 0


@dataclass(frozen=True, kw_only=True)
class AltimeterReading:
    t_s: float
    height_m: float | None
    source: HeightSource
    status: ReadingStatus
    frame_number: int = -1
    reason: str = ""
    sigma_m: float | None = None
    points_m: float | None = None
    """Height from the points alone (before the offset), eq. (1)."""
    profile_m: float | None = None
    """Height from the range profile alone (before the offset), eq. (2)."""
    disagreement_sigma: float | None = None
    """|h_pts - h_prof| / sigma_d, eq. (3), when both were present."""

    @property
    def valid(self) -> bool:
        return self.height_m is not None and self.status in (ReadingStatus.OK, ReadingStatus.REACQUIRED)


@dataclass
class AltimeterCounters:
    frames: int = 0
    valid: int = 0
    fused: int = 0
    disagreements: int = 0
    scale_faults: int = 0
    implausible: int = 0
    no_return: int = 0
    last_fault: str = ""


def range_scale_m(frame: RadarFrame, cfg: AltimeterConfig) -> float | None:
    """Median range / rangeIdx of the frame's points with rangeIdx >= scale_min_idx (None: no such point)."""
    pts = frame.points
    if pts is None or pts.range_idx is None or len(pts) == 0:
        return None
    idx = pts.range_idx.astype(np.float64)
    ok = idx >= cfg.scale_min_idx
    if not np.any(ok):
        return None
    return float(np.median(pts.range_m[ok] / idx[ok]))


def _clusters(xyz: np.ndarray, r: np.ndarray, cfg: AltimeterConfig) -> list[np.ndarray]:
    """Single-linkage groups (indices) of points closer than cluster_m + cluster_rad * range in 3-D."""
    n = len(xyz)
    d = np.linalg.norm(xyz[:, None, :] - xyz[None, :, :], axis=2)
    adj = d < cfg.cluster_m + cfg.cluster_rad * np.minimum(r[:, None], r[None, :])
    label = np.full(n, -1)
    groups = []
    for s in range(n):
        if label[s] >= 0:
            continue
        stack, members = [s], []
        label[s] = len(groups)
        while stack:
            i = stack.pop()
            members.append(i)
            for j in np.nonzero(adj[i] & (label < 0))[0]:
                label[j] = len(groups)
                stack.append(int(j))
        groups.append(np.array(sorted(members)))
    return groups


def point_candidates(frame: RadarFrame, cfg: AltimeterConfig) -> list[Estimate]:
    """Every consistent return of the points (eq. 1), nearest first."""
    pts = frame.points
    if pts is None or len(pts) == 0:
        return []
    r = pts.range_m
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_off = np.where(r > 0, pts.y_m / r, -1.0)
    ok = (cos_off >= math.cos(cfg.cone_half_angle_rad)) & (r >= max(cfg.min_height_m, cfg.blank_m))
    if not np.any(ok):
        return []
    xyz = np.stack([pts.x_m[ok], pts.y_m[ok], pts.z_m[ok]], axis=1)
    rr = r[ok]
    snr = pts.snr_db[ok] if pts.snr_db is not None else None
    out = []
    for g in _clusters(xyz, rr, cfg):
        strong = snr is not None and float(np.max(snr[g])) >= cfg.single_point_snr_db
        if len(g) < cfg.min_points and not strong:
            continue
        var = cfg.range_bin_m**2 / 12.0 + (float(np.var(rr[g])) / len(g) if len(g) > 1 else 0.0)
        out.append(Estimate(height_m=float(np.median(rr[g])), sigma_m=math.sqrt(var), n_points=len(g)))
    return sorted(out, key=lambda e: e.height_m)


def estimate_from_points(frame: RadarFrame, cfg: AltimeterConfig) -> Estimate | None:
    """The nearest consistent return of the points (eq. 1)."""
    c = point_candidates(frame, cfg)
    return c[0] if c else None


def estimate_from_profile(frame: RadarFrame, cfg: AltimeterConfig) -> Estimate | None:
    prof = frame.range_profile
    k0 = max(cfg.profile_min_bin, int(math.ceil(cfg.blank_m / cfg.range_bin_m)))
    if prof is None or len(prof) <= k0 + 2:
        return None
    p = prof.astype(np.float64)
    tail = p[k0:]
    med = float(np.median(tail))
    mad = float(np.median(np.abs(tail - med)))
    spread = 1.4826 * mad
    if spread <= 0.0:
        spread = max(1e-9, float(np.std(tail)))
    k = k0 + int(np.argmax(tail))
    if (p[k] - med) / spread < cfg.profile_min_z:
        return None
    delta = 0.0
    if 0 < k < len(p) - 1:
        a, b, c = p[k - 1], p[k], p[k + 1]
        den = a - 2 * b + c
        if den < 0:
            delta = float(np.clip(0.5 * (a - c) / den, -0.5, 0.5))
    return Estimate(height_m=(k + delta) * cfg.range_bin_m - cfg.profile_bias_m, sigma_m=0.5 * cfg.range_bin_m)


def height_from_points(frame: RadarFrame, cfg: AltimeterConfig) -> float | None:
    e = estimate_from_points(frame, cfg)
    return None if e is None else e.height_m


def height_from_profile(frame: RadarFrame, cfg: AltimeterConfig) -> float | None:
    e = estimate_from_profile(frame, cfg)
    return None if e is None else e.height_m


class RadarAltimeter:
    """Turns frames into :class:`AltimeterReading` s; keeps the plausibility state and counters."""

    def __init__(self, config: AltimeterConfig | None = None) -> None:
        self.config = config or AltimeterConfig()
        self.counters = AltimeterCounters()
        self._last_h: float | None = None
        self._last_t: float | None = None
        self._pending: list[float] = []

    def update(self, frame: RadarFrame, t_s: float) -> AltimeterReading:
        r = self._update(frame, t_s)
        c = self.counters
        c.frames += 1
        if r.valid:
            c.valid += 1
            c.fused += r.source is HeightSource.FUSED
        elif r.status is ReadingStatus.DISAGREE:
            c.disagreements += 1
        elif r.status is ReadingStatus.SCALE_FAULT:
            c.scale_faults += 1
        elif r.status is ReadingStatus.IMPLAUSIBLE:
            c.implausible += 1
        elif r.status is ReadingStatus.NO_RETURN:
            c.no_return += 1
        if not r.valid and r.reason and r.status is not ReadingStatus.NO_RETURN:
            c.last_fault = r.reason
        return r

    def _update(self, frame: RadarFrame, t_s: float) -> AltimeterReading:
        cfg = self.config
        fn = frame.frame_number
        # 1. range scale
        scale = range_scale_m(frame, cfg)
        if scale is not None and abs(scale / cfg.range_bin_m - 1.0) > cfg.scale_tolerance:
            return AltimeterReading(t_s=t_s, height_m=None, source=HeightSource.NONE, status=ReadingStatus.SCALE_FAULT,
                                    frame_number=fn,
                                    reason=f"points give {scale:.4f} m per range bin, configured {cfg.range_bin_m:.4f} m "
                                           f"(wrong .cfg for this sensor?)")
        # 2.-3. the two estimates
        cands = point_candidates(frame, cfg)
        eq = estimate_from_profile(frame, cfg)
        ep = cands[0] if cands else None
        if eq is not None and len(cands) > 1:
            # the nearest return that the profile confirms (a clump of rain nearer than the ground is not it)
            ep = next((e for e in cands
                       if abs(e.height_m - eq.height_m) <= cfg.gate_sigma * math.hypot(e.sigma_m, eq.sigma_m)), ep)
        elif len(cands) > 1 and self._last_h is not None and self._last_t is not None:
            # no profile to arbitrate: the return that continues the accepted track (a group that comes
            # and goes nearer than the ground is clutter; a real change is reacquired by stage 5)
            allowed = cfg.max_rate_mps * max(0.0, t_s - self._last_t) + cfg.jump_margin_m
            ep = next((e for e in cands if abs(e.height_m + cfg.offset_m - self._last_h) <= allowed), ep)
        hp = None if ep is None else ep.height_m
        hq = None if eq is None else eq.height_m
        # 4. fusion
        z: float | None = None
        if ep is not None and eq is not None:
            sd = math.hypot(ep.sigma_m, eq.sigma_m)
            z = abs(ep.height_m - eq.height_m) / sd
            if z > cfg.gate_sigma:
                return AltimeterReading(t_s=t_s, height_m=None, source=HeightSource.NONE, status=ReadingStatus.DISAGREE,
                                        frame_number=fn, points_m=hp, profile_m=hq, disagreement_sigma=z,
                                        reason=f"points {ep.height_m:.3f} m and profile {eq.height_m:.3f} m differ by "
                                               f"{z:.1f} sigma (gate {cfg.gate_sigma:g}, sigma_d {sd:.3f} m)")
            wp, wq = 1.0 / ep.sigma_m**2, 1.0 / eq.sigma_m**2
            est = Estimate(height_m=(wp * ep.height_m + wq * eq.height_m) / (wp + wq), sigma_m=math.sqrt(1.0 / (wp + wq)))
            source = HeightSource.FUSED
        elif ep is not None:
            est, source = ep, HeightSource.POINTS
        elif eq is not None:
            est, source = eq, HeightSource.RANGE_PROFILE
        else:
            return AltimeterReading(t_s=t_s, height_m=None, source=HeightSource.NONE, status=ReadingStatus.NO_RETURN,
                                    frame_number=fn, reason="no consistent ground return and no profile peak")
        h = est.height_m + cfg.offset_m
        base = AltimeterReading(t_s=t_s, height_m=h, source=source, status=ReadingStatus.OK, frame_number=fn,
                                sigma_m=est.sigma_m, points_m=hp, profile_m=hq, disagreement_sigma=z)
        # 5. plausibility
        if not cfg.min_height_m <= h <= cfg.max_height_m:
            return replace(base, status=ReadingStatus.IMPLAUSIBLE,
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
                    return replace(base, status=ReadingStatus.REACQUIRED,
                                   reason=f"{cfg.reacquire_count} consistent readings away from the old track")
                return replace(base, status=ReadingStatus.IMPLAUSIBLE,
                               reason=f"jump {h - self._last_h:+.2f} m in {dt:.2f} s exceeds {allowed:.2f} m")
        self._accept(h, t_s)
        return base

    def _accept(self, h: float, t_s: float) -> None:
        self._last_h, self._last_t = h, t_s
        self._pending = []
