"""The MAVLink flight-controller simulator (``tland sim-fc``), PX4-like or ArduPilot-like.

    FcServer(SimFcConfig(flavour=Autopilot.PX4, mavlink_url="udpin:127.0.0.1:14550", speed=1.0)).run()
    AutopilotLogic(flavour, FcConfig())      the mode/command/failsafe behaviour, without I/O

See ``sim.fc.autopilot`` for the behaviour each flavour models (and where the real autopilot does
it), ``sim.fc.streams`` for which telemetry it sends when, and ``sim.fc.server`` for the loop.
"""

from sim.fc.autopilot import Ack, AutopilotLogic, FcConfig, LossAction, VehicleCommand, VehicleView
from sim.fc.server import FcServer, SimFcConfig
from sim.fc.streams import StreamTable

__all__ = ["Ack", "AutopilotLogic", "FcConfig", "LossAction", "VehicleCommand", "VehicleView", "FcServer", "SimFcConfig",
           "StreamTable"]
