"""tland: thermal precision takeoff and landing. The `tland` command lives in :mod:`tland.cli`."""

__version__ = "0.1.0"
