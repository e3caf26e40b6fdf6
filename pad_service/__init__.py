"""The landing pad's service: Modbus master to the pad firmware, I2C sensors, power budget,
thermal readiness, landing sessions over Zenoh, a persistent log and the HTTP API.

Run it with ``tland pad --sim`` (simulated hardware) or ``tland pad --config pad.toml``.
Test fixtures of other packages use :func:`sim.testing.pad.start_sim_pad`.
"""

from pad_service.budget import BudgetConfig, BudgetPlan, HeightBand, IdleMode, plan_budget
from pad_service.clock import Clock, ManualClock, ScaledClock, SystemClock
from pad_service.config import DEV_OPERATOR_TOKEN, ServiceConfig, load_config
from pad_service.errors import (
    ConfigError,
    PadLinkError,
    PadServiceError,
    SensorBusError,
    SensorDataError,
    SensorError,
    SessionRefused,
    StoreError,
)
from pad_service.i2c import INA226, MLX90614
from pad_service.readiness import Readiness, ReadinessConfig, ReadinessInputs, ReadinessTracker, assess
from pad_service.sessions import SessionConfig, SessionManager

__all__ = [
    "BudgetConfig", "BudgetPlan", "Clock", "ConfigError", "DEV_OPERATOR_TOKEN", "HeightBand",
    "IdleMode", "INA226", "ManualClock", "MLX90614", "PadLinkError", "PadServiceError", "Readiness",
    "ReadinessConfig", "ReadinessInputs", "ReadinessTracker", "ScaledClock", "SensorBusError", "SensorDataError",
    "SensorError", "ServiceConfig", "SessionConfig", "SessionManager", "SessionRefused", "StoreError",
    "SystemClock", "assess", "load_config", "plan_budget",
]
