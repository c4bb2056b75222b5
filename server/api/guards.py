"""Bad input at the HTTP edge: bodies too large, 422s that always encode, numbers LCM can carry.

- `BodyLimitMiddleware` answers 413 to a body larger than `Settings.max_body_bytes` (by its
  Content-Length, or while it streams in), before any route parses it; `POST /api/stop`'s body
  is drained unread (stopping is never refused, whatever came with it).
- `validation_error_handler` answers FastAPI's `RequestValidationError` with the body the
  OpenAPI declares (`HTTPValidationError`), with the rejected values made JSON-safe: NaN,
  Infinity and 1e999 (which JSON parsing turns into infinity) are echoed as strings. FastAPI's
  own handler fails to encode them and answers 500.
- `SafeJSONResponse` is every JSON answer (the app's default response class and the body of
  every error handler): whatever a request carried into it (a lone surrogate `"\ud800"`, which
  UTF-8 cannot encode and which made every 422 that echoed it a 500; a NaN), the body encodes.
- `unprocessable(reason)` is the same 422 shape for a refusal a route decides (a goal outside
  the map, a full mission queue), so every 422 matches the schema.
"""

from __future__ import annotations

import json
import math
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from fastapi import HTTPException, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse, Response
from starlette.exceptions import HTTPException as StarletteHTTPException

from server.core.security import STOP_PATH

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


def utf8_safe(text: str) -> str:
    """`text` with every lone surrogate (which UTF-8 cannot encode) as U+FFFD."""
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return "".join("\ufffd" if 0xD800 <= ord(c) <= 0xDFFF else c for c in text)
    return text


def json_safe(value: Any) -> Any:
    """`value` with every non-finite float as a string, every lone surrogate replaced and
    anything else JSON cannot hold as its `repr` (what a validation error echoes)."""
    if isinstance(value, float):
        return value if math.isfinite(value) else repr(value)
    if isinstance(value, str):
        return utf8_safe(value)
    if isinstance(value, (int, bool)) or value is None:
        return value
    if isinstance(value, dict):
        return {utf8_safe(str(k)): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return utf8_safe(repr(value))


class SafeJSONResponse(JSONResponse):
    """A JSON answer that always encodes: when the content holds what JSON or UTF-8 cannot
    (a lone surrogate, a NaN, an object), it is sent as `json_safe` makes it."""

    def render(self, content: Any) -> bytes:
        try:
            return super().render(content)
        except (TypeError, ValueError):  # UnicodeEncodeError is a ValueError
            return super().render(json_safe(content))


def error_items(errors: Any) -> list[dict[str, Any]]:
    """Pydantic's error list as the OpenAPI's `ValidationError` items (loc, msg, type, input)."""
    items = []
    for error in errors:
        item: dict[str, Any] = {
            "loc": [
                json_safe(p if isinstance(p, (str, int)) else str(p)) for p in error.get("loc", ())
            ],
            "msg": utf8_safe(str(error.get("msg", ""))),
            "type": str(error.get("type", "value_error")),
        }
        if "input" in error:
            item["input"] = json_safe(error["input"])
        items.append(item)
    return items


async def validation_error_handler(_request: Request, exc: Exception) -> JSONResponse:
    """422 `{"detail": [...]}` for a body, path or query that does not validate."""
    assert isinstance(exc, RequestValidationError)
    return SafeJSONResponse(status_code=422, content={"detail": error_items(exc.errors())})


async def http_error_handler(_request: Request, exc: Exception) -> Response:
    """FastAPI's HTTPException answer (`{"detail": ...}`), in a body that always encodes (a
    route's message may quote what the request named)."""
    assert isinstance(exc, StarletteHTTPException)
    if exc.status_code in (204, 304):
        return Response(status_code=exc.status_code, headers=exc.headers)
    return SafeJSONResponse({"detail": exc.detail}, exc.status_code, headers=exc.headers)


def unprocessable(reason: str, *loc: str | int) -> HTTPException:
    """A 422 with the validation error's shape: `{"detail": [{"loc", "msg", "type"}]}`."""
    detail = [{"loc": list(loc) or ["body"], "msg": reason, "type": "value_error"}]
    return HTTPException(422, detail)


class BodyLimitMiddleware:
    """413 for a request body above `max_bytes` (declared or streamed)."""

    def __init__(self, app: ASGIApp, max_bytes: int) -> None:
        self.app = app
        self.max_bytes = max_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        if scope.get("method") == "POST" and scope.get("path") == STOP_PATH:
            await self.app(scope, _unread(receive), send)  # stopping is never refused
            return
        declared = dict(scope["headers"]).get(b"content-length")
        try:
            too_big = declared is not None and int(declared) > self.max_bytes
        except ValueError:
            too_big = False
        if too_big:
            await _too_large(send, self.max_bytes)
            return
        seen = 0
        started = refused = False

        async def limited_receive() -> Message:
            nonlocal seen, refused
            if refused:
                return {"type": "http.disconnect"}
            message = await receive()
            if message["type"] == "http.request":
                seen += len(message.get("body", b""))
                if seen > self.max_bytes:
                    # answered 413 now (a route would make the parse error a 400) and the app
                    # sees the client gone; whatever it answers is dropped
                    refused = True
                    if not started:
                        await _too_large(send, self.max_bytes)
                    return {"type": "http.disconnect"}
            return message

        async def tracking_send(message: Message) -> None:
            nonlocal started
            if refused:
                return
            if message["type"] == "http.response.start":
                started = True
            await send(message)

        try:
            await self.app(scope, limited_receive, tracking_send)
        except _BodyTooLargeError:
            if not started:
                await _too_large(send, self.max_bytes)
        except Exception:
            if not refused:
                raise


def _unread(receive: Receive) -> Receive:
    """A receive that drains the request's body unread and hands the app an empty one."""

    async def drained() -> Message:
        while True:
            message = await receive()
            if message["type"] != "http.request":
                return message
            if not message.get("more_body", False):
                return {"type": "http.request", "body": b"", "more_body": False}

    return drained


class _BodyTooLargeError(Exception):
    """A streamed body passed the limit."""


async def _too_large(send: Send, max_bytes: int) -> None:
    body = json.dumps({"detail": f"request body larger than {max_bytes} bytes"}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    await send({"type": "http.response.start", "status": 413, "headers": headers})
    await send({"type": "http.response.body", "body": body})
