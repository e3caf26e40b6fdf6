"""Open a Zenoh session the way every tland process on a vehicle does: explicit endpoints,
multicast scouting off (so nothing depends on the network around it).

With ``config_file`` (``tland onboard --zenoh-config FILE``) the session starts from a zenoh
JSON5 file, for a fleet whose router wants mutual TLS and enforces the role-scoped access
control (``protocol/zenoh_examples/vehicle-01.json5``); the file's mode stays unless one is
given, and endpoints given replace the file's. The file is read by :mod:`protocol.zenoh_config`,
as the pad service's and the registry's are.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import zenoh

from onboard.pad.errors import PadLinkError
from protocol.zenoh_config import ZenohConfigError, ZenohSettings, open_error

VEHICLE_MODES = ("peer", "client")


def zenoh_config(*, mode: str | None = "peer", connect: Sequence[str] = (), listen: Sequence[str] = (),
                 config_file: str | Path | None = None) -> zenoh.Config:
    """The vehicle's zenoh config; ``mode=None`` keeps the file's. Raises :class:`PadLinkError`
    naming the file and what is wrong with it."""
    if mode is not None and mode not in VEHICLE_MODES:
        raise PadLinkError(f"zenoh mode must be peer or client, got {mode!r}")
    try:
        conf = ZenohSettings(mode=mode, connect=tuple(connect), listen=tuple(listen), config_file=config_file,
                             where="zenoh").to_config(zenoh.Config)
        file_mode = conf.get_json("mode")
    except ZenohConfigError as exc:
        raise PadLinkError(str(exc)) from exc
    if mode is None and file_mode not in ("null", *(f'"{m}"' for m in VEHICLE_MODES)):
        raise PadLinkError(f"{config_file}: mode {file_mode} is not one of a vehicle's ({', '.join(VEHICLE_MODES)})")
    return conf


def open_session(*, mode: str | None = "peer", connect: Sequence[str] = (), listen: Sequence[str] = (),
                 config_file: str | Path | None = None) -> zenoh.Session:
    conf = zenoh_config(mode=mode, connect=connect, listen=listen, config_file=config_file)
    try:
        return zenoh.open(conf)
    except zenoh.ZError as exc:
        via = f" (config {config_file})" if config_file else ""
        raise PadLinkError(open_error(exc, listen=listen, connect=connect) + via) from exc
