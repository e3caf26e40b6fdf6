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
    GET  /api/session              {"current": SessionSummary + {"vehicle": the holder's latest
                                   VehicleState fields + received_s, age_s, or null} | null,
                                   "recent": [{session_id, vehicle_id, intent, granted_s, ended_s, end}]}
    GET  /api/health               link and sensor health: {link: {connected, last_good_age_s, problem,
                                   reconnects, errors, polls, poll_rate_hz, missed_polls (polls
                                   lost to line noise), requests, crc_errors, timeouts, retries,
                                   failed (Modbus requests: see pad_service.modbus), port}, sensors: {...},
                                   trust: {refused: {cause: count}, signer}} (unverifiable
                                   session requests and puts, counted per cause)
    GET  /api/controls             the operator settings now: {heating_on, standby,
                                   contrast_target_k, contrast_target_is_default}
    WS   /api/live                 pushes {"type": "status", "status": PadStatus} (the newest one:
                                   a burst of statuses is one message) and {"type": "event",
                                   "event": {...event...}} for every event (a client that cannot
                                   keep up loses the oldest, beyond 200 pending), and {"type":
                                   "vehicle", "vehicle": {...}} (the newest) whenever the session
                                   holder's signed state arrives (``tland/vehicle/{id}/state``)

Every number leaves at its resolution (:mod:`pad_service.resolution`: temperatures 0.01 K, power
1 mW, positions 1 mm, times 1 ms), not with float noise.

Operator controls, each needs ``Authorization: Bearer NAME:TOKEN`` of an operator account
(:mod:`pad_service.operators`; ``Bearer TOKEN`` for the single ``operator_token``), 401 without,
403 with a wrong one or a viewer's; each is in the event log with the operator's name; they
answer {ok, message}:

    GET  /api/auth/check                          200 {ok: true, name, role} for any account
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

