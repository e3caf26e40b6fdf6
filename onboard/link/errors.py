"""Errors of the MAVLink link.

    LinkError                    everything this package raises
    ├── LinkConnectError         the URL is malformed or the port cannot be opened (wraps OSError/serial errors)
    ├── LinkLostError            no heartbeat from the flight controller within the timeout
    ├── CommandRejectedError     COMMAND_ACK with a result other than ACCEPTED (carries command and result)
    ├── CommandTimeoutError      no COMMAND_ACK after every retry
    └── WaitTimeoutError         a wait ran out; the message says what it waited for and the last value seen
        ├── StreamTimeoutError   requested telemetry never came (which message, asked at what rate, how)
        ├── LandedTimeoutError   the autopilot never reported ON_GROUND (EXTENDED_SYS_STATE)
        ├── DisarmTimeoutError   disarm never accepted (last MAV_RESULT, landed state)
        └── NotArmableError      the pre-arm check never passed (last PreArm reasons the autopilot gave)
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


class WaitTimeoutError(LinkError):
    """A wait on the autopilot ran out of time."""


class StreamTimeoutError(WaitTimeoutError):
    """Messages that were asked for did not arrive; ``missing`` maps each to why (how it was asked)."""

    def __init__(self, missing: dict[str, str]) -> None:
        self.missing = dict(missing)
        super().__init__("; ".join(missing.values()))


class LandedTimeoutError(WaitTimeoutError):
    """No ON_GROUND from the autopilot in time."""


class DisarmTimeoutError(WaitTimeoutError):
    """The autopilot kept refusing to disarm (``last_result`` is the last MAV_RESULT name)."""

    def __init__(self, message: str, *, last_result: str | None, attempts: int) -> None:
        self.last_result = last_result
        self.attempts = attempts
        super().__init__(message)


class NotArmableError(WaitTimeoutError):
    """The pre-arm check did not pass in time; ``reasons`` are the autopilot's last PreArm texts."""

    def __init__(self, message: str, reasons: tuple[str, ...] = ()) -> None:
        self.reasons = reasons
        super().__init__(message)
