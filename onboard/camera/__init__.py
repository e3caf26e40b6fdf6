"""onboard/camera: the thermal camera's model (intrinsics, distortion, mounting, JSON file).

Public surface::

    CameraModel(width_px=, height_px=, K=, dist=, C_b_c=, r_b_c_m=, name=)   frozen
    CameraModel.from_json(path) / .to_json(path=None) / .undistort_px(uv) / .project_c(p_c)
    boson640(lens_name="8.7mm")          FLIR Boson 640 preset, nadir mounting, camera 8 cm forward
    BOSON640_LENSES, NADIR_C_B_C, CameraConfigError

Camera sources (V4L2, recordings, Zenoh) live in ``onboard.camera.sources`` (vehicle integration).
"""

from onboard.camera.errors import CameraConfigError, CameraError
from onboard.camera.model import (
    BOSON640_LENSES,
    DEFAULT_LENS,
    NADIR_C_B_C,
    CameraModel,
    boson640,
)

__all__ = ["BOSON640_LENSES", "DEFAULT_LENS", "NADIR_C_B_C", "CameraConfigError", "CameraError", "CameraModel", "boson640"]
