"""A simulated thermal camera on Zenoh: render the pad from a true pose, publish the frame.

    feed = PadCameraFeed(zenoh_session, pad_info, camera, vehicle_id="uav-01", seed=0)
    feed.publish(VehiclePose(...), t_exposure_s=t)   # on the autopilot's clock

The marker temperatures are the pad's TRUE plant temperatures (``tland/sim/pad/{pad_id}/plant``,
published by ``tland pad --sim``); until the first arrives the markers are drawn off, at 15 °C
ground. Frames go to ``tland/sim/vehicle/{vehicle_id}/camera`` (what ``tland onboard --camera
sim:ID`` reads), stamped with the exposure time on the clock of whoever flies the vehicle, so
the onboard side maps it through TIMESYNC like a real camera's hardware stamp. Used by ``tland
sim-fc`` and by the real-autopilot harness (:mod:`sim.sitl.bridge`).
"""

from __future__ import annotations

import threading

import numpy as np

from sim.render.renderer import ThermalRenderer, VehiclePose

DEFAULT_BACKGROUND_C = 15.0


class PadCameraFeed:
    def __init__(self, session, pad_info, camera, *, vehicle_id: str, seed: int = 0, renderer_config=None) -> None:
        from protocol.keys import sim_pad_plant, sim_vehicle_camera

        kw = {"config": renderer_config} if renderer_config is not None else {}
        self.renderer = ThermalRenderer(camera, pad_info, seed=seed, **kw)
        self._pub = session.declare_publisher(sim_vehicle_camera(vehicle_id))
        self._plant_sub = session.declare_subscriber(sim_pad_plant(pad_info.pad_id), self._on_plant)
        self._lock = threading.Lock()
        self._faces: dict[int, float] = {}
        self._background_c = DEFAULT_BACKGROUND_C
        self.plant_seen = False
        self.index = 0
        self.last_image: np.ndarray | None = None

    def _on_plant(self, sample) -> None:
        from protocol.errors import MessageValidationError
        from protocol.messages import PlantState, parse

        try:
            st = parse(PlantState, sample.payload.to_bytes())
        except MessageValidationError:
            return
        with self._lock:
            self._faces, self._background_c = dict(st.face_temp_c), st.background_c
            self.plant_seen = True

    def render(self, pose: VehiclePose) -> np.ndarray:
        with self._lock:
            faces, background = self._faces, self._background_c
        return self.renderer.render(pose, faces, background)

    def put(self, image: np.ndarray, t_exposure_s: float) -> None:
        """Publish a frame (a new frame number, even for repeated pixels)."""
        from onboard.camera.sources import encode_frame_message

        self.index += 1
        self.last_image = image
        self._pub.put(encode_frame_message(image, index=self.index, t_exposure_s=t_exposure_s))

    def publish(self, pose: VehiclePose, t_exposure_s: float) -> np.ndarray:
        img = self.render(pose)
        self.put(img, t_exposure_s)
        return img

    def close(self) -> None:
        for obj in (self._plant_sub, self._pub):
            try:
                obj.undeclare()
            except Exception:  # noqa: BLE001 - zenoh raises its own types on a closed session
                pass
