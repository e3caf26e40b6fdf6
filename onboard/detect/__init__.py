"""onboard/detect: the three-mode landing-pad detector (paper section 4.3).

    PadDetector(camera, pad_info, config=DetectorConfig())
        .detect(frame, height_m, roll_rad, pitch_rad, t_s) -> Detection     never raises on bad input
    Detection: mode, status, ok, reason, image_points_px (N,2), marker_ids (N,), point_kinds,
               world_points_m (N,3) in P, points_s_m (N,3) in S, aruco_found, used_roi, timings_s
    DetectionMode (NONE / ARUCO / MIXED / BLOBS), DetectStatus, PointKind
"""

from onboard.detect.detector import (
    Detection,
    DetectionMode,
    DetectorConfig,
    DetectStatus,
    PadDetector,
    PointKind,
)

__all__ = ["Detection", "DetectionMode", "DetectorConfig", "DetectStatus", "PadDetector", "PointKind"]
