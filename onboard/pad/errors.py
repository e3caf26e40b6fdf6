"""Errors of the pad client.

    PadClientError              everything this package raises
    ├── PadLinkError            Zenoh could not be opened or a query got no answer (wraps zenoh.ZError)
    ├── PadInfoError            the pad's info is missing, invalid, or its geometry unusable for landing
    └── SessionError            the pad refused a session request (carries the pad's reason)
"""

from __future__ import annotations


class PadClientError(RuntimeError):
    """Base class of the pad client."""


class PadLinkError(PadClientError):
    """No usable Zenoh link to the pad."""


class PadInfoError(PadClientError):
    """The pad's info cannot be used."""


class SessionError(PadClientError):
    """A session request was refused."""

    def __init__(self, message: str, reason: str = "") -> None:
        self.reason = reason or message
        super().__init__(message)
