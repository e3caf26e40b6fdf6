"""Pad client: the vehicle's side of the pad contract over Zenoh.

    PadClient(session, pad_id=, vehicle_id=, credentials=)  info, sessions, status gate, phase hints (signed, verified)
    fetch_pad_info(session, pad_id) -> PadInfo;  check_geometry(info)
    open_session(mode=, connect=, listen=)                 Zenoh with multicast scouting off
"""

from onboard.pad.client import DEFAULT_STATUS_MAX_AGE_S, Gate, Grant, PadClient, check_geometry, fetch_pad_info
from onboard.pad.errors import PadClientError, PadInfoError, PadLinkError, SessionError
from onboard.pad.zsession import open_session, zenoh_config

__all__ = [
    "DEFAULT_STATUS_MAX_AGE_S", "Gate", "Grant", "PadClient", "check_geometry", "fetch_pad_info",
    "PadClientError", "PadInfoError", "PadLinkError", "SessionError", "open_session", "zenoh_config",
]
