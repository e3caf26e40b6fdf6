"""The autopilot's roll/pitch error, learned from every reliable PnP fix (issue 16).

The IMU-aided estimator (:mod:`onboard.estimate.imu_aided`) projects the image points with the
autopilot's roll and pitch. A constant error ``b`` of that attitude (accelerometer offsets, the
camera mounting, a pad that is not level) shifts every fix by about ``h * b``: 0.2 deg is 3 cm at
8 m and 7 cm at 20 m. PnP (:mod:`onboard.estimate.pnp`) measures roll and pitch from the pixels
alone, so each PnP fix gives a sample of the error

    d_k = (roll_ap - roll_pnp, pitch_ap - pitch_pnp),   d_k ~ N(b, (s * sigma_k)^2)

with ``sigma_k`` PnP's own first-order sigma (``extra["sigma_roll_rad"]``, which follows the
geometry: it grows about as h^2 far from the pad) and ``s`` the ratio of the real pixel noise to
the assumed one (unknown: estimated from the scatter of the samples). Samples are taken at any
height where PnP is unambiguous (the second planar solution reprojects clearly worse), fits well
claims a sigma below ``max_sigma_rad`` and is below ``max_height_m`` (15 m); PnP runs for it on
every frame below 8 m until the estimate has settled, on every 5th above (it costs about as much
as the rest of the frame, and the bench's blobs-mode p50 must stay below 2 ms; on every frame
above 8 m too, the descent's error at 8 m with a 0.2 deg bias would be 2.5 cm instead of 3.4 cm).

Observability, measured in a 1 m/s descent from 20 m (``tland experiment perception --scenario
bias``): one sample's error is 2.5 deg (robust sd) at 14-21 m, 0.6 deg at 8-14 m, 0.15 deg at
4-8 m and 0.12-0.15 deg below; all the samples above 8 m (every frame's) know the bias to 0.1 deg
at best, those above 4 m to 0.025 deg. A 0.2 deg bias cannot be removed at 8 m in such a pass
(0.1 deg left is 1.4 cm there, besides the other errors); below 4 m, where it matters for the
touchdown, it is.

Estimate, per axis, over the last ``max_samples`` samples (:func:`robust_bias`): a weighted mean
(weights ``1 / (s_j sigma_k)^2``) started at the weighted median, with samples beyond 3 robust
sigmas left out, iterated three times. ``s_j`` is estimated per height bin j (ratio 1.6) from the
median absolute normalised residual: the claimed sigma is 4x the real scatter near the pad and
10-25x far from it in the simulation, so one ratio for all would overweight the far samples. Its
standard error ``se = 1 / sqrt(sum w)``, widened for the correlation of consecutive frames, plus
``floor_sigma_rad`` for what does not average out. What is applied is the posterior mean under
the prior ``b ~ N(0, prior_sigma_rad^2)``:

    b_hat = mean * P0 / (P0 + se^2),   P0 = prior_sigma_rad^2

so a handful of noisy samples far from the pad move the correction little and the samples close
to it settle it. Before ``min_samples`` samples nothing is applied.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from onboard.estimate.measurement import PoseMeasurement


@dataclass(frozen=True, kw_only=True)
class AttitudeBiasConfig:
    """Learning the roll/pitch error of the autopilot's attitude from PnP (see the module docstring)."""

    enabled: bool = True
    min_height_m: float = 0.3
    max_height_m: float = 15.0
    """Heights (radar) at which PnP runs for the estimate: farther up a sample is worth little
    (see ``max_sigma_rad``); unambiguous fixes count at any height in between."""
    min_points: int = 4
    """With 3 points the planar ambiguity cannot be seen (SQPnP gives one solution)."""
    max_reproj_px: float = 0.6
    min_separation_px: float = 0.3
    """The second planar PnP solution must reproject at least this badly (and 10x the best)."""
    max_sigma_rad: float = math.radians(15.0)
    """PnP's claimed roll/pitch sigma must be below this (with ``max_height_m``: a sample far up
    is worth little, in a 1 m/s descent 14-21 m gives a standard error of 0.6 deg against 0.1 deg
    from 8-14 m, and a few heavy-tailed ones swing the estimate)."""
    max_sample_rad: float = math.radians(6.0)
    """A sample farther than this from zero is not an attitude error but a bad fix."""
    prior_sigma_rad: float = math.radians(0.3)
    """How large the error is expected to be (the accelerometer offsets, the mounting): the prior."""
    floor_sigma_rad: float = math.radians(0.02)
    """Added to the standard error: what does not average out (lens model, plate centroid)."""
    height_bin_ratio: float = 1.6
    """Samples are grouped in height bins of this ratio (0.4-0.64, ..., 8.2-13, 13-21 m) for their
    noise scale."""
    correlation_inflation: float = 1.2
    """Consecutive frames' PnP errors are not independent (lag-1 correlation about 0.15 in a 1 m/s
    descent): the standard error is widened by this factor."""
    min_samples: int = 5
    max_samples: int = 300
    """The estimate is over the most recent samples (a slow drift is followed)."""
    update_every: int = 4
    """The estimate is recomputed on every n-th sample (and the first ``min_samples``)."""
    settled_sigma_rad: float = math.radians(0.03)
    settled_error_m: float = 0.002
    dense_below_m: float = 8.0
    every_n_frames: int = 5
    settled_every_n_frames: int = 10
    """PnP runs for the estimate (it costs ~1.5 ms, about as much as the IMU method's whole frame)
    on every frame below ``dense_below_m``, where a sample is worth most, and on every n-th frame
    above; once the standard error is below ``settled_sigma_rad`` or makes less than
    ``settled_error_m`` of position error at the current height, on every
    ``settled_every_n_frames``-th."""


