"""The contract between every part of tland: Zenoh key expressions (:mod:`protocol.keys`),
message models (:mod:`protocol.messages`) and the pad firmware's Modbus register map
(:mod:`protocol.regmap`, read from ``protocol/registers.toml``)."""

from protocol.errors import (
    InvalidIdError,
    MessageValidationError,
    ProtocolError,
    RegisterMapError,
)

__all__ = ["InvalidIdError", "MessageValidationError", "ProtocolError", "RegisterMapError"]
