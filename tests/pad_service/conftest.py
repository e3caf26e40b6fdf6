"""Fixtures of the pad-service tests: real ``tland pad --sim`` processes (padfw-sim on a pty
underneath) and Zenoh client sessions on loopback with multicast scouting off."""

from __future__ import annotations

import json
import time
import uuid
from collections.abc import Callable, Iterator

import pytest
import zenoh

from protocol import keys
from protocol.messages import Intent, SessionAction, SessionRequest
from protocol.trust import Signer
from sim.testing.pad import SimPadProcess, start_sim_pad

# padfw-sim runs the plant this many times faster than real time, so a cold start takes seconds.
TIME_SCALE = 50.0


def zenoh_client(endpoint: str, mode: str = "client") -> zenoh.Session:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("connect/endpoints", json.dumps([endpoint]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(cfg)


def query(session: zenoh.Session, key: str, payload: bytes | None = None, timeout_s: float = 5.0) -> list[zenoh.Reply]:
    kw = {"payload": payload} if payload is not None else {}
    return list(session.get(key, timeout=timeout_s, **kw))


def signed_request(pad: SimPadProcess, vehicle_id: str, action: SessionAction = SessionAction.RESERVE,
                   session_id: str | None = None, signer: Signer | None = None) -> bytes:
    """A SessionRequest signed by ``vehicle_id``'s key in the pad's fleet (or by ``signer``)."""
    req = SessionRequest(pad_id=pad.pad_id, vehicle_id=vehicle_id, intent=Intent.LANDING, action=action,
                         session_id=session_id, nonce=uuid.uuid4().hex, stamp_s=time.time())
    return (signer or pad.vehicle(vehicle_id).signer).sign_message(req, keys.pad_session(pad.pad_id))


def read(pad: SimPadProcess, model, raw: bytes):
    """A message the pad signed, verified against its fleet."""
    return pad.fleet.read(model, raw)


def wait_for(pred: Callable[[], object], timeout_s: float, what: str, period_s: float = 0.05) -> object:
    deadline = time.monotonic() + timeout_s
    while True:
        v = pred()
        if v:
            return v
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:g} s waiting for {what}")
        time.sleep(period_s)


def module_pad(pad_id: str, **kwargs):
    """A module-scoped fixture named ``pad``: one ``tland pad --sim`` (``pad_id``, TIME_SCALE and
    ``start_sim_pad``'s keywords) for the test module that assigns it (``pad = module_pad("pad-x")``)."""

    @pytest.fixture(scope="module", name="pad")
    def _pad(tmp_path_factory) -> Iterator[SimPadProcess]:
        with start_sim_pad(tmp_path_factory.mktemp(pad_id), pad_id=pad_id, time_scale=TIME_SCALE, **kwargs) as p:
            yield p

    return _pad


@pytest.fixture(scope="module")
def sim_pad(tmp_path_factory) -> Iterator[SimPadProcess]:
    """One sim pad per test module."""
    pad = start_sim_pad(tmp_path_factory.mktemp("pad"), pad_id=f"pad-{uuid.uuid4().hex[:6]}", time_scale=TIME_SCALE)
    try:
        yield pad
    finally:
        pad.stop()


@pytest.fixture(scope="module")
def zsession(sim_pad) -> Iterator[zenoh.Session]:
    s = zenoh_client(sim_pad.zenoh_endpoint)
    try:
        yield s
    finally:
        s.close()


__all__ = ["TIME_SCALE", "keys", "query", "read", "signed_request", "wait_for", "zenoh_client"]
