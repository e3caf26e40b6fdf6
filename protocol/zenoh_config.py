"""How every tland process builds its Zenoh config: an optional zenoh JSON5 file first (TLS /
mutual TLS certificates, access control; ``protocol/zenoh_examples/``), then the mode, the
endpoints and multicast scouting on top. The pad service, the vehicle and the registry all
build theirs here (``tland pad|onboard|registry ... --zenoh-config FILE``).

    settings = ZenohSettings(config_file="vehicle-01.json5", connect=("tls/10.0.0.1:7447",))
    cfg = settings.to_config(zenoh.Config)      # ZenohConfigError names the file and what is wrong

The contract does not depend on zenoh (the base install has no zenoh), so the caller hands in
zenoh's ``Config`` class. Multicast scouting is off unless asked for, so nothing depends on the
network around the machine. Certificate paths in the file are checked before zenoh sees them:
zenoh itself only says it could not connect.
"""

from __future__ import annotations

import json
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from protocol.errors import ProtocolError

MODES = ("peer", "client", "router")
ENDPOINT = re.compile(r"^(tcp|udp|tls|quic|ws|unixsock-stream|unixpipe|serial|vsock)/\S+$")
"""A Zenoh endpoint, PROTOCOL/ADDRESS (tcp/127.0.0.1:7447, tls/router.fleet.example:7447)."""
TLS_FILES = ("root_ca_certificate", "listen_private_key", "listen_certificate",
             "connect_private_key", "connect_certificate")
"""The keys of ``transport/link/tls`` that name a file (relative: from the working directory)."""
_ZENOH_SOURCE = re.compile(r"\s+at /\S+\.rs:\d+\.?")


class ZenohConfigError(ProtocolError):
    """A zenoh config that cannot be built: a bad mode or endpoint, or a file that is missing,
    does not parse or names certificates that are not there."""


class ConfigType(Protocol):
    """What is used of ``zenoh.Config``."""

    @staticmethod
    def from_file(path: str) -> Any: ...


ZENOH_PORT_IN_USE = "is already in use (another tland process or zenoh router listens there)"
"""The end of :func:`open_error`'s line for a listen endpoint another process holds."""
_IN_USE = re.compile(r"(?:bound to|listener on)\s+(\S+?):?\s+\[.*Address already in use", re.S)


def open_error(exc: Exception, *, listen: Sequence[str] = (), connect: Sequence[str] = ()) -> str:
    """One line for a failed ``zenoh.open``: the endpoint and what is wrong, without zenoh's Rust
    source locations (a port in use says which endpoint, and that another process has it)."""
    text = str(exc)
    m = _IN_USE.search(text)
    if m or "Address already in use" in text:
        ep = m.group(1) if m else ", ".join(listen) or "?"
        return f"zenoh listen endpoint {ep} {ZENOH_PORT_IN_USE}"
    reason = " ".join(_zenoh_reason(exc).split())
    where = "; ".join(f"{k} {', '.join(v)}" for k, v in (("listen", listen), ("connect", connect)) if v)
    return f"cannot open the zenoh session ({where or 'no endpoints'}): {reason}"


def _zenoh_reason(exc: Exception) -> str:
    """zenoh's message without the Rust source location it appends."""
    return _ZENOH_SOURCE.sub("", str(exc)).strip()


@dataclass(frozen=True, kw_only=True)
class ZenohSettings:
    mode: str | None = "peer"
    """peer, client or router; None keeps the file's mode (zenoh's default, peer, without a file)."""
    listen: tuple[str, ...] = ()
    connect: tuple[str, ...] = ()
    """Endpoints; given ones replace the file's, none keep the file's."""
    multicast_scouting: bool = False
    config_file: str | Path | None = None
    where: str = "zenoh"
    """Prefix of error messages about the values above (the option or file they came from)."""

    def __post_init__(self) -> None:
        if self.mode is not None and self.mode not in MODES:
            raise ZenohConfigError(f"{self.where}: mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        for name in ("listen", "connect"):
            for i, ep in enumerate(getattr(self, name)):
                if not ENDPOINT.match(ep):
                    raise ZenohConfigError(f"{self.where}: {name}[{i}] {ep!r} is not a Zenoh endpoint "
                                           f"(PROTOCOL/ADDRESS, like tcp/127.0.0.1:7447)")
        if self.config_file is not None and not Path(self.config_file).is_file():
            raise ZenohConfigError(f"{self.where}: zenoh config file {str(self.config_file)!r} does not exist")
        if self.mode == "client" and not self.connect and self.config_file is None:
            raise ZenohConfigError(f"{self.where}: client mode needs at least one connect endpoint")

    def to_config(self, config_type: type[ConfigType]) -> Any:
        """``config_type`` is ``zenoh.Config``: the file (or an empty config), the settings on top."""
        f = self.config_file
        try:
            cfg = config_type.from_file(str(f)) if f is not None else config_type()
        except Exception as exc:  # zenoh.ZError, not importable here
            raise ZenohConfigError(f"{f}: not a valid zenoh config: {_zenoh_reason(exc)}") from exc
        if f is not None:
            _check_tls_files(cfg, str(f))
        overlay: list[tuple[str, object]] = [("scouting/multicast/enabled", self.multicast_scouting)]
        if self.mode is not None:
            overlay.append(("mode", self.mode))
        if self.listen:
            overlay.append(("listen/endpoints", list(self.listen)))
        if self.connect:
            overlay.append(("connect/endpoints", list(self.connect)))
        for key, value in overlay:
            try:
                cfg.insert_json5(key, json.dumps(value))
            except Exception as exc:  # zenoh.ZError
                raise ZenohConfigError(f"{self.where}: {key} = {json.dumps(value)}: {_zenoh_reason(exc)}") from exc
        if f is not None and _get(cfg, "mode") == "client" and not _get(cfg, "connect/endpoints"):
            raise ZenohConfigError(f"{f}: client mode needs a connect endpoint (connect: {{ endpoints: [...] }} "
                                   f"in the file, or given on top)")
        return cfg

    def describe(self) -> str:
        """The endpoints given (not the file's), for a one-word log field."""
        return ",".join(self.listen or self.connect) or "-"


def _get(cfg: Any, key: str) -> Any:
    try:
        return json.loads(cfg.get_json(key))
    except Exception:  # zenoh.ZError: no such key
        return None


def _check_tls_files(cfg: Any, where: str) -> None:
    tls = _get(cfg, "transport/link/tls") or {}
    for key in TLS_FILES:
        path = tls.get(key)
        if isinstance(path, str) and path and not Path(path).is_file():
            rel = "" if Path(path).is_absolute() else f", relative to the working directory {Path.cwd()}"
            raise ZenohConfigError(f"{where}: transport/link/tls/{key} {path!r} does not exist{rel}")
