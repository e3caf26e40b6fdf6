"""What the HTTP API does before a handler sees a request: the body size limit, a JSON parser with
depth and number limits, request models that refuse unknown fields, and the refusal shape.

Every refusal is ``{"ok": false, "message": "<field>: <what was wrong>", "field": "<field>"}``
(``field`` is ``null`` when the request as a whole is wrong):

    413  the body is longer than ``MAX_BODY_BYTES`` (announced or sent; reading stops there)
    400  the body is not one JSON object, nests deeper than ``MAX_JSON_DEPTH``, or a query
         parameter is out of range or of the wrong type
    422  a field of the object is unknown, missing, of the wrong type or out of range, or is a
         number JSON cannot carry exactly (``NaN``, ``Infinity``, ``1e400``, integers beyond 2**53)
"""

from __future__ import annotations

import json
import math
from typing import Annotated, Any

from pydantic import BaseModel, ConfigDict, Field, ValidationError
from starlette.types import ASGIApp, Message, Receive, Scope, Send

MAX_BODY_BYTES = 4096
"""Every route's request body limit. The largest legitimate body (a fault injection) is ~100 bytes."""
MAX_JSON_DEPTH = 8
MAX_JSON_INT = 2**53  # beyond it a JSON integer is not a number the dashboard (a double) can hold
MAX_WS_MESSAGE_BYTES = 4096  # the dashboard sends nothing on /api/live; anything bigger closes it


class Refusal(Exception):
    """A request refused with ``status``, naming ``field`` (``None``: the request as a whole)."""

    def __init__(self, status: int, message: str, field: str | None = None):
        super().__init__(message)
        self.status = status
        self.field = field

    def reply(self) -> dict[str, Any]:
        return {"ok": False, "message": str(self), "field": self.field}


# ---- body size -------------------------------------------------------------------------------------

