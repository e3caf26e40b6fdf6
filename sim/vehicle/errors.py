"""Errors of the vehicle simulation.

    SimVehicleError
    └── VehicleConfigError   a parameter object is invalid (names the field and why)
"""

from __future__ import annotations


class SimVehicleError(Exception):
    """Base of sim.vehicle errors."""


class VehicleConfigError(SimVehicleError, ValueError):
    """A vehicle, wind, controller or sensor parameter is invalid."""