Every request first passes :mod:`pad_service.httpsafe`: a Host header of this pad (400
otherwise), a body of at most 4 KiB (413), one JSON object with known fields, finite numbers and
at most 8 levels (400/422 ``{ok: false, message, field}``); query parameters out of range are 400.
"""

from __future__ import annotations

import asyncio
import collections
import hmac
import json
import logging
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

from fastapi import FastAPI, Header, HTTPException, Query, Request, WebSocket, WebSocketDisconnect
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import HTMLResponse, JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.middleware.trustedhost import TrustedHostMiddleware
from swagger_ui_bundle import swagger_ui_path

from pad_service.httpsafe import (
    MAX_BODY_BYTES,
    BodyLimit,
    ContrastBody,
    EmptyBody,
    InjectFaultBody,
    OnOff,
    Refusal,
    WorldBody,
    query_refusal,
    read_model,
)
from pad_service.operators import AuthRefused, Operator, OperatorBook, Role
from pad_service.resolution import rounded
from pad_service.service import PadService
from protocol.messages import PadStatus

log = logging.getLogger("tland.pad.http")
LIVE_QUEUE_MAX = 200
LOOPBACK_HOSTS = ("127.0.0.1", "localhost", "[::1]")
SQLITE_MAX_ID = 2**63 - 1


class LiveClient:
    """One WebSocket client's pending messages: the newest status and vehicle state only (a burst
    of them is one send each) and at most ``LIVE_QUEUE_MAX`` events (a slow client loses the
    oldest). Messages are JSON text, encoded once for every client."""

    def __init__(self) -> None:
        self.status: str | None = None
        self.vehicle: str | None = None
        self.events: collections.deque[str] = collections.deque(maxlen=LIVE_QUEUE_MAX)
        self.dropped = 0
        self.ready = asyncio.Event()

    def put(self, kind: str, text: str) -> None:
        if kind == "status":
            self.status = text
        elif kind == "vehicle":
            self.vehicle = text
        else:
            if len(self.events) == self.events.maxlen:
                self.dropped += 1
            self.events.append(text)
        self.ready.set()

    async def next_batch(self) -> list[str]:
        """What to send now, oldest first (the status last: it is the newest state)."""
        await self.ready.wait()
        self.ready.clear()
        batch = list(self.events)
        self.events.clear()
        if self.vehicle is not None:
            batch.append(self.vehicle)
            self.vehicle = None
        if self.status is not None:
            batch.append(self.status)
            self.status = None
        return batch


class LiveHub:
    """Fans statuses and events out to WebSocket clients (callable from any thread). The caller
    only encodes the message and schedules the hand-out on the loop; sending is each client's own
    task, so a slow or stalled client never holds up the service or another client."""

    def __init__(self) -> None:
        self._clients: set[LiveClient] = set()
        self._loop: asyncio.AbstractEventLoop | None = None

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        self._loop = loop

    def _push(self, kind: str, text: str) -> None:
        for c in list(self._clients):
            c.put(kind, text)

    def publish(self, msg: dict[str, Any]) -> None:
        loop = self._loop
        if loop is None or not self._clients:
            return
        text = json.dumps(rounded(msg), separators=(",", ":"))
        kind = msg.get("type") if msg.get("type") in ("status", "vehicle") else "event"
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is loop:
            self._push(kind, text)
        else:
            try:
                loop.call_soon_threadsafe(self._push, kind, text)
            except RuntimeError:
                pass

    def on_status(self, status: PadStatus) -> None:
        if self._clients:
            self.publish({"type": "status", "status": status.model_dump(mode="json")})

    def on_vehicle(self, vehicle: dict[str, Any] | None) -> None:
        if self._clients:
            self.publish({"type": "vehicle", "vehicle": vehicle})

    def on_event(self, event: dict[str, Any]) -> None:
        if self._clients:
            self.publish({"type": "event", "event": event, **{k: v for k, v in event.items() if k != "type"}})

    def subscribe(self) -> LiveClient:
        c = LiveClient()
        self._clients.add(c)
        return c

    def unsubscribe(self, c: LiveClient) -> None:
        self._clients.discard(c)


def _refuse(exc: AuthRefused) -> HTTPException:
    headers = {"WWW-Authenticate": "Bearer"} if exc.status == 401 else None
    return HTTPException(exc.status, detail={"ok": False, "message": str(exc)}, headers=headers)


def _who(book: OperatorBook, authorization: str | None, *, act: bool) -> Operator:
    """The operator behind ``authorization``; ``act``: one who may change the pad (not a viewer)."""
    try:
        op = book.authenticate(authorization)
    except AuthRefused as exc:
        raise _refuse(exc) from None
    if act and op.role is not Role.OPERATOR:
        raise HTTPException(403, detail={"ok": False, "message": f"{op.name} is a viewer: may watch, not act"})
    return op


async def _body(request: Request, model: type[Any]) -> Any:
    """The request's body as ``model`` (the size limit is :class:`~pad_service.httpsafe.BodyLimit`'s)."""
    raw = await request.body()
    if model is EmptyBody and not raw.strip():
        raw = b"{}"  # `curl -X POST` with no body means no arguments
    return read_model(raw, model)


def default_allowed_hosts(bind_host: str, public_url: str | None = None) -> tuple[str, ...]:
    """Host header values the API answers: the loopback names, the bound address unless it is a
    wildcard, and the host of the advertised URL."""
    hosts = list(LOOPBACK_HOSTS)
    if bind_host not in ("0.0.0.0", "::", ""):
        hosts.append(f"[{bind_host}]" if ":" in bind_host else bind_host)
    if public_url:
        h = urlsplit(public_url).hostname
        if h:
            hosts.append(f"[{h}]" if ":" in h else h)
    return tuple(dict.fromkeys(h.lower() for h in hosts))


DOCS_ASSETS = "/api/docs-assets"
"""Where the API page's Swagger UI scripts and styles are served from (the pad itself)."""


