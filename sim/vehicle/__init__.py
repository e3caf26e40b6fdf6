"""Vehicle simulation: multicopter dynamics, wind, the autopilot's controller, sensor models.

Public surface::

    Multicopter(params, seed).step(dt_s, velocity_sp_local_ned_mps, yaw_sp_rad=..) -> VehicleTruth
    MulticopterParams, ControllerParams, WindConfig, Wind, VehicleTruth
    Imu(ImuConfig, rng).sample(t_s, truth) -> ImuSample | None
    RadarAltimeter(RadarConfig, rng).sample(t_s, truth) -> RadarSample | None
    AutopilotAttitude(AttitudeConfig, rng).sample(t_s, truth) -> AttitudeSample
    GeometricVision(GeometricVisionConfig, rng).measure(t_exposure_s, truth, attitude) -> PoseMeasurement | None

See :mod:`sim.vehicle.multicopter` and :mod:`sim.vehicle.sensors` for the models and noise figures.
"""

from sim.vehicle.errors import SimVehicleError, VehicleConfigError
from sim.vehicle.multicopter import (
    ControllerParams,
    Multicopter,
    MulticopterParams,
    VehicleTruth,
    Wind,
    WindConfig,
)
from sim.vehicle.vision import GeometricVision, GeometricVisionConfig
from sim.vehicle.sensors import (
    AttitudeConfig,
    AttitudeSample,
    AutopilotAttitude,
    Imu,
    ImuConfig,
    ImuSample,
    RadarAltimeter,
    RadarConfig,
    RadarSample,
)

__all__ = [
    "AttitudeConfig", "AttitudeSample", "AutopilotAttitude", "ControllerParams", "GeometricVision",
    "GeometricVisionConfig", "Imu", "ImuConfig",
    "ImuSample", "Multicopter", "MulticopterParams", "RadarAltimeter", "RadarConfig", "RadarSample",
    "SimVehicleError", "VehicleConfigError", "VehicleTruth", "Wind", "WindConfig",
]
