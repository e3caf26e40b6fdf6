"""The test helper that starts ``tland pad --sim``: a port taken between pick and bind is retried."""

from __future__ import annotations

import socket

import httpx
import pytest

import sim.testing.pad as T


def test_a_port_taken_before_the_pad_binds_it_is_retried_on_a_fresh_one(tmp_path, monkeypatch):
    busy = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    busy.bind(("127.0.0.1", 0))
    busy.listen(1)
    taken = busy.getsockname()[1]
    real = T._free_port
    picks = iter([taken])  # the first pick (the Zenoh port) is one somebody else holds
    monkeypatch.setattr(T, "_free_port", lambda: next(picks, None) or real())
    try:
        pad = T.start_sim_pad(tmp_path, pad_id="pad-retry", time_scale=50.0)
        try:
            assert f":{taken}" not in pad.http_url
            assert httpx.get(pad.http_url + "/api/info", timeout=5).json()["pad_id"] == "pad-retry"
        finally:
            pad.stop()
        # a port the caller asked for is not swapped behind its back
        with pytest.raises(T.SimPadError, match="Address already in use"):
            T.start_sim_pad(tmp_path, pad_id="pad-fixed", time_scale=50.0, http_port=taken, zenoh_port=real())
    finally:
        busy.close()
