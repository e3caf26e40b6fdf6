"""The pad's HTTP API (FastAPI, served by uvicorn in the service's event loop).

Read endpoints (no authentication):

    GET  /api/info                 PadInfo JSON (the geometry vehicles get over Zenoh)
    GET  /api/status               PadStatus JSON (latest)
    GET  /api/events?since=&since_s=&kind=&limit=
                                   list of {id, stamp_s, kind, severity, message, data}, oldest
                                   first; ``since`` = an event id (returns newer ones),
                                   ``since_s`` = Unix time; ``limit`` default 200, at most 5000
    GET  /api/telemetry?since=&limit=
                                   downsampled rows, oldest first: {stamp_s, state, total_power_w,
                                   supply_power_w, budget_w, background_c,
                                   markers: [{marker_id, face_c, sink_c, contrast_k, duty_permille,
                                   power_w}]}; ``since`` = Unix time; at most ``limit`` (1000) rows
    GET  /api/session              {"current": SessionSummary | null, "recent": [{session_id,
                                   vehicle_id, intent, granted_s, ended_s, end}]}
    GET  /api/health               link and sensor health: {link: {...}, sensors: {...},
                                   trust: {refused: {cause: count}, signer}} (unverifiable
                                   session requests and puts, counted per cause)
    GET  /api/controls             the operator settings now: {heating_on, standby,
                                   contrast_target_k, contrast_target_is_default}
    WS   /api/live                 pushes {"type": "status", "status": PadStatus} for every status
                                   and {"type": "event", "event": {...event...}} for every event

Operator controls, each needs ``Authorization: Bearer <operator token>`` (401 without a token,
403 with a wrong one) and answers {ok, message}:

    GET  /api/auth/check                          200 {ok: true} with a valid token
    POST /api/control/heating      {"on": bool}
    POST /api/control/standby      {"on": bool}  (standby ends the session and refuses new ones)
    POST /api/control/contrast     {"contrast_k": float}   (1..30 K)
    POST /api/control/clear-faults {}

Simulation only (``tland pad --sim``; 404 otherwise), no token:

    POST /api/sim/inject-fault     {"marker_id": int, "faults": ["face_sensor_open", ...]}  ([] repairs)
    POST /api/sim/world            {"ambient_c": float?, "background_c": float?, "extra_load_w": float?}
                                   (extra_load_w: a load on the supply the firmware does not see,
                                   so the INA226 cross-check disagrees)

The dashboard (the repository's ``web/`` directory, or ``--web-dir``) is served at ``/``.
"""

from __future__ import annotations

import asyncio
import hmac
import logging
import math
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Header, HTTPException, Query, Request, WebSocket, WebSocketDisconnect
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles

from pad_service.service import PadService
from protocol.messages import PadStatus

log = logging.getLogger("tland.pad.http")
LIVE_QUEUE_MAX = 200


class LiveHub:
    """Fans statuses and events out to WebSocket clients (callable from any thread)."""

    def __init__(self) -> None:
        self._queues: set[asyncio.Queue[dict[str, Any]]] = set()
        self._loop: asyncio.AbstractEventLoop | None = None

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop

    def _push(self, msg: dict[str, Any]) -> None:
        for q in list(self._queues):
            if q.full():
                try:
                    q.get_nowait()  # a slow client loses the oldest message, not the newest
                except asyncio.QueueEmpty:
                    pass
            q.put_nowait(msg)

    def publish(self, msg: dict[str, Any]) -> None:
        loop = self._loop
        if loop is None or not self._queues:
            return
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is loop:
            self._push(msg)
        else:
            try:
                loop.call_soon_threadsafe(self._push, msg)
            except RuntimeError:
                pass

    def on_status(self, status: PadStatus) -> None:
        self.publish({"type": "status", "status": status.model_dump(mode="json")})

    def on_event(self, event: dict[str, Any]) -> None:
        self.publish({"type": "event", "event": event, **{k: v for k, v in event.items() if k != "type"}})

    def subscribe(self) -> asyncio.Queue[dict[str, Any]]:
        q: asyncio.Queue[dict[str, Any]] = asyncio.Queue(maxsize=LIVE_QUEUE_MAX)
        self._queues.add(q)
        return q

    def unsubscribe(self, q: asyncio.Queue[dict[str, Any]]) -> None:
        self._queues.discard(q)


