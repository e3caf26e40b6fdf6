"""How the registry (and its simulated pads and site routers) open Zenoh.

Multicast scouting is off unless asked for, so nothing depends on the network around the
machine: peers find each other through the explicit ``listen`` / ``connect`` endpoints (and
Zenoh's gossip over those links).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from dataclasses import dataclass

import zenoh

from registry.errors import RegistryConfigError, RegistryLinkError

MODES = ("peer", "client", "router")
DEFAULT_CONNECT = ("tcp/127.0.0.1:7447",)  # the pad service's default listen endpoint (DESIGN.md)
_ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream)/[^\s]+$")


@dataclass(frozen=True, kw_only=True)
class ZenohSettings:
    mode: str = "peer"
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    multicast_scouting: bool = False
    config_file: str | None = None
    """A zenoh JSON5 file (TLS / mTLS certificates, access control); mode and endpoints above are
    applied on top of it. The pad service reads the same format (pad_service/node.py)."""
    where: str = "zenoh"
    """Prefix for error messages (the option or file the values came from)."""

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise RegistryConfigError(f"{self.where}: mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        for name in ("listen", "connect"):
            for i, ep in enumerate(getattr(self, name)):
                if not _ENDPOINT.match(ep):
                    raise RegistryConfigError(
                        f"{self.where}: {name}[{i}] {ep!r} is not a Zenoh endpoint (like tcp/127.0.0.1:7447)"
                    )
        if self.config_file is not None and not Path(self.config_file).is_file():
            raise RegistryConfigError(f"{self.where}: config file {self.config_file!r} does not exist")
        if self.mode == "client" and not self.connect and self.config_file is None:
            raise RegistryConfigError(f"{self.where}: client mode needs at least one connect endpoint")

    def to_config(self) -> zenoh.Config:
        try:
            cfg = zenoh.Config.from_file(self.config_file) if self.config_file else zenoh.Config()
        except (zenoh.ZError, OSError, ValueError) as exc:
            raise RegistryConfigError(f"{self.config_file}: not a valid zenoh config: {exc}") from exc
        try:
            cfg.insert_json5("mode", json.dumps(self.mode))
            cfg.insert_json5("scouting/multicast/enabled", json.dumps(self.multicast_scouting))
            if self.listen:
                cfg.insert_json5("listen/endpoints", json.dumps(list(self.listen)))
            if self.connect:
                cfg.insert_json5("connect/endpoints", json.dumps(list(self.connect)))
        except zenoh.ZError as exc:
            raise RegistryConfigError(f"{self.where}: {exc}") from exc
        return cfg

    def describe(self) -> str:
        return ",".join(self.listen or self.connect) or "-"


def open_session(settings: ZenohSettings) -> zenoh.Session:
    try:
        return zenoh.open(settings.to_config())
    except zenoh.ZError as exc:
        raise RegistryLinkError(f"cannot open Zenoh ({settings.mode}, listen={list(settings.listen)}, "
                                f"connect={list(settings.connect)}): {exc}") from exc

