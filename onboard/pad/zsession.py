"""Open a Zenoh session the way every tland process on a vehicle does: explicit endpoints,
multicast scouting off (so nothing depends on the network around it)."""

from __future__ import annotations

import json
from collections.abc import Sequence

import zenoh

from onboard.pad.errors import PadLinkError


def zenoh_config(*, mode: str = "peer", connect: Sequence[str] = (), listen: Sequence[str] = ()) -> zenoh.Config:
    if mode not in ("peer", "client"):
        raise PadLinkError(f"zenoh mode must be peer or client, got {mode!r}")
    conf = zenoh.Config()
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("connect/endpoints", json.dumps(list(connect)))
    conf.insert_json5("listen/endpoints", json.dumps(list(listen)))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def open_session(*, mode: str = "peer", connect: Sequence[str] = (), listen: Sequence[str] = ()) -> zenoh.Session:
    try:
        return zenoh.open(zenoh_config(mode=mode, connect=connect, listen=listen))
    except zenoh.ZError as exc:
        raise PadLinkError(f"cannot open zenoh session (connect={list(connect)}, listen={list(listen)}): {exc}") from exc
