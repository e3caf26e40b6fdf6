"""Errors of the MAVLink link.

    LinkError                    everything this package raises
    ├── LinkConnectError         the URL is malformed or the port cannot be opened (wraps OSError/serial errors)
    ├── LinkLostError            no heartbeat from the flight controller within the timeout
    ├── CommandRejectedError     COMMAND_ACK with a result other than ACCEPTED (carries command and result)
    └── CommandTimeoutError      no COMMAND_ACK after every retry
"""

from __future__ import annotations


class LinkError(RuntimeError):
    """Base class of the link package."""


class LinkConnectError(LinkError):
    """The connection could not be opened."""


class LinkLostError(LinkError):
    """The flight controller went silent."""


class CommandRejectedError(LinkError):
    """The flight controller refused a command."""

    def __init__(self, command: str, result: str, detail: str = "") -> None:
        self.command = command
        self.result = result
        super().__init__(f"{command} rejected by the flight controller: {result}" + (f" ({detail})" if detail else ""))


class CommandTimeoutError(LinkError):
    """A command was never acknowledged."""

    def __init__(self, command: str, attempts: int) -> None:
        self.command = command
        super().__init__(f"{command}: no COMMAND_ACK after {attempts} attempt(s)")
