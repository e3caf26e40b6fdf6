"""Errors of the camera package.

    CameraError
     └── CameraConfigError   a camera file or preset is invalid (names the file, field and reason)
"""

from __future__ import annotations


class CameraError(Exception):
    """Base of every camera error."""


class CameraConfigError(CameraError, ValueError):
    """A camera model, file or preset is invalid; the message names where and why."""
