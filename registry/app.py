"""The registry's HTTP API (FastAPI) and the fleet page.

    GET /api/pads?near=LAT,LON&radius_m=R&ready=true&online=true&limit=N
        -> RegistryAnswer: pads filtered; with near, nearest first and distance_m set
    GET /api/pads/nearest?near=LAT,LON&radius_m=R&limit=N
        -> RegistryAnswer of READY pads only (near is required), nearest first
    GET /api/pads/{pad_id}?since=UNIX_S&limit=N
        -> RegistryPadHistory: the record and its status history (oldest first)
    GET /api/fleet?near=...                      the same as /api/pads plus, per pad,
        -> {"pads": [{"record": ..., "ready": bool, "dashboard_url": str|null}], "now_s": ...}
           (what the fleet page draws)
    GET /api/health -> {"ok": true, "pads": N, "online": N, "ready": N, ...counters}
    GET /          -> the fleet page (web/fleet/: static HTML/CSS/JS, no build step), with
                      /common.css = web/common.css, the style shared with the pad dashboard

Bad parameters answer 400 and an unknown pad 404, both with an ``ErrorReply`` body
(``{"error": ..., "details": [...]}``). The parameters are those of the Zenoh queryable
(:meth:`protocol.messages.RegistryQuery.from_params`), so one parser serves both.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, JSONResponse, Response
from fastapi.staticfiles import StaticFiles

from protocol.errors import InvalidIdError, MessageValidationError
from protocol.keys import validate_id
from protocol.messages import ErrorReply
from registry.service import Registry, error_reply, parse_history_params

WEB_DIR = Path(__file__).resolve().parents[1] / "web" / "fleet"


def _json(model: Any, status_code: int = 200) -> Response:
    return Response(content=model.model_dump_json(), media_type="application/json", status_code=status_code)


def _bad(err: ErrorReply, status_code: int = 400) -> Response:
    return _json(err, status_code)


def create_app(registry: Registry, web_dir: Path | None = WEB_DIR) -> FastAPI:
    app = FastAPI(title="tland fleet registry", version="1", docs_url="/api/docs", openapi_url="/api/openapi.json")

    @app.get("/api/pads")
    def list_pads(request: Request) -> Response:
        try:
            answer = registry.query_params(dict(request.query_params))
        except MessageValidationError as exc:
            return _bad(error_reply(exc))
        return _json(answer)

    @app.get("/api/pads/nearest")
    def nearest(request: Request) -> Response:
        params = dict(request.query_params)
        if "near" not in params:
            return _bad(ErrorReply(error="bad registry query", details=["near: required (near=LAT,LON)"]))
        if "ready" in params or "online" in params:
            return _bad(ErrorReply(error="bad registry query",
                                   details=["nearest returns ready pads only; use /api/pads for other filters"]))
        params["ready"] = "true"
        try:
            answer = registry.query_params(params)
        except MessageValidationError as exc:
            return _bad(error_reply(exc))
        return _json(answer)

    @app.get("/api/fleet")
    def fleet(request: Request) -> Response:
        try:
            answer = registry.query_params(dict(request.query_params))
        except MessageValidationError as exc:
            return _bad(error_reply(exc))
        pads = [
            {
                "record": rec.model_dump(mode="json"),
                "ready": registry.is_ready(rec.pad_id),
                "dashboard_url": registry.dashboard_url(rec),
            }
            for rec in answer.pads
        ]
        return JSONResponse({"now_s": time.time(), "query": answer.query.model_dump(mode="json"), "pads": pads})

    @app.get("/api/pads/{pad_id}")
    def one_pad(pad_id: str, request: Request) -> Response:
        try:
            validate_id(pad_id, "pad id")
            since_s, limit = parse_history_params(dict(request.query_params))
        except (InvalidIdError, MessageValidationError) as exc:
            return _bad(error_reply(exc, "bad registry pad query"))
        hist = registry.pad_history(pad_id, since_s, limit)
        if hist is None:
            return _bad(ErrorReply(error=f"unknown pad {pad_id!r}", details=["the registry has never seen this pad"]), 404)
        return _json(hist)

    @app.get("/api/health")
    def health() -> dict[str, Any]:
        s = registry.snapshot_stats()
        return {"ok": True, **vars(s)}

    if web_dir is not None and web_dir.is_dir():
        common = web_dir.parent / "common.css"  # the style shared with the pad dashboard

        @app.get("/common.css", include_in_schema=False)
        def common_css() -> Response:
            if not common.is_file():
                return Response(status_code=404)
            return FileResponse(common, media_type="text/css")

        # Mounted last, so every route above wins; index.html answers "/".
        app.mount("/", StaticFiles(directory=str(web_dir), html=True), name="fleet")

    return app
