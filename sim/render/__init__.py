"""sim/render: the thermal camera renderer (see ``sim.render.renderer`` for the model).

    ThermalRenderer(camera, pad_info, config=RenderConfig(...), seed=0)
        .render(pose: VehiclePose, marker_face_temp_c: dict[int, float], background_temp_c) -> uint16 (H, W)
        .to_8bit(frame) -> uint8 AGC view
    VehiclePose(x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad)   body origin in the pad frame (z down)
    RenderConfig, ClutterSpot, ClutterShape, agc_8bit
"""

from sim.render.renderer import (
    ClutterShape,
    ClutterSpot,
    RenderConfig,
    ThermalRenderer,
    VehiclePose,
    agc_8bit,
)

__all__ = ["ClutterShape", "ClutterSpot", "RenderConfig", "ThermalRenderer", "VehiclePose", "agc_8bit"]
