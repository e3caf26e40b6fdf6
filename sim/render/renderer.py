"""Thermal renderer: the frame a (Boson-like) camera produces over the pad.

Model, per frame, for the body pose (x, y, z, roll, pitch, yaw) in the pad frame P:

1. Geometry, exact: per-pixel-corner rays are undistorted once (camera K + distortion). For each
   marker / clutter spot, its ground square is projected to an image ROI; only ROI pixels are
   supersampled (ss x ss sub-rays, bilinear in the corner-ray grid, so lens distortion is honoured
   inside a pixel), each sub-ray is intersected with the ground plane z = 0 and the surface
   temperature excess over the background is looked up. The pixel value is the sub-sample mean
   (a box pixel aperture).
2. Surfaces: blobs are squares at their face temperature; the ArUco plate is a heated plate seen
   through its mask: open (white) cells and the margin at plate temperature, mask cells (black
   bits, black border) at background + ``mask_coupling`` x (plate - background). A face colder
   than the background (cold polarity) is the same model with a negative excess. Clutter spots
   (people, lamps, vents, reflections) are discs or squares at their own temperature.
3. Optics: a Gaussian PSF of ``psf_sigma_px`` (a Boson at f/1.0 in LWIR has an Airy radius of about
   one 12 um pixel; sigma 0.5 px approximates it), applied to each ROI patch (linear, so patches add).
   Optionally the ground itself is not uniform (``ground_texture_k``): a smooth temperature field
   fixed to the ground (plane waves of 1.5-10 m wavelength by default), so the background moves
   with the vehicle as real grass, paths and damp patches do.
4. Sensor: a fixed-pattern offset per pixel and per column (seeded, constant for the renderer),
   an additive vignetting/narcissus bowl (``vignetting_k`` colder at the corners), temporal white
   noise of ``netd_k`` (Boson: <= 50 mK), drawn from a seeded bank of normal deviates at a random
   offset per frame (fast; consecutive frames get different noise).
5. Output: radiometric-like 16-bit counts, ``counts = (T_celsius + 273.15) * counts_per_k``
   (the Boson "T-linear" convention with 0.01 K per count). :meth:`ThermalRenderer.to_8bit`
   gives an 8-bit AGC view (percentile stretch).

Everything random comes from ``numpy.random.default_rng(seed)``: the same seed, poses and
temperatures give the same frames.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from onboard.camera.model import CameraModel
from onboard.detect.aruco import marker_bits
from onboard.estimate.projection import C_n_b
from protocol.messages import MarkerKind, PadInfo

KELVIN_OFFSET = 273.15


@dataclass(frozen=True, kw_only=True)
class VehiclePose:
    """Body origin in the pad frame P (x pad-north, y right, z down: z_m = -height) and ZYX attitude."""

    x_m: float
    y_m: float
    z_m: float
    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    yaw_rad: float = 0.0

    @property
    def position_m(self) -> np.ndarray:
        return np.array([self.x_m, self.y_m, self.z_m])

    @property
    def height_m(self) -> float:
        return -self.z_m


class ClutterShape(enum.Enum):
    DISC = "disc"
    SQUARE = "square"


@dataclass(frozen=True, kw_only=True)
class ClutterSpot:
    """A warm (or cold) thing on the ground that is not the pad."""

    x_m: float
    y_m: float
    size_m: float
    """Diameter of a disc, edge of a square."""
    temp_c: float
    shape: ClutterShape = ClutterShape.DISC

    def __post_init__(self) -> None:
        if not (self.size_m > 0 and math.isfinite(self.size_m)):
            raise ValueError(f"ClutterSpot.size_m must be > 0, got {self.size_m}")


@dataclass(frozen=True, kw_only=True)
class RenderConfig:
    supersample: int = 4
    """Sub-rays per pixel edge in marker ROIs."""
    max_roi_samples: int = 200_000
    """Upper bound of sub-samples per ROI (the factor drops when a marker fills the frame)."""
    psf_sigma_px: float = 0.5
    netd_k: float = 0.05
    """Temporal noise, 1 sigma (Boson datasheet: <= 50 mK)."""
    fpn_sigma_k: float = 0.03
    fpn_column_sigma_k: float = 0.02
    vignetting_k: float = 0.3
    """How much colder the image corners read than the centre (additive bowl)."""
    counts_per_k: float = 100.0
    mask_coupling: float = 0.1
    """Fraction of the plate excess that the mask cells show (the mask is close to the plate)."""
    clutter: tuple[ClutterSpot, ...] = ()
    ground_texture_k: float = 0.0
    """Std of a smooth ground temperature field (grass, paths, damp patches), fixed to the ground."""
    ground_texture_wavelength_m: tuple[float, float] = (1.5, 10.0)
    noise_bank_frames: int = 3

    def __post_init__(self) -> None:
        checks = [
            ("supersample", 1 <= self.supersample <= 16, self.supersample),
            ("max_roi_samples", self.max_roi_samples >= 10_000, self.max_roi_samples),
            ("psf_sigma_px", 0.0 <= self.psf_sigma_px <= 5.0, self.psf_sigma_px),
            ("netd_k", 0.0 <= self.netd_k <= 5.0, self.netd_k),
            ("fpn_sigma_k", self.fpn_sigma_k >= 0.0, self.fpn_sigma_k),
            ("fpn_column_sigma_k", self.fpn_column_sigma_k >= 0.0, self.fpn_column_sigma_k),
            ("counts_per_k", self.counts_per_k > 0.0, self.counts_per_k),
            ("mask_coupling", 0.0 <= self.mask_coupling <= 1.0, self.mask_coupling),
            ("noise_bank_frames", self.noise_bank_frames >= 2, self.noise_bank_frames),
            ("ground_texture_k", 0.0 <= self.ground_texture_k <= 20.0, self.ground_texture_k),
            ("ground_texture_wavelength_m", 0.05 <= self.ground_texture_wavelength_m[0] <= self.ground_texture_wavelength_m[1],
             self.ground_texture_wavelength_m),
        ]
        for name, ok, value in checks:
            if not ok:
                raise ValueError(f"RenderConfig.{name}: out of range, got {value!r}")


@dataclass(frozen=True)
class _Feature:
    kind: str  # "square", "disc", "aruco"
    x_m: float
    y_m: float
    half_m: float  # half extent of the whole heated area
    key: int | None  # marker id (temperature from the dict) or None for clutter
    temp_c: float | None = None
    size_m: float = 0.0  # aruco: the marker itself (without margin)
    bits: np.ndarray | None = field(default=None, compare=False)


class ThermalRenderer:
    """Renders 16-bit thermal frames of the pad; see the module docstring for the model."""

    def __init__(self, camera: CameraModel, pad_info: PadInfo, config: RenderConfig | None = None, seed: int = 0) -> None:
        self.camera = camera
        self.pad_info = pad_info
        self.config = config or RenderConfig()
        self._rng = np.random.default_rng(seed)
        W, H = camera.width_px, camera.height_px
        # 1. rays through pixel corners: corner (i, j) is at pixel coordinates (j - 0.5, i - 0.5)
        jj, ii = np.meshgrid(np.arange(W + 1, dtype=np.float64) - 0.5, np.arange(H + 1, dtype=np.float64) - 0.5)
        n = camera.undistort_px(np.column_stack([jj.ravel(), ii.ravel()]))
        self._ray_x = n[:, 0].reshape(H + 1, W + 1).astype(np.float32)
        self._ray_y = n[:, 1].reshape(H + 1, W + 1).astype(np.float32)
        # rays through pixel centres (the ss = 1 case, a marker filling the frame)
        jc, ic = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
        nc = camera.undistort_px(np.column_stack([jc.ravel(), ic.ravel()]))
        self._ray_cx = nc[:, 0].reshape(H, W).astype(np.float32)
        self._ray_cy = nc[:, 1].reshape(H, W).astype(np.float32)
        # 4. fixed pattern and vignetting (kelvin), noise bank
        c = self.config
        uu, vv = np.meshgrid((np.arange(W) - camera.cx_px) / (W / 2), (np.arange(H) - camera.cy_px) / (H / 2))
        r2 = (uu * uu + vv * vv) / 2.0
        pattern = -c.vignetting_k * r2
        pattern += c.fpn_sigma_k * self._rng.standard_normal((H, W))
        pattern += c.fpn_column_sigma_k * self._rng.standard_normal((1, W))
        self._pattern_k = pattern.astype(np.float32)
        self._bank = self._rng.standard_normal(W * H * c.noise_bank_frames, dtype=np.float32)
        # ground texture: a sum of plane waves on the ground (log-uniform wavelengths, more power at
        # long ones), evaluated on a coarse pixel grid (every 8th pixel) and interpolated
        self._tex = None
        if c.ground_texture_k > 0:
            n_waves = 12
            lam = np.exp(self._rng.uniform(*np.log(c.ground_texture_wavelength_m), n_waves))
            ang = self._rng.uniform(0, 2 * np.pi, n_waves)
            amp = np.sqrt(lam)
            amp *= c.ground_texture_k / np.sqrt(np.sum(amp ** 2) / 2.0)
            kvec = np.column_stack([np.cos(ang), np.sin(ang)]) * (2 * np.pi / lam)[:, None]
            phase = self._rng.uniform(0, 2 * np.pi, n_waves)
            gu = np.arange(W // 8) * 8 + 3.5
            gv = np.arange(H // 8) * 8 + 3.5
            uu8, vv8 = np.meshgrid(gu, gv)
            n8 = camera.undistort_px(np.column_stack([uu8.ravel(), vv8.ravel()]))
            self._tex = (kvec, phase, amp, n8, uu8.shape)
        self._features = self._build_features()

    def _build_features(self) -> list[_Feature]:
        out: list[_Feature] = []
        for m in self.pad_info.markers:
            if m.kind is MarkerKind.ARUCO:
                out.append(_Feature("aruco", m.x_m, m.y_m, m.outer_size_m / 2.0, m.marker_id, size_m=m.size_m,
                                    bits=marker_bits(m)))
            else:
                out.append(_Feature("square", m.x_m, m.y_m, m.outer_size_m / 2.0, m.marker_id))
        for s in self.config.clutter:
            kind = "disc" if s.shape is ClutterShape.DISC else "square"
            out.append(_Feature(kind, s.x_m, s.y_m, s.size_m / 2.0, None, temp_c=s.temp_c))
        return out

    # ------------------------------------------------------------------------------------
    def render(self, pose: VehiclePose, marker_face_temp_c: dict[int, float], background_temp_c: float) -> np.ndarray:
        """One frame (height x width uint16 counts). Markers missing from the dict are off
        (at background temperature)."""
        cam = self.camera
        c = self.config
        W, H = cam.width_px, cam.height_px
        excess = np.zeros((H, W), dtype=np.float32)
        C_pb = C_n_b(pose.roll_rad, pose.pitch_rad, pose.yaw_rad)
        C_pc = C_pb @ cam.C_b_c
        cam_p = pose.position_m + C_pb @ cam.r_b_c_m
        if cam_p[2] < -1e-3:  # the camera is above the ground
            for f in self._features:
                if f.key is not None:
                    t = marker_face_temp_c.get(f.key)
                    if t is None:
                        continue
                    dk = float(t) - background_temp_c
                else:
                    dk = float(f.temp_c) - background_temp_c  # type: ignore[arg-type]
                if dk == 0.0:
                    continue
                self._draw(excess, f, dk, C_pc, cam_p)
        frame_k = self._pattern_k + np.float32(background_temp_c + KELVIN_OFFSET)
        frame_k += excess
        if self._tex is not None and cam_p[2] < -1e-3:
            frame_k += self._ground_texture(C_pc, cam_p)
        if c.netd_k > 0:
            n = W * H
            off = int(self._rng.integers(0, len(self._bank) - n))
            frame_k += np.float32(c.netd_k) * self._bank[off:off + n].reshape(H, W)
        counts = frame_k * np.float32(c.counts_per_k)
        np.clip(counts, 0, 65535, out=counts)
        return (counts + 0.5).astype(np.uint16)

    def _ground_texture(self, C_pc: np.ndarray, cam_p: np.ndarray) -> np.ndarray:
        assert self._tex is not None
        kvec, phase, amp, n8, shape = self._tex
        d = np.column_stack([n8, np.ones(len(n8))]) @ C_pc.T
        with np.errstate(divide="ignore", invalid="ignore"):
            t = -cam_p[2] / d[:, 2]
        ok = d[:, 2] > 1e-6
        gx = cam_p[0] + t * d[:, 0]
        gy = cam_p[1] + t * d[:, 1]
        arg = np.outer(gx, kvec[:, 0]) + np.outer(gy, kvec[:, 1]) + phase
        tex = np.where(ok, np.sin(arg) @ amp, 0.0).reshape(shape).astype(np.float32)
        return cv2.resize(tex, (self.camera.width_px, self.camera.height_px), interpolation=cv2.INTER_LINEAR)

    def _draw(self, excess: np.ndarray, f: _Feature, dk: float, C_pc: np.ndarray, cam_p: np.ndarray) -> None:
        cam = self.camera
        c = self.config
        W, H = cam.width_px, cam.height_px
        # ROI: project the square's corners and edge midpoints
        h = f.half_m
        g = np.array([[-h, -h], [-h, h], [h, h], [h, -h], [0, -h], [0, h], [h, 0], [-h, 0]]) + [f.x_m, f.y_m]
        p_c = (np.column_stack([g, np.zeros(len(g))]) - cam_p) @ C_pc
        if np.any(p_c[:, 2] <= 1e-6):
            if np.all(p_c[:, 2] <= 1e-6):
                return
            u0, v0, u1, v1 = 0, 0, W, H  # straddles the camera plane: render the whole frame
        else:
            uv = cam.project_c(p_c)
            pad = int(math.ceil(3.0 * c.psf_sigma_px)) + 2
            u0 = max(0, int(math.floor(uv[:, 0].min())) - pad)
            v0 = max(0, int(math.floor(uv[:, 1].min())) - pad)
            u1 = min(W, int(math.ceil(uv[:, 0].max())) + pad + 1)
            v1 = min(H, int(math.ceil(uv[:, 1].max())) + pad + 1)
            if u0 >= u1 or v0 >= v1:
                return
        w_px, h_px = u1 - u0, v1 - v0
        ss = c.supersample
        # finest detail of the feature in pixels: coarse enough detail does not need 4x4 sub-rays
        detail_m = f.size_m / f.bits.shape[0] if f.bits is not None else 2.0 * f.half_m
        detail_px = detail_m * cam.focal_px / max(float(np.min(p_c[:, 2])), 1e-3)
        if detail_px > 24.0:
            ss = min(ss, 2)
        if w_px * h_px * ss * ss > c.max_roi_samples:
            ss = max(1, int(math.sqrt(c.max_roi_samples / (w_px * h_px))))
        if ss == 1:
            rx = self._ray_cx[v0:v1, u0:u1]
            ry = self._ray_cy[v0:v1, u0:u1]
        else:
            xs = (u0 + (np.arange(w_px * ss, dtype=np.float32) + 0.5) / ss).astype(np.float32)
            ys = (v0 + (np.arange(h_px * ss, dtype=np.float32) + 0.5) / ss).astype(np.float32)
            map_x = np.ascontiguousarray(np.broadcast_to(xs[None, :], (h_px * ss, w_px * ss)))
            map_y = np.ascontiguousarray(np.broadcast_to(ys[:, None], (h_px * ss, w_px * ss)))
            rx = cv2.remap(self._ray_x, map_x, map_y, cv2.INTER_LINEAR)
            ry = cv2.remap(self._ray_y, map_x, map_y, cv2.INTER_LINEAR)
        R = C_pc.astype(np.float32)
        dz = R[2, 0] * rx + R[2, 1] * ry + R[2, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.float32(-cam_p[2]) / dz
            t[dz <= 1e-6] = np.nan
            lx = np.float32(cam_p[0] - f.x_m) + t * (R[0, 0] * rx + R[0, 1] * ry + R[0, 2])
            ly = np.float32(cam_p[1] - f.y_m) + t * (R[1, 0] * rx + R[1, 1] * ry + R[1, 2])
        val = self._surface(f, lx, ly)
        patch = val if ss == 1 else cv2.resize(val, (w_px, h_px), interpolation=cv2.INTER_AREA)  # box mean of ss x ss
        patch = patch * np.float32(dk)
        if c.psf_sigma_px > 0:
            patch = cv2.GaussianBlur(patch, (0, 0), c.psf_sigma_px, borderType=cv2.BORDER_CONSTANT)
        excess[v0:v1, u0:u1] += patch

    def _surface(self, f: _Feature, lx: np.ndarray, ly: np.ndarray) -> np.ndarray:
        """Fraction (0..1, or mask_coupling) of the feature's excess at ground offsets (lx, ly)."""
        ax, ay = np.abs(lx), np.abs(ly)
        with np.errstate(invalid="ignore"):
            if f.kind == "disc":
                return (lx * lx + ly * ly < f.half_m * f.half_m).astype(np.float32)
            inside = (ax < f.half_m) & (ay < f.half_m)
            if f.kind == "square":
                return inside.astype(np.float32)
            # aruco plate behind its mask
            bits = f.bits
            assert bits is not None
            n = bits.shape[0]
            s2 = f.size_m / 2.0
            cell = f.size_m / n
            in_marker = (ax < s2) & (ay < s2)
            row = np.clip(((s2 - np.nan_to_num(lx)) / cell).astype(np.int32), 0, n - 1)
            col = np.clip(((np.nan_to_num(ly) + s2) / cell).astype(np.int32), 0, n - 1)
            open_ = bits[row, col]
            val = np.where(in_marker, np.where(open_, np.float32(1.0), np.float32(self.config.mask_coupling)),
                           inside.astype(np.float32))
            return val.astype(np.float32)

    # ------------------------------------------------------------------------------------
    def to_8bit(self, frame: np.ndarray, low_pct: float = 0.5, high_pct: float = 99.9, min_span_k: float = 2.0) -> np.ndarray:
        """8-bit AGC view: linear stretch between two percentiles (of a subsample)."""
        return agc_8bit(frame, low_pct, high_pct, min_span_counts=min_span_k * self.config.counts_per_k)


def agc_8bit(frame: np.ndarray, low_pct: float = 0.5, high_pct: float = 99.9, min_span_counts: float = 200.0) -> np.ndarray:
    """Linear percentile AGC of any single-channel frame to uint8."""
    f = np.asarray(frame)
    sub = f[::4, ::4].astype(np.float32)
    lo, hi = np.percentile(sub, [low_pct, high_pct])
    hi_all = float(f.max())
    hi = max(float(hi), min(hi_all, float(lo) + min_span_counts))
    if hi - lo < 1e-6:
        hi = lo + 1.0
    scale = 255.0 / (hi - lo)
    out = cv2.convertScaleAbs(f.astype(np.float32) - np.float32(lo), alpha=scale)
    return out
