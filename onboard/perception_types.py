"""What the detector hands the estimators: :class:`Detection` (one frame's associated points)
and its enums. Both :mod:`onboard.detect` (which makes them) and :mod:`onboard.estimate` (which
reads them) import this module, so neither package imports the other for its types.

Frames: ``image_points_px`` are pixels (u right, v down), ``world_points_m`` the same points in
the pad frame P, ``points_s_m`` their projection into the stabilized frame S (eq. 1-4).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field

import numpy as np


class DetectionMode(enum.Enum):
    NONE = "none"      # no valid height: nothing was tried
    ARUCO = "aruco"    # h < 1 m
    MIXED = "mixed"    # 1 m <= h < 4 m
    BLOBS = "blobs"    # h >= 4 m


class DetectStatus(enum.Enum):
    OK = "ok"
    BAD_INPUT = "bad_input"
    NOT_FOUND = "not_found"
    AMBIGUOUS = "ambiguous"


class PointKind(enum.Enum):
    ARUCO_CORNER = "aruco_corner"
    PLATE_CENTROID = "plate_centroid"
    BLOB = "blob"


@dataclass(kw_only=True)
class Detection:
    """What the detector found in one frame (empty arrays when nothing)."""

    t_s: float
    mode: DetectionMode
    status: DetectStatus
    reason: str
    height_m: float
    roll_rad: float
    pitch_rad: float
    image_points_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    marker_ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    point_kinds: list[PointKind] = field(default_factory=list)
    world_points_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    points_s_m: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    aruco_found: bool = False
    n_candidates: int = 0
    used_roi: bool = False
    yaw_hint_rad: float | None = None
    timings_s: dict[str, float] = field(default_factory=dict)
    candidates_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))

    @property
    def ok(self) -> bool:
        return self.status is DetectStatus.OK

    @property
    def n_points(self) -> int:
        return int(len(self.image_points_px))
