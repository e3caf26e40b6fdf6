"""Simulation-only HTTP endpoints (``tland pad --sim`` only; never mounted on a real pad).

Written by the dashboard engineer for the browser tests; the pad service includes the router
only in --sim mode:

    from pad_service.sim_api import make_sim_router
    app.include_router(make_sim_router(link.inject_sim_fault, channel_of=lambda mid: info.marker(mid).fw_channel))

    POST /api/sim/inject-fault  {"marker_id": 1, "faults": ["face_sensor_open"]}
         -> 200 {"ok": true, "message": "..."}
         {"faults": []} removes the injected cause again (the firmware's fault stays latched
         until POST /api/control/clear-faults, as on a real pad).
         422 for an unknown marker or fault name (names: protocol/registers.toml [sim_faults]).
    GET  /api/sim/faults -> {"faults": [names...]} the injectable fault names.

It writes padfw-sim's host-only ``ch{n}.sim_inject`` holding register through the service's own
Modbus link (only the service talks Modbus to the firmware). No operator token: the sim pad is
a test fixture on loopback, and this router does not exist without --sim.
"""

from __future__ import annotations

from collections.abc import Awaitable, Callable

from fastapi import APIRouter, HTTPException
from pydantic import BaseModel, ConfigDict, Field

from protocol.regmap import load_register_map

InjectFn = Callable[[int, list[str]], Awaitable[None]]


class InjectFault(BaseModel):
    model_config = ConfigDict(extra="forbid")

    marker_id: int = Field(ge=0, le=15)
    faults: list[str] = []


def sim_fault_names() -> list[str]:
    return [b.name for b in load_register_map().bits("sim_faults")]


def make_sim_router(inject_fault: InjectFn, *, channel_of: Callable[[int], int],
                    on_injected: Callable[[int, list[str]], None] | None = None) -> APIRouter:
    """``inject_fault(channel, names)`` writes the firmware's injection register (e.g.
    ``PadLink.inject_sim_fault``); ``channel_of(marker_id)`` maps a marker to its firmware
    channel and raises KeyError for an unknown marker; ``on_injected`` may log an event."""
    router = APIRouter(prefix="/api/sim", tags=["simulation only"])
    known = sim_fault_names()

    @router.get("/faults")
    async def faults() -> dict:
        return {"faults": known}

    @router.post("/inject-fault")
    async def inject(req: InjectFault) -> dict:
        unknown = [f for f in req.faults if f not in known]
        if unknown:
            raise HTTPException(422, f"unknown sim fault(s) {unknown} (known: {', '.join(known)})")
        try:
            channel = channel_of(req.marker_id)
        except KeyError:
            raise HTTPException(422, f"no marker {req.marker_id} on this pad") from None
        await inject_fault(channel, list(req.faults))
        if on_injected is not None:
            on_injected(req.marker_id, list(req.faults))
        what = ", ".join(req.faults) if req.faults else "nothing (cause removed)"
        return {"ok": True, "message": f"marker {req.marker_id} (channel {channel}): injected {what}"}

    return router