def _check_token(expected: str | None, authorization: str | None) -> None:
    if expected is None:
        raise HTTPException(403, detail={"ok": False, "message": "operator controls are disabled (no operator token configured)"})
    if not authorization:
        raise HTTPException(401, detail={"ok": False, "message": "operator token required (Authorization: Bearer <token>)"},
                            headers={"WWW-Authenticate": "Bearer"})
    scheme, _, token = authorization.partition(" ")
    if scheme.lower() != "bearer" or not token.strip():
        raise HTTPException(401, detail={"ok": False, "message": "expected Authorization: Bearer <token>"},
                            headers={"WWW-Authenticate": "Bearer"})
    if not hmac.compare_digest(token.strip().encode(), expected.encode()):
        raise HTTPException(403, detail={"ok": False, "message": "wrong operator token"})


async def _json_body(request: Request) -> dict[str, Any]:
    try:
        body = await request.json()
    except ValueError:
        raise HTTPException(400, detail={"ok": False, "message": "body must be JSON"}) from None
    if not isinstance(body, dict):
        raise HTTPException(400, detail={"ok": False, "message": "body must be a JSON object"})
    return body


def _bool(body: dict[str, Any], name: str) -> bool:
    v = body.get(name)
    if not isinstance(v, bool):
        raise HTTPException(422, detail={"ok": False, "message": f"{name} must be true or false, got {v!r}"})
    return v