class BodyLimit:
    """ASGI middleware: reads at most ``max_bytes`` of an HTTP request body, then answers 413 and
    closes, whatever ``Content-Length`` said (or did not say: chunked). The body is buffered here
    (it is small) and replayed to the app."""

    def __init__(self, app: ASGIApp, max_bytes: int = MAX_BODY_BYTES):
        self.app = app
        self.max_bytes = max_bytes

    async def _refuse(self, send: Send, status: int, message: str) -> None:
        body = json.dumps(Refusal(status, message).reply()).encode()
        await send({"type": "http.response.start", "status": status,
                    "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                                (b"connection", b"close")]})
        await send({"type": "http.response.body", "body": body})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        too_big = f"request body larger than {self.max_bytes} bytes"
        for name, value in scope.get("headers", ()):
            if name == b"content-length":
                try:
                    announced = int(value)
                except ValueError:
                    await self._refuse(send, 400, "Content-Length is not a number")
                    return
                if announced > self.max_bytes:
                    await self._refuse(send, 413, too_big)
                    return
        body = bytearray()
        while True:
            msg = await receive()
            if msg["type"] == "http.disconnect":
                return
            body += msg.get("body", b"")
            if len(body) > self.max_bytes:
                await self._refuse(send, 413, too_big)
                return
            if not msg.get("more_body", False):
                break
        replayed = False

        async def replay() -> Message:
            nonlocal replayed
            if not replayed:
                replayed = True
                return {"type": "http.request", "body": bytes(body), "more_body": False}
            return await receive()

        await self.app(scope, replay, send)


# ---- JSON ------------------------------------------------------------------------------------------

class _Unrepresentable:
    """A number in the body JSON cannot carry; found after parsing, so the refusal names its field."""

    def __init__(self, text: str):
        self.text = text if len(text) <= 24 else text[:20] + "..."


def _too_deep(raw: bytes, limit: int) -> bool:
    depth, in_str, esc = 0, False, False
    for b in raw:
        if in_str:
            if esc:
                esc = False
            elif b == 0x5C:  # backslash
                esc = True
            elif b == 0x22:
                in_str = False
        elif b == 0x22:
            in_str = True
        elif b in (0x5B, 0x7B):  # [ {
            depth += 1
            if depth > limit:
                return True
        elif b in (0x5D, 0x7D):
            depth -= 1
    return False


def _int(text: str) -> int | _Unrepresentable:
    if len(text) > 17:
        return _Unrepresentable(text)
    v = int(text)
    return v if abs(v) <= MAX_JSON_INT else _Unrepresentable(text)


def _float(text: str) -> float | _Unrepresentable:
    v = float(text)
    return v if math.isfinite(v) else _Unrepresentable(text)


def _find_unrepresentable(v: Any, path: str) -> tuple[str, _Unrepresentable] | None:
    if isinstance(v, _Unrepresentable):
        return path, v
    items = v.items() if isinstance(v, dict) else enumerate(v) if isinstance(v, list) else ()
    for k, child in items:
        found = _find_unrepresentable(child, f"{path}.{k}" if path and isinstance(k, str) else
                                      f"{path}[{k}]" if path else str(k))
        if found:
            return found
    return None


def parse_object(raw: bytes) -> dict[str, Any]:
    """The body as a JSON object, or :class:`Refusal`."""
    if _too_deep(raw, MAX_JSON_DEPTH):
        raise Refusal(400, f"body: JSON nested deeper than {MAX_JSON_DEPTH} levels")
    try:
        body = json.loads(raw, parse_int=_int, parse_float=_float, parse_constant=_Unrepresentable)
    except (ValueError, RecursionError) as exc:  # UnicodeDecodeError is a ValueError
        raise Refusal(400, f"body: not JSON ({exc})") from None
    if not isinstance(body, dict):
        raise Refusal(400, f"body: must be a JSON object, got {type(body).__name__}")
    found = _find_unrepresentable(body, "")
    if found:
        field, bad = found
        raise Refusal(422, f"{field}: {bad.text} is not a finite number within +-2**53", field)
    return body


# ---- request models --------------------------------------------------------------------------------

class _Body(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class OnOff(_Body):
    on: bool


class ContrastBody(_Body):
    contrast_k: Annotated[float, Field(ge=1.0, le=30.0)]


class EmptyBody(_Body):
    pass


class InjectFaultBody(_Body):
    marker_id: Annotated[int, Field(ge=0, le=255)]
    faults: Annotated[list[Annotated[str, Field(max_length=40)]], Field(max_length=16)]


class WorldBody(_Body):
    ambient_c: Annotated[float, Field(ge=-40.0, le=80.0)] | None = None
    background_c: Annotated[float, Field(ge=-40.0, le=80.0)] | None = None
    extra_load_w: Annotated[float, Field(ge=0.0, le=20.0)] | None = None


def _loc(loc: tuple[Any, ...]) -> str:
    return ".".join(str(p) for p in loc) or "body"


def validation_refusal(exc: ValidationError, status: int = 422) -> Refusal:
    err = exc.errors()[0]
    loc = tuple(err.get("loc", ()))
    field = _loc(loc)
    msg = "unknown field" if err.get("type") == "extra_forbidden" else err.get("msg", "invalid")
    return Refusal(status, f"{field}: {msg}", field)


def query_refusal(errors: list[dict[str, Any]]) -> Refusal:
    """A refusal from FastAPI's request validation errors (query and header parameters)."""
    err = errors[0] if errors else {}
    loc = tuple(err.get("loc", ()))
    field = _loc(loc[1:] if loc and loc[0] in ("query", "header", "path", "body") else loc)
    return Refusal(400, f"{field}: {err.get('msg', 'invalid')}", field)


def read_model(raw: bytes, model: type[BaseModel]) -> Any:
    """Parse ``raw`` and validate it as ``model``, or :class:`Refusal`."""
    body = parse_object(raw)
    try:
        return model.model_validate(body)
    except ValidationError as exc:
        raise validation_refusal(exc) from None