def _weighted_median(x: np.ndarray, w: np.ndarray) -> float:
    i = np.argsort(x)
    c = np.cumsum(w[i])
    return float(x[i][np.searchsorted(c, 0.5 * c[-1])])


def _median0(x: np.ndarray) -> np.ndarray:
    """Median along axis 0 of a small array (the upper one of an even count), without
    np.median's overhead."""
    return np.sort(x, axis=0)[len(x) // 2]


def robust_bias(d: np.ndarray, sigma: np.ndarray, bins: np.ndarray | None = None,
                min_per_bin: int = 6) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Samples ``d`` (N, k) with claimed sigmas ``sigma`` (N, k) and height bins ``bins`` (N,),
    each column on its own -> (mean (k,), standard error (k,), noise scale per sample (N, k),
    inliers (k,)); see the module docstring.

    The ratio of the real scatter to the claimed sigma is estimated per height bin (it is not the
    same near and far: centroid errors that are not pixel noise weigh more far away); a bin with
    fewer than ``min_per_bin`` samples takes the largest ratio of the others."""
    d = np.asarray(d, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    if d.ndim == 1:
        m, se, scale, n_in = robust_bias(d[:, None], sigma[:, None], bins, min_per_bin)
        return m[0], se[0], scale[:, 0], n_in[0]
    bins = np.zeros(len(d), dtype=int) if bins is None else np.asarray(bins)
    groups = [np.flatnonzero(bins == b) for b in np.unique(bins)]
    w = 1.0 / (sigma * sigma)
    m = np.array([_weighted_median(d[:, k], w[:, k]) for k in range(d.shape[1])])
    scale = np.ones_like(d)
    inl = np.ones(d.shape, dtype=bool)
    for it in range(3):
        z = np.abs(d - m) / sigma
        if it < 2:  # the scales from the start and once more from the first mean (medians are dear)
            per = [(g, np.maximum(1.4826 * _median0(z[g]), 1e-3)) for g in groups if len(g) >= min_per_bin]
            fill = np.max([s for _, s in per], axis=0) if per else np.maximum(1.4826 * _median0(z), 1e-3)
            scale[:] = fill
            for g, s in per:
                scale[g] = s
        inl = z <= 3.0 * scale
        we = np.where(inl, w / (scale * scale), 0.0)
        tot = we.sum(axis=0)
        if np.any(tot <= 0):
            break
        m = (we * d).sum(axis=0) / tot
    we = np.where(inl, w / (scale * scale), 0.0).sum(axis=0)
    se = np.where(we > 0, 1.0 / np.sqrt(np.maximum(we, 1e-300)), np.inf)
    return m, se, scale, inl.sum(axis=0)


class AttitudeBiasLearner:
    """The running estimate; :meth:`offer` each PnP fix with the attitude it was taken with."""

    def __init__(self, config: AttitudeBiasConfig | None = None) -> None:
        self.config = config or AttitudeBiasConfig()
        self._d: list[np.ndarray] = []
        self._s: list[np.ndarray] = []
        self._bin: list[int] = []
        self._h: list[float] = []
        self._since_update = 0
        self.bias_rad = np.zeros(2)
        """Applied (roll, pitch) correction: the posterior mean, zero until ``min_samples``."""
        self.mean_rad = np.zeros(2)
        """The samples' robust mean (before the prior)."""
        self.sigma_rad = np.full(2, self.config.prior_sigma_rad)
        """Standard error of :attr:`bias_rad` (the prior's sigma until the samples say more)."""
        self.offered = 0
        self.rejected: dict[str, int] = {}

    @property
    def samples(self) -> int:
        return len(self._d)

    def settled(self, height_m: float) -> bool:
        """Known well enough that more PnP at this height is not worth its cost: the standard error
        below ``settled_sigma_rad``, or the position error it makes here below ``settled_error_m``."""
        c = self.config
        limit = max(c.settled_sigma_rad, c.settled_error_m / max(height_m, 0.1))
        return self.samples >= c.min_samples and float(self.sigma_rad.max()) < limit

    def wants(self, height_m: float, n_points: int, frame_index: int) -> bool:
        """Whether a PnP fix of this frame is worth computing for the estimate."""
        c = self.config
        return (c.enabled and c.min_height_m <= height_m <= c.max_height_m and n_points >= c.min_points
                and frame_index % (c.settled_every_n_frames if self.settled(height_m)
                                   else 1 if height_m < c.dense_below_m else c.every_n_frames) == 0)

    def _reject(self, why: str) -> str:
        self.rejected[why] = self.rejected.get(why, 0) + 1
        return why

    def offer(self, pnp: PoseMeasurement, roll_rad: float, pitch_rad: float, height_m: float) -> str:
        """Take one PnP fix (``roll_rad``/``pitch_rad``: the autopilot's attitude of that frame,
        uncorrected; ``height_m``: the radar's). Returns "" when it became a sample, else why not."""
        c = self.config
        self.offered += 1
        if pnp.roll_rad is None or pnp.pitch_rad is None:
            return self._reject("no attitude")
        if pnp.n_points < c.min_points:
            return self._reject("too few points")
        rms = pnp.extra.get("reproj_px", math.inf)
        if not rms <= c.max_reproj_px:
            return self._reject("reprojection")
        if pnp.extra.get("second_reproj_px", 0.0) < max(10.0 * rms, c.min_separation_px):
            return self._reject("ambiguous")  # the other planar solution fits nearly as well
        sig = np.array([pnp.extra.get("sigma_roll_rad", math.nan), pnp.extra.get("sigma_pitch_rad", math.nan)])
        if not np.all(np.isfinite(sig) & (sig > 0)):
            return self._reject("no sigma")
        if float(sig.max()) > c.max_sigma_rad:
            return self._reject("too far")
        d = np.array([roll_rad - pnp.roll_rad, pitch_rad - pnp.pitch_rad])
        if not np.all(np.isfinite(d)) or float(np.abs(d).max()) > c.max_sample_rad:
            return self._reject("out of range")
        self._d.append(d)
        self._s.append(sig)
        self._bin.append(int(math.floor(math.log(max(height_m, 0.1)) / math.log(c.height_bin_ratio))))
        self._h.append(float(height_m))
        if len(self._d) > c.max_samples:
            del self._d[0], self._s[0], self._bin[0], self._h[0]
        self._update()
        return ""

    def _update(self) -> None:
        c = self.config
        if len(self._d) < c.min_samples:
            return
        self._since_update += 1
        if len(self._d) > c.min_samples and self._since_update < c.update_every:
            return  # the estimate moves little per sample: recomputed on every few (~0.5 ms each)
        self._since_update = 0
        m, se, _, _ = robust_bias(np.array(self._d), np.array(self._s), np.array(self._bin))
        p0 = c.prior_sigma_rad ** 2
        var = (c.correlation_inflation * se) ** 2 + c.floor_sigma_rad ** 2
        self.mean_rad = m
        self.bias_rad = m * p0 / (p0 + var)
        self.sigma_rad = np.sqrt(p0 * var / (p0 + var))

    def sample_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The samples in use: errors ``d`` (N, 2) rad, claimed sigmas (N, 2) rad, heights (N,) m."""
        return np.array(self._d).reshape(-1, 2), np.array(self._s).reshape(-1, 2), np.array(self._h)

    def report(self) -> dict[str, float]:
        """What the estimate is, in degrees, for logs and status."""
        return {"roll_deg": math.degrees(self.bias_rad[0]), "pitch_deg": math.degrees(self.bias_rad[1]),
                "sigma_roll_deg": math.degrees(self.sigma_rad[0]), "sigma_pitch_deg": math.degrees(self.sigma_rad[1]),
                "samples": float(self.samples), "offered": float(self.offered)}


__all__ = ["AttitudeBiasConfig", "AttitudeBiasLearner", "robust_bias"]