def create_app(service: PadService, *, hub: LiveHub | None = None, web_dir: Path | None = None,
               operator_token: str | None = None, sim_controls: Any = None) -> FastAPI:
    """The FastAPI app over ``service``. ``sim_controls``: an object with ``inject_fault`` and
    ``set_world`` (``--sim`` only)."""
    app = FastAPI(title=f"tland pad {service.pad_id}", docs_url="/api/docs", openapi_url="/api/openapi.json")
    hub = hub or LiveHub()
    app.state.hub = hub

    @app.exception_handler(HTTPException)
    async def _http_error(request: Request, exc: HTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, dict) else {"ok": False, "message": str(exc.detail)}
        return JSONResponse(detail, status_code=exc.status_code, headers=exc.headers)

    @app.get("/api/info")
    def info() -> dict[str, Any]:
        return service.current_info().model_dump(mode="json")

    @app.get("/api/status")
    def status() -> dict[str, Any]:
        return service.latest_status().model_dump(mode="json")

    @app.get("/api/events")
    def events(since: int | None = Query(None, ge=0), since_s: float | None = None, kind: str | None = None,
               limit: int = Query(200, ge=1, le=5000)) -> list[dict[str, Any]]:
        if since_s is not None and not math.isfinite(since_s):
            raise HTTPException(422, detail={"ok": False, "message": "since_s must be finite"})
        return service.store.events(after_id=since, since_s=since_s, kind=kind, limit=limit)

    @app.get("/api/telemetry")
    def telemetry(since: float | None = None, limit: int = Query(1000, ge=1, le=5000)) -> list[dict[str, Any]]:
        if since is not None and not math.isfinite(since):
            raise HTTPException(422, detail={"ok": False, "message": "since must be finite"})
        return service.store.telemetry(since_s=since, limit=limit)

    @app.get("/api/session")
    def session() -> dict[str, Any]:
        cur = service.sessions.current()
        return {"current": cur.summary().model_dump(mode="json") if cur else None, "recent": service.sessions.history()}

    @app.get("/api/health")
    def health() -> dict[str, Any]:
        h = service.link_health()
        return {"link": {"connected": h.connected, "last_good_age_s": h.last_good_age_s, "problem": h.problem,
                         "reconnects": h.reconnects, "errors": h.errors, "polls": h.polls, "poll_rate_hz": h.poll_rate_hz,
                         "port": service.link.port},
                "sensors": {"problems": list(service._sensor_problems.values()), "background_c": service.background_c,
                            "ambient_c": service.ambient_c, "supply_power_w": service.supply_power_w},
                "trust": {"refused": service.sessions.verifier.refusals.snapshot(),
                          "signer": str(service.credentials.identity)},
                "plan": None if service.plan is None else {"reason": service.plan.reason, "limit_w": service.plan.power_limit_w,
                                                           "band": service.plan.band.value if service.plan.band else None,
                                                           "polarity": service.plan.polarity.value}}

    @app.get("/api/controls")
    def controls() -> dict[str, Any]:
        return service.controls_state()

    @app.get("/api/auth/check")
    def auth_check(authorization: str | None = Header(None)) -> dict[str, Any]:
        _check_token(operator_token, authorization)
        return {"ok": True, "message": "operator token accepted"}

    @app.post("/api/control/heating")
    async def heating(request: Request, authorization: str | None = Header(None)) -> dict[str, Any]:
        _check_token(operator_token, authorization)
        body = await _json_body(request)
        return {"ok": True, "message": service.set_heating(_bool(body, "on"))}

    @app.post("/api/control/standby")
    async def standby(request: Request, authorization: str | None = Header(None)) -> dict[str, Any]:
        _check_token(operator_token, authorization)
        body = await _json_body(request)
        return {"ok": True, "message": service.set_standby(_bool(body, "on"))}

    @app.post("/api/control/contrast")
    async def contrast(request: Request, authorization: str | None = Header(None)) -> dict[str, Any]:
        _check_token(operator_token, authorization)
        body = await _json_body(request)
        value = body.get("contrast_k")
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise HTTPException(422, detail={"ok": False, "message": f"contrast_k must be a number, got {value!r}"})
        try:
            return {"ok": True, "message": service.set_contrast(float(value))}
        except ValueError as exc:
            raise HTTPException(422, detail={"ok": False, "message": str(exc)}) from None

    @app.post("/api/control/clear-faults")
    async def clear_faults(request: Request, authorization: str | None = Header(None)) -> dict[str, Any]:
        _check_token(operator_token, authorization)
        return {"ok": True, "message": service.clear_faults()}

    @app.post("/api/sim/inject-fault")
    async def sim_inject(request: Request) -> dict[str, Any]:
        if sim_controls is None:
            raise HTTPException(404, detail={"ok": False, "message": "simulation controls exist only with --sim"})
        body = await _json_body(request)
        try:
            msg = sim_controls.inject_fault(int(body.get("marker_id", -1)), list(body.get("faults", [])))
        except (ValueError, TypeError) as exc:
            raise HTTPException(422, detail={"ok": False, "message": str(exc)}) from None
        return {"ok": True, "message": msg}

    @app.post("/api/sim/world")
    async def sim_world(request: Request) -> dict[str, Any]:
        if sim_controls is None:
            raise HTTPException(404, detail={"ok": False, "message": "simulation controls exist only with --sim"})
        body = await _json_body(request)
        try:
            msg = sim_controls.set_world(ambient_c=body.get("ambient_c"), background_c=body.get("background_c"),
                                         extra_load_w=body.get("extra_load_w"))
        except (ValueError, TypeError) as exc:
            raise HTTPException(422, detail={"ok": False, "message": str(exc)}) from None
        return {"ok": True, "message": msg}

    @app.websocket("/api/live")
    async def live(ws: WebSocket) -> None:
        await ws.accept()
        q = hub.subscribe()
        try:
            await ws.send_json({"type": "status", "status": service.latest_status().model_dump(mode="json")})
            while True:
                await ws.send_json(await q.get())
        except (WebSocketDisconnect, RuntimeError, ConnectionError):
            pass
        finally:
            hub.unsubscribe(q)

    if web_dir is not None and web_dir.is_dir():
        app.mount("/", StaticFiles(directory=str(web_dir), html=True), name="web")
    return app
