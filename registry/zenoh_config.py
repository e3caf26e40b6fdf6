"""How the registry (and its simulated pads and site routers) open Zenoh: the shared settings of
:mod:`protocol.zenoh_config` (an optional zenoh JSON5 file, then mode and endpoints on top, the
same as the pad service's and the vehicle's), with the registry's errors.

Multicast scouting is off unless asked for, so nothing depends on the network around the
machine: peers find each other through the explicit ``listen`` / ``connect`` endpoints (and
Zenoh's gossip over those links).
"""

from __future__ import annotations

from dataclasses import dataclass

import zenoh

from protocol import zenoh_config as _shared
from protocol.zenoh_config import MODES, ZenohConfigError, open_error
from registry.errors import RegistryConfigError, RegistryLinkError

__all__ = ["DEFAULT_CONNECT", "MODES", "ZenohSettings", "open_session"]

DEFAULT_CONNECT = ("tcp/127.0.0.1:7447",)  # the pad service's default listen endpoint (DESIGN.md)


@dataclass(frozen=True, kw_only=True)
class ZenohSettings(_shared.ZenohSettings):
    """:class:`protocol.zenoh_config.ZenohSettings` raising :class:`RegistryConfigError`."""

    mode: str = "peer"

    def __post_init__(self) -> None:
        try:
            super().__post_init__()
        except ZenohConfigError as exc:
            raise RegistryConfigError(str(exc)) from exc

    def to_config(self, config_type: type = zenoh.Config) -> zenoh.Config:
        try:
            return super().to_config(config_type)
        except ZenohConfigError as exc:
            raise RegistryConfigError(str(exc)) from exc


def open_session(settings: ZenohSettings) -> zenoh.Session:
    try:
        return zenoh.open(settings.to_config())
    except zenoh.ZError as exc:
        raise RegistryLinkError(open_error(exc, listen=settings.listen, connect=settings.connect)) from exc