def create_app(service: PadService, *, hub: LiveHub | None = None, web_dir: Path | None = None,
               operator_token: str | None = None, operators: tuple[Operator, ...] = (), sim_controls: Any = None,
               allowed_hosts: tuple[str, ...] = LOOPBACK_HOSTS, max_body_bytes: int = MAX_BODY_BYTES) -> FastAPI:
    """The FastAPI app over ``service``. ``sim_controls``: an object with ``inject_fault`` and
    ``set_world`` (``--sim`` only). ``allowed_hosts``: the Host header values answered (400
    otherwise: DNS rebinding); ``"*"`` answers any."""
    app = FastAPI(title=f"tland pad {service.pad_id}", docs_url=None, redoc_url=None, openapi_url="/api/openapi.json")
    # /api/docs from the Swagger UI files of the installed swagger-ui-bundle, not a CDN: a pad's
    # network is usually offline, and a page that loads scripts from the internet is one more way in
    app.mount(DOCS_ASSETS, StaticFiles(directory=str(swagger_ui_path)), name="docs-assets")

    @app.get("/api/docs", include_in_schema=False)
    async def docs() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url="/api/openapi.json", title=f"tland pad {service.pad_id}: API",
                                   swagger_js_url=f"{DOCS_ASSETS}/swagger-ui-bundle.js",
                                   swagger_css_url=f"{DOCS_ASSETS}/swagger-ui.css",
                                   swagger_favicon_url=f"{DOCS_ASSETS}/favicon-32x32.png")
    hub = hub or LiveHub()
    app.state.hub = hub
    book = OperatorBook(operators, legacy_token=operator_token)

    async def who(authorization: str | None) -> Operator:
        # a scrypt check is ~50 ms of CPU: off the event loop
        return await asyncio.to_thread(_who, book, authorization, act=True)
    # Outermost first: a foreign Host is refused before a byte of its body is read.
    app.add_middleware(BodyLimit, max_bytes=max_body_bytes)
    app.add_middleware(TrustedHostMiddleware, allowed_hosts=list(allowed_hosts), www_redirect=False)

    @app.exception_handler(HTTPException)
    async def _http_error(request: Request, exc: HTTPException) -> JSONResponse:
        detail = exc.detail if isinstance(exc.detail, dict) else {"ok": False, "message": str(exc.detail)}
        return JSONResponse(detail, status_code=exc.status_code, headers=exc.headers)

    @app.exception_handler(Refusal)
    async def _refusal(request: Request, exc: Refusal) -> JSONResponse:
        return JSONResponse(exc.reply(), status_code=exc.status)

    @app.exception_handler(RequestValidationError)
    async def _bad_parameter(request: Request, exc: RequestValidationError) -> JSONResponse:
        r = query_refusal(list(exc.errors()))
        return JSONResponse(r.reply(), status_code=r.status)

    @app.get("/api/info")
    def info() -> dict[str, Any]:
        return rounded(service.current_info().model_dump(mode="json"))

    @app.get("/api/status")
    def status() -> dict[str, Any]:
        return rounded(service.latest_status().model_dump(mode="json"))

    @app.get("/api/events")
    def events(since: int | None = Query(None, ge=0, le=SQLITE_MAX_ID),
               since_s: float | None = Query(None, allow_inf_nan=False, ge=0.0, le=1e11),
               kind: str | None = Query(None, max_length=64), limit: int = Query(200, ge=1, le=5000)) -> list[dict[str, Any]]:
        return rounded(service.store.events(after_id=since, since_s=since_s, kind=kind, limit=limit))

    @app.get("/api/telemetry")
    def telemetry(since: float | None = Query(None, allow_inf_nan=False, ge=0.0, le=1e11),
                  limit: int = Query(1000, ge=1, le=5000)) -> list[dict[str, Any]]:
        return rounded(service.store.telemetry(since_s=since, limit=limit))

    @app.get("/api/session")
    def session() -> dict[str, Any]:
        cur = service.sessions.current()
        current = None if cur is None else {**cur.summary().model_dump(mode="json"), "vehicle": service.vehicle_view()}
        return rounded({"current": current, "recent": service.sessions.history()})

    @app.get("/api/health")
    def health() -> dict[str, Any]:
        h = service.link_health()
        return rounded({"link": {"connected": h.connected, "last_good_age_s": h.last_good_age_s, "problem": h.problem,
                         "reconnects": h.reconnects, "errors": h.errors, "polls": h.polls, "poll_rate_hz": h.poll_rate_hz,
                         "missed_polls": h.missed_polls, **h.counters, "port": service.link.port},
                "sensors": {"problems": list(service._sensor_problems.values()), "background_c": service.background_c,
                            "ambient_c": service.ambient_c, "supply_power_w": service.supply_power_w},
                "trust": {"refused": service.sessions.verifier.refusals.snapshot(),
                          "signer": str(service.credentials.identity)},
                "plan": None if service.plan is None else {"reason": service.plan.reason, "limit_w": service.plan.power_limit_w,
                                                           "band": service.plan.band.value if service.plan.band else None,
                                                           "polarity": service.plan.polarity.value}})

    @app.get("/api/controls")
    def controls() -> dict[str, Any]:
        return service.controls_state()

    @app.get("/api/auth/check")
    def auth_check(authorization: str | None = Header(None)) -> dict[str, Any]:
        op = _who(book, authorization, act=False)
        return {"ok": True, "message": f"logged in as {op.name} ({op.role.value})", "name": op.name, "role": op.role.value}

    @app.post("/api/control/heating")
    async def heating(request: Request, authorization: str | None = Header(None)) -> dict[str, Any]:
        op = await who(authorization)
        body = await _body(request, OnOff)
        return {"ok": True, "message": service.set_heating(body.on, who=op.name)}

    @app.post("/api/control/standby")
    async def standby(request: Request, authorization: str | None = Header(None)) -> dict[str, Any]:
        op = await who(authorization)
        body = await _body(request, OnOff)
        return {"ok": True, "message": service.set_standby(body.on, who=op.name)}

    @app.post("/api/control/contrast")
    async def contrast(request: Request, authorization: str | None = Header(None)) -> dict[str, Any]:
        op = await who(authorization)
        body = await _body(request, ContrastBody)
        try:
            return {"ok": True, "message": service.set_contrast(body.contrast_k, who=op.name)}
        except ValueError as exc:
            raise Refusal(422, str(exc), "contrast_k") from None

    @app.post("/api/control/clear-faults")
    async def clear_faults(request: Request, authorization: str | None = Header(None)) -> dict[str, Any]:
        op = await who(authorization)
        await _body(request, EmptyBody)
        return {"ok": True, "message": service.clear_faults(who=op.name)}

    @app.post("/api/sim/inject-fault")
    async def sim_inject(request: Request) -> dict[str, Any]:
        if sim_controls is None:
            raise HTTPException(404, detail={"ok": False, "message": "simulation controls exist only with --sim"})
        body = await _body(request, InjectFaultBody)
        try:
            msg = sim_controls.inject_fault(body.marker_id, list(body.faults))
        except (ValueError, TypeError) as exc:
            raise Refusal(422, str(exc), "marker_id" if "marker" in str(exc) else "faults") from None
        return {"ok": True, "message": msg}

    @app.post("/api/sim/world")
    async def sim_world(request: Request) -> dict[str, Any]:
        if sim_controls is None:
            raise HTTPException(404, detail={"ok": False, "message": "simulation controls exist only with --sim"})
        body = await _body(request, WorldBody)
        try:
            msg = sim_controls.set_world(ambient_c=body.ambient_c, background_c=body.background_c,
                                         extra_load_w=body.extra_load_w)
        except (ValueError, TypeError) as exc:
            raise Refusal(422, str(exc)) from None
        return {"ok": True, "message": msg}

    @app.websocket("/api/live")
    async def live(ws: WebSocket) -> None:
        await ws.accept()
        client = hub.subscribe()
        try:
            await ws.send_json(rounded({"type": "status", "status": service.latest_status().model_dump(mode="json")}))
            vehicle = service.vehicle_view()
            if vehicle is not None:
                await ws.send_json(rounded({"type": "vehicle", "vehicle": vehicle}))
            while True:
                for text in await client.next_batch():
                    await ws.send_text(text)
        except (WebSocketDisconnect, RuntimeError, ConnectionError):
            pass
        finally:
            hub.unsubscribe(client)

    if web_dir is not None and web_dir.is_dir():
        app.mount("/", StaticFiles(directory=str(web_dir), html=True), name="web")
    return app
