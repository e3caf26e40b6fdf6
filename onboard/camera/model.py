"""Pinhole + distortion camera model with its mounting on the vehicle.

Frames (DESIGN.md): camera C is OpenCV (x right, y down, z along the optical axis); body B is FRD.
``C_b_c`` maps camera vectors into the body frame, ``r_b_c_m`` is the camera's optical centre in
the body frame (lever arm from the body origin).

Default mounting (:data:`NADIR_C_B_C`): looking straight down, camera z = body down, camera x =
body right, camera y = body backward, so the top of the image is the vehicle's forward direction
("forward up"). With yaw 0 over the pad the image shows the pad with pad-north up, and the ArUco
marker reads upright.

FLIR Boson 640 presets (:func:`boson640`): 640 x 512 pixels at 12 um pitch, so fx = f / 12 um.
Lens focal lengths and nominal horizontal fields of view are the ones listed in FLIR's Boson
datasheet (doc. 102-2013-40): 4.9 mm / 95 deg, 6.3 mm / 75 deg, 8.7 mm / 50 deg, 14 mm / 32 deg,
18 mm / 24 deg, 24 mm / 18 deg, 36 mm / 12 deg. The radial distortion k1 of each preset is an
assumption (barrel, growing with the field), not a calibration: calibrate the real lens and load it
with :meth:`CameraModel.from_json`. :attr:`CameraModel.hfov_deg` gives the field of the model
itself (the 8.7 mm default: about 48 deg; the datasheet rounds to 50).

JSON file format (``camera.json`` in a recording)::

    {"name": "boson640-8.7mm", "width_px": 640, "height_px": 512,
     "fx_px": 725.0, "fy_px": 725.0, "cx_px": 319.5, "cy_px": 255.5,
     "dist": [k1, k2, p1, p2, k3], "C_b_c": [[...], [...], [...]], "r_b_c_m": [x, y, z],
     "pixel_pitch_m": 1.2e-05}
"""

from __future__ import annotations

import functools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from onboard.camera.errors import CameraConfigError

BOSON640_WIDTH_PX = 640
BOSON640_HEIGHT_PX = 512
BOSON_PIXEL_PITCH_M = 12e-6

# name -> (focal length m, datasheet nominal HFOV deg, assumed radial distortion k1)
BOSON640_LENSES: dict[str, tuple[float, float, float]] = {
    "4.9mm": (4.9e-3, 95.0, -0.12),
    "6.3mm": (6.3e-3, 75.0, -0.10),
    "8.7mm": (8.7e-3, 50.0, -0.05),
    "14mm": (14e-3, 32.0, -0.02),
    "18mm": (18e-3, 24.0, 0.0),
    "24mm": (24e-3, 18.0, 0.0),
    "36mm": (36e-3, 12.0, 0.0),
}
DEFAULT_LENS = "8.7mm"

# Columns are the camera axes in body FRD: x_c = right, y_c = backward, z_c = down.
NADIR_C_B_C = np.array([[0.0, -1.0, 0.0],
                        [1.0, 0.0, 0.0],
                        [0.0, 0.0, 1.0]])
# Camera 8 cm ahead of the body origin: the paper puts the ArUco plate 8 cm off the landing
# point so it is under the camera when the vehicle stands on the pad (section 4.2).
DEFAULT_LEVER_ARM_M = (0.08, 0.0, 0.0)


