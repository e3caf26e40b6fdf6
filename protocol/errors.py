"""Errors of the protocol package.

    ProtocolError                 everything this package raises on bad input
    ├── InvalidIdError            a pad or vehicle id that cannot be part of a key expression
    ├── MessageValidationError    a payload that is not a valid message (carries field paths)
    └── RegisterMapError          protocol/registers.toml is inconsistent, or a value is out of range
"""

from __future__ import annotations


class ProtocolError(ValueError):
    """Base class: bad input to the contract."""


class InvalidIdError(ProtocolError):
    """An id that would break or widen a Zenoh key expression."""


class MessageValidationError(ProtocolError):
    """A payload that does not parse into the expected message.

    ``errors`` is a list of ``(field_path, reason)``; ``str()`` lists them one per line.
    """

    def __init__(self, model: str, errors: list[tuple[str, str]]):
        self.model = model
        self.errors = errors
        lines = "\n".join(f"  {path or '<root>'}: {reason}" for path, reason in errors)
        super().__init__(f"invalid {model}:\n{lines}")


class RegisterMapError(ProtocolError):
    """The register map is inconsistent, or a value does not fit its register."""
