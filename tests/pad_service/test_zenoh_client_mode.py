"""The pad as a zenoh client of a router (a site's router), reached by others through it."""

from __future__ import annotations

import json

import zenoh

from protocol import keys
from protocol.messages import PadInfo, parse
from protocol.trust import open_envelope  # these tests are about reachability, not signatures
from sim.testing.pad import start_sim_pad
from tests.conftest import free_tcp_port
from tests.pad_service.conftest import TIME_SCALE, wait_for, zenoh_client


def test_pad_in_client_mode_is_reachable_through_a_router(tmp_path):
    port = free_tcp_port()
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"router"')
    cfg.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    router = zenoh.open(cfg)
    try:
        pad = start_sim_pad(tmp_path, pad_id="pad-client", time_scale=TIME_SCALE,
                            extra_args=["--zenoh-mode", "client", "--zenoh-connect", f"tcp/127.0.0.1:{port}"])
        try:
            assert pad.zenoh_endpoint == f"tcp/127.0.0.1:{port}"
            other = zenoh_client(f"tcp/127.0.0.1:{port}")
            try:
                def info():
                    oks = [r.ok for r in other.get(keys.pad_info("pad-client"), timeout=2) if r.ok is not None]
                    return [parse(PadInfo, open_envelope(o.payload.to_bytes()).payload) for o in oks]
                got = wait_for(info, 10, "the pad's info through the router", 0.2)
                assert got[0].pad_id == "pad-client"
                alive = [str(r.ok.key_expr) for r in other.liveliness().get(keys.ALL_PADS_ALIVE, timeout=2) if r.ok]
                assert alive == [keys.pad_alive("pad-client")]
            finally:
                other.close()
        finally:
            pad.stop()
    finally:
        router.close()