def _ro(a: Any, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.array(a, dtype=np.float64).reshape(shape)
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, kw_only=True, eq=False)
class CameraModel:
    """Intrinsics (K, OpenCV distortion), image size and mounting of one camera."""

    width_px: int
    height_px: int
    K: np.ndarray
    """(3, 3) intrinsic matrix, eq. (1)."""
    dist: np.ndarray = field(default_factory=lambda: np.zeros(5))
    """OpenCV distortion coefficients (k1, k2, p1, p2, k3)."""
    C_b_c: np.ndarray = field(default_factory=lambda: NADIR_C_B_C.copy())
    r_b_c_m: np.ndarray = field(default_factory=lambda: np.array(DEFAULT_LEVER_ARM_M))
    name: str = "camera"
    pixel_pitch_m: float | None = None

    def __post_init__(self) -> None:
        where = f"camera {self.name!r}"
        if not (isinstance(self.width_px, int) and isinstance(self.height_px, int)) or self.width_px < 8 or self.height_px < 8:
            raise CameraConfigError(f"{where}: width_px/height_px must be integers >= 8, got {self.width_px}x{self.height_px}")
        try:
            K = _ro(self.K, (3, 3))
            dist = np.array(self.dist, dtype=np.float64).ravel()
            C = _ro(self.C_b_c, (3, 3))
            r = _ro(self.r_b_c_m, (3,))
        except (ValueError, TypeError) as exc:
            raise CameraConfigError(f"{where}: K must be 3x3, C_b_c 3x3, r_b_c_m 3 numbers ({exc})") from None
        if dist.size not in (4, 5, 8, 12, 14):
            raise CameraConfigError(f"{where}: dist must have 4, 5, 8, 12 or 14 coefficients, got {dist.size}")
        dist.setflags(write=False)
        for name, arr in (("K", K), ("dist", dist), ("C_b_c", C), ("r_b_c_m", r)):
            if not np.all(np.isfinite(arr)):
                raise CameraConfigError(f"{where}: {name} must be finite")
        if K[0, 0] <= 0 or K[1, 1] <= 0 or K[2, 2] != 1.0 or K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0:
            raise CameraConfigError(f"{where}: K must be [[fx, s, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0")
        if np.max(np.abs(C @ C.T - np.eye(3))) > 1e-6 or np.linalg.det(C) < 0:
            raise CameraConfigError(f"{where}: C_b_c must be a rotation matrix (orthonormal, det +1)")
        object.__setattr__(self, "K", K)
        object.__setattr__(self, "dist", dist)
        object.__setattr__(self, "C_b_c", C)
        object.__setattr__(self, "r_b_c_m", r)

    # ---- intrinsics ---------------------------------------------------------------------
    @property
    def fx_px(self) -> float:
        return float(self.K[0, 0])

    @property
    def fy_px(self) -> float:
        return float(self.K[1, 1])

    @property
    def cx_px(self) -> float:
        return float(self.K[0, 2])

    @property
    def cy_px(self) -> float:
        return float(self.K[1, 2])

    @property
    def focal_px(self) -> float:
        """Mean focal length in pixels (for size priors: size_px = size_m * focal_px / range_m)."""
        return 0.5 * (self.fx_px + self.fy_px)

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view of this model (edge to edge through the centre row)."""
        edge = np.array([[0.0 - 0.5, self.cy_px], [self.width_px - 0.5, self.cy_px]])
        n = self.undistort_px(edge)
        return float(math.degrees(math.atan(abs(n[0, 0])) + math.atan(abs(n[1, 0]))))

    @functools.cached_property
    def is_distorted(self) -> bool:
        return bool(np.any(self.dist != 0.0))

    # ---- projection -----------------------------------------------------------------------
    def undistort_px(self, uv_px: np.ndarray) -> np.ndarray:
        """Pixels (N, 2) -> undistorted normalized image coordinates (N, 2): eq. (2) and the
        distortion removal after it (ray direction in C is [x, y, 1])."""
        uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 1, 2)
        if uv.shape[0] == 0:
            return np.zeros((0, 2))
        if not self.is_distorted:
            x = (uv[:, 0, 0] - self.cx_px - self.K[0, 1] * 0.0) / self.fx_px
            y = (uv[:, 0, 1] - self.cy_px) / self.fy_px
            x = x - self.K[0, 1] / self.fx_px * y
            return np.stack([x, y], axis=1)
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 40, 1e-12)
        out = cv2.undistortPoints(uv, self.K, self.dist, None, None, None, crit)
        return out.reshape(-1, 2).astype(np.float64)

    def project_c(self, p_c: np.ndarray) -> np.ndarray:
        """Points in the camera frame (N, 3), in front of the camera -> pixels (N, 2)."""
        p = np.asarray(p_c, dtype=np.float64).reshape(-1, 3)
        if p.shape[0] == 0:
            return np.zeros((0, 2))
        img, _ = cv2.projectPoints(p, np.zeros(3), np.zeros(3), self.K, self.dist)
        return img.reshape(-1, 2)

    def in_image(self, uv_px: np.ndarray, margin_px: float = 0.0) -> np.ndarray:
        uv = np.asarray(uv_px, dtype=np.float64).reshape(-1, 2)
        return ((uv[:, 0] >= -0.5 + margin_px) & (uv[:, 0] <= self.width_px - 0.5 - margin_px)
                & (uv[:, 1] >= -0.5 + margin_px) & (uv[:, 1] <= self.height_px - 0.5 - margin_px))

    # ---- files ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        d: dict[str, Any] = {
            "name": self.name,
            "width_px": self.width_px,
            "height_px": self.height_px,
            "fx_px": self.fx_px,
            "fy_px": self.fy_px,
            "cx_px": self.cx_px,
            "cy_px": self.cy_px,
            "dist": [float(v) for v in self.dist],
            "C_b_c": [[float(v) for v in row] for row in self.C_b_c],
            "r_b_c_m": [float(v) for v in self.r_b_c_m],
        }
        if self.K[0, 1] != 0.0:
            d["skew_px"] = float(self.K[0, 1])
        if self.pixel_pitch_m is not None:
            d["pixel_pitch_m"] = self.pixel_pitch_m
        return d

    def to_json(self, path: str | Path | None = None) -> str:
        text = json.dumps(self.to_dict(), indent=2)
        if path is not None:
            Path(path).write_text(text + "\n")
        return text

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "camera") -> CameraModel:
        if not isinstance(d, dict):
            raise CameraConfigError(f"{source}: expected a JSON object, got {type(d).__name__}")
        known = {"name", "width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px", "dist", "C_b_c", "r_b_c_m",
                 "pixel_pitch_m", "skew_px"}
        unknown = sorted(set(d) - known)
        if unknown:
            raise CameraConfigError(f"{source}: unknown field(s) {', '.join(unknown)}")
        for req in ("width_px", "height_px", "fx_px", "fy_px", "cx_px", "cy_px"):
            if req not in d:
                raise CameraConfigError(f"{source}: {req} is missing")
        for req in ("fx_px", "fy_px", "cx_px", "cy_px"):
            v = d[req]
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not math.isfinite(v):
                raise CameraConfigError(f"{source}: {req} must be a finite number, got {v!r}")
            if req in ("fx_px", "fy_px") and v <= 0:
                raise CameraConfigError(f"{source}: {req} must be > 0, got {v!r}")
        for req in ("width_px", "height_px"):
            if not isinstance(d[req], int) or isinstance(d[req], bool):
                raise CameraConfigError(f"{source}: {req} must be an integer, got {d[req]!r}")
        K = np.array([[d["fx_px"], float(d.get("skew_px", 0.0)), d["cx_px"]], [0.0, d["fy_px"], d["cy_px"]], [0.0, 0.0, 1.0]])
        kwargs: dict[str, Any] = {"width_px": d["width_px"], "height_px": d["height_px"], "K": K,
                                  "name": str(d.get("name", "camera")), "pixel_pitch_m": d.get("pixel_pitch_m")}
        for key in ("dist", "C_b_c", "r_b_c_m"):
            if key in d:
                kwargs[key] = d[key]
        try:
            return cls(**kwargs)
        except CameraConfigError as exc:
            raise CameraConfigError(f"{source}: {exc}") from None

    @classmethod
    def from_json(cls, path: str | Path) -> CameraModel:
        p = Path(path)
        try:
            data = json.loads(p.read_text())
        except OSError as exc:
            raise CameraConfigError(f"{p}: cannot read: {exc.strerror}") from None
        except ValueError as exc:
            raise CameraConfigError(f"{p}: not JSON: {exc}") from None
        return cls.from_dict(data, source=str(p))

    def with_mounting(self, *, C_b_c: np.ndarray | None = None, r_b_c_m: np.ndarray | None = None) -> CameraModel:
        return CameraModel(width_px=self.width_px, height_px=self.height_px, K=self.K, dist=self.dist,
                           C_b_c=self.C_b_c if C_b_c is None else C_b_c,
                           r_b_c_m=self.r_b_c_m if r_b_c_m is None else r_b_c_m,
                           name=self.name, pixel_pitch_m=self.pixel_pitch_m)

    def __repr__(self) -> str:
        return (f"CameraModel({self.name!r}, {self.width_px}x{self.height_px}, f={self.fx_px:.1f}px, "
                f"HFOV={self.hfov_deg:.1f}deg)")


def boson640(lens_name: str = DEFAULT_LENS, *, C_b_c: np.ndarray | None = None,
             r_b_c_m: np.ndarray | tuple[float, float, float] | None = None, distortion: bool = True) -> CameraModel:
    """A FLIR Boson 640 with one of its lenses (:data:`BOSON640_LENSES`), nadir-mounted by default."""
    if lens_name not in BOSON640_LENSES:
        raise CameraConfigError(f"boson640: unknown lens {lens_name!r} (known: {', '.join(BOSON640_LENSES)})")
    focal_m, _hfov_deg, k1 = BOSON640_LENSES[lens_name]
    f_px = focal_m / BOSON_PIXEL_PITCH_M
    K = np.array([[f_px, 0.0, (BOSON640_WIDTH_PX - 1) / 2.0],
                  [0.0, f_px, (BOSON640_HEIGHT_PX - 1) / 2.0],
                  [0.0, 0.0, 1.0]])
    dist = np.array([k1 if distortion else 0.0, 0.0, 0.0, 0.0, 0.0])
    return CameraModel(width_px=BOSON640_WIDTH_PX, height_px=BOSON640_HEIGHT_PX, K=K, dist=dist,
                       C_b_c=NADIR_C_B_C if C_b_c is None else C_b_c,
                       r_b_c_m=np.array(DEFAULT_LEVER_ARM_M) if r_b_c_m is None else np.asarray(r_b_c_m, dtype=float),
                       name=f"boson640-{lens_name}", pixel_pitch_m=BOSON_PIXEL_PITCH_M)
