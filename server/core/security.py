"""Who may read and who may drive: the ground station's access control, as Jupyter Server does it.

Every request (HTTP and websocket, the dashboard, the REST API, `/ws`, `/docs`) passes three
checks in `AccessMiddleware`, before any route runs:

1. **Host**: the `Host` header must name this server (the loopback names, the bound address,
   `Settings.allowed_hosts`); anything else is a 403. This defeats DNS rebinding, where a page
   on `evil.example` resolves its own name to 127.0.0.1 and then reads or drives as same-origin.
2. **Origin**: a request that carries an `Origin` (every browser websocket and cross-site fetch
   does) must come from this server's own origin or one of `Settings.allowed_origins`; else 403.
   A request without one (curl, scripts, a same-origin GET) passes, as in Jupyter.
3. **Token**: the run's secret (`Settings.token`, `BOTLAB_TOKEN`, else random per run) may be
   presented as `Authorization: Bearer TOKEN`, `?token=TOKEN` (websockets, the first page) or
   the cookie a first `?token=` page sets. A wrong token is a 401. Reads (GET, the websocket's
   streams) need it only when `reads_need_token` (binding off loopback); control always needs
   it (`require_control`, the websocket's control messages, the 3D view's clicks), except
   `POST /api/stop`, which can only stop the robot.

Control requests must also not be sendable by a plain HTML form (`require_not_form`): a JSON
body (`Content-Type: application/json`), a bearer token or an `X-BotLab-Request` header.
Forms can set none of these, and a cross-site `fetch` that sets them needs a CORS preflight,
which this server never grants.

Pure parts (`AccessPolicy`) take headers in and answer booleans; the middleware and the FastAPI
dependencies are the edges.
"""

from __future__ import annotations

import hmac
import json
import logging
import re
import secrets
from collections.abc import Awaitable, Callable, Iterable, MutableMapping
from dataclasses import dataclass
from typing import Annotated, Any
from urllib.parse import parse_qsl, urlencode, urlsplit

from fastapi import Depends, HTTPException, Request
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from server.core.config import LOOPBACK_NAMES, is_loopback

log = logging.getLogger(__name__)

CONTROL_HEADER = "x-botlab-request"
"""A custom header that marks a request as a script's or the dashboard's (forms cannot set it)."""
AUTHORIZED_KEY = "botlab.authorized"
"""ASGI scope key the middleware sets: True when the request presented the right token."""
TOKEN_BYTES = 24
"""Random bytes in a generated token (32 URL-safe characters)."""

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]


STOP_PATH = "/api/stop"
"""`POST /api/stop` is never refused for its token (a stale cookie, a wrong one) nor for its
body (`server.api.guards.BodyLimitMiddleware` drops it unread): it can only stop the robot. Host
and Origin are checked as for every request, and it is never a form's (`require_not_form`)."""
NEEDS_TOKEN_REASON = "this server needs its token: open the URL it printed (…/?token=…)"
STALE_REASON = (
    "the token changed (the ground station restarted): open the URL it printed "
    "(…/?token=…); the old token's cookie is cleared"
)
STALE_PAGE_REASON = "stale token"
STALE_PAGE = """<!doctype html>
<html><head><meta charset="utf-8"><title>BotLab: the token changed</title></head>
<body style="font-family: sans-serif; max-width: 40em; margin: 3em auto">
<h1>The ground station's token changed</h1>
<p>This browser kept the token of an earlier run of the ground station; it has restarted with
a new one, so the old one was cleared.</p>
<p>Open the dashboard URL the ground station printed when it started (in its terminal or log:
<code>dashboard: http://…/?token=…</code>). A fixed token (<code>BOTLAB_TOKEN</code>) keeps the
same URL across restarts.</p>
<p>Stopping the robot (<code>POST /api/stop</code>) needs no token.</p>
</body></html>
"""
"""The page a browser with a stale token cookie gets at `/` (and any page), with status 401."""


TOKEN_IN_TEXT = re.compile(r"(?i)((?:[?&;]|%3f|%26)token(?:=|%3d))[^&\s\"';#]*")
"""`token=VALUE` in a URL's query (plain or percent-encoded)."""


def scrub_token(text: str) -> str:
    """`text` with the value of every `token=` query parameter as `[secret]` (as Jupyter
    Server keeps its token out of its access log)."""
    return TOKEN_IN_TEXT.sub(r"\1[secret]", text)


class TokenScrubber(logging.Filter):
    """Rewrites log records so no `?token=` value reaches the log (uvicorn's access lines,
    `"WebSocket /ws?token=…" [accepted]`, carry the path with its query)."""

    def filter(self, record: logging.LogRecord) -> bool:
        if isinstance(record.msg, str) and "token" in record.msg.lower():
            record.msg = scrub_token(record.msg)
        args = record.args
        if isinstance(args, tuple):
            record.args = tuple(scrub_token(a) if isinstance(a, str) else a for a in args)
        elif isinstance(args, dict):
            record.args = {k: scrub_token(v) if isinstance(v, str) else v for k, v in args.items()}
        return True


SCRUBBED_LOGGERS = ("uvicorn.access", "uvicorn.error", "uvicorn")
"""Loggers that write request paths (with their queries)."""


def scrub_tokens_from_logs() -> None:
    """`TokenScrubber` on every logger that writes request paths, once."""
    for name in SCRUBBED_LOGGERS:
        logger = logging.getLogger(name)
        if not any(isinstance(f, TokenScrubber) for f in logger.filters):
            logger.addFilter(TokenScrubber())


def new_token() -> str:
    """A fresh per-run secret."""
    return secrets.token_urlsafe(TOKEN_BYTES)


def host_name(host_header: str) -> str:
    """The name part of a Host header value (`127.0.0.1:8000` -> `127.0.0.1`, `[::1]:80` ->
    `[::1]`), lower case."""
    value = host_header.strip().lower()
    if value.startswith("["):
        end = value.find("]")
        return value[: end + 1] if end > 0 else value
    return value.rsplit(":", 1)[0] if value.count(":") == 1 else value


def cookie_name(port: int) -> str:
    """The token cookie's name: cookies ignore ports, so two servers on one host keep apart."""
    return f"botlab-token-{port}"


@dataclass(frozen=True)
class AccessPolicy:
    """What the checks allow (built once per app from the settings).

    Attributes:
        token: The run's secret; None: token checks off (`--no-auth`, loopback only).
        reads_need_token: Reads need the token too (binding off loopback).
        hosts: Host names (no port, lower case) this server answers to.
        origins: Origins (`scheme://host[:port]`) allowed beside the request's own.
        cookie: Name of the token cookie.
    """

    token: str | None
    reads_need_token: bool
    hosts: frozenset[str]
    origins: frozenset[str]
    cookie: str

    @classmethod
    def build(
        cls,
        *,
        token: str | None,
        bind_host: str,
        port: int,
        allowed_hosts: Iterable[str] = (),
        allowed_origins: Iterable[str] = (),
    ) -> AccessPolicy:
        """The policy of a server bound on `bind_host:port`."""
        hosts = {h.lower() for h in allowed_hosts} | set(LOOPBACK_NAMES)
        if bind_host not in ("0.0.0.0", "::", ""):
            hosts.add(host_name(bind_host if ":" not in bind_host else f"[{bind_host}]"))
        return cls(
            token=token,
            reads_need_token=token is not None and not is_loopback(bind_host),
            hosts=frozenset(hosts),
            origins=frozenset(o.rstrip("/").lower() for o in allowed_origins),
            cookie=cookie_name(port),
        )

    @property
    def auth(self) -> bool:
        """Token checks are on."""
        return self.token is not None

    def host_allowed(self, host_header: str | None) -> bool:
        """The Host header names this server ("*" in the allowed hosts allows any)."""
        if "*" in self.hosts:
            return True
        return host_header is not None and host_name(host_header) in self.hosts

    def origin_allowed(self, origin: str | None, host_header: str | None) -> bool:
        """No Origin (not a browser's cross-origin request), the request's own, or allowed."""
        if origin is None:
            return True
        origin = origin.strip().rstrip("/").lower()
        if origin in self.origins or "*" in self.origins:
            return True
        parts = urlsplit(origin)
        if parts.scheme not in ("http", "https") or not parts.netloc or host_header is None:
            return False  # "null" (sandboxed frames, file://) and junk
        return parts.netloc == host_header.strip().lower()

    def token_matches(self, candidate: str | None) -> bool:
        """`candidate` is the token (constant-time compare)."""
        if self.token is None or candidate is None:
            return False
        return hmac.compare_digest(candidate.encode(), self.token.encode())


@dataclass(frozen=True)
class Presented:
    """What a request showed of the token.

    Attributes:
        token: The token it presented (None: none).
        via: Where: "header", "query", "cookie" or "".
    """

    token: str | None
    via: str


def presented_token(headers: dict[str, str], query_string: str, cookie: str) -> Presented:
    """The token a request presents: `Authorization: Bearer`, then `?token=`, then the cookie.

    Args:
        headers: Request headers, lower-case names.
        query_string: The raw query string.
        cookie: The token cookie's name.
    """
    auth = headers.get("authorization", "")
    scheme, _, value = auth.partition(" ")
    if scheme.lower() in ("bearer", "token") and value.strip():
        return Presented(value.strip(), "header")
    for key, value in parse_qsl(query_string, keep_blank_values=True):
        if key == "token":
            return Presented(value, "query")
    kept = cookie_value(headers.get("cookie", ""), cookie)
    if kept is not None:
        return Presented(kept, "cookie")
    return Presented(None, "")


def cookie_value(header: str, name: str) -> str | None:
    """The value of cookie `name` in a Cookie header, read leniently (as browsers write it:
    `a=1; b=2`): another app's malformed cookie on the same host (`a="x`) spoils nothing but
    itself (`http.cookies.SimpleCookie` dropped every cookie after it)."""
    for part in header.split(";"):
        key, sep, value = part.partition("=")
        if sep and key.strip() == name:
            value = value.strip()
            if len(value) >= 2 and value[0] == value[-1] == '"':
                value = value[1:-1]
            return value
    return None


def without_token(path: str, query_string: str) -> str:
    """`path?query` with the `token` parameter removed (where a `?token=` page redirects)."""
    kept = [(k, v) for k, v in parse_qsl(query_string, keep_blank_values=True) if k != "token"]
    return f"{path}?{urlencode(kept)}" if kept else path


@dataclass(frozen=True)
class Verdict:
    """The middleware's answer for one request.

    Attributes:
        status: 0 to pass on, else the HTTP status to answer with.
        reason: Why (the answer's body).
        authorized: The right token was presented.
        redirect: Where to send a browser that opened a page with a good `?token=` (with the
            cookie set), or "".
        stale_cookie: The token cookie is from an earlier run (the token changed): it is
            cleared, and a page is answered with one that says how to get the new URL.
    """

    status: int
    reason: str
    authorized: bool
    redirect: str = ""
    stale_cookie: bool = False


def judge(
    policy: AccessPolicy,
    *,
    kind: str,
    method: str,
    path: str,
    headers: dict[str, str],
    query_string: str,
) -> Verdict:
    """The checks of the module docstring, for one request (pure).

    Args:
        policy: The app's policy.
        kind: "http" or "websocket".
        method: HTTP method ("GET" for a websocket handshake).
        path: The request path.
        headers: Request headers, lower-case names.
        query_string: The raw query string.
    """
    host = headers.get("host")
    if not policy.host_allowed(host):
        return Verdict(403, f"Host {host!r} is not allowed (DNS rebinding protection)", False)
    if not policy.origin_allowed(headers.get("origin"), host):
        origin = headers.get("origin")
        return Verdict(403, f"Origin {origin!r} is not allowed (cross-site request)", False)
    if not policy.auth:
        return Verdict(0, "", True)
    shown = presented_token(headers, query_string, policy.cookie)
    stale = shown.via == "cookie" and not policy.token_matches(shown.token)
    if stale:  # a cookie from an earlier run: as if none was shown (it is cleared)
        shown = Presented(None, "")
    if kind == "http" and method == "POST" and path == STOP_PATH:
        return Verdict(0, "", policy.token_matches(shown.token), stale_cookie=stale)
    if shown.token is not None and not policy.token_matches(shown.token):
        return Verdict(401, "wrong token", False)
    authorized = shown.token is not None
    page = kind == "http" and method == "GET" and not path.startswith("/api/")
    if stale and page:
        return Verdict(401, STALE_PAGE_REASON, False, stale_cookie=True)
    if policy.reads_need_token and not authorized:
        reason = STALE_REASON if stale else NEEDS_TOKEN_REASON
        return Verdict(401, reason, False, stale_cookie=stale)
    if authorized and shown.via == "query" and page:
        return Verdict(0, "", True, redirect=without_token(path, query_string))
    return Verdict(0, "", authorized, stale_cookie=stale)


def clear_cookie_header(policy: AccessPolicy) -> str:
    """`Set-Cookie` value that deletes the token cookie (a stale one)."""
    return f"{policy.cookie}=; Path=/; Max-Age=0; HttpOnly; SameSite=Strict"


def cookie_header(policy: AccessPolicy) -> str:
    """`Set-Cookie` value carrying the token (HttpOnly, SameSite=Strict, the whole site)."""
    return f"{policy.cookie}={policy.token}; Path=/; HttpOnly; SameSite=Strict"


class AccessMiddleware:
    """ASGI middleware that applies `judge` to every HTTP request and websocket handshake.

    Refusals are JSON `{"detail": reason}` for HTTP (as FastAPI's errors) and an HTTP 403 / 401
    before the websocket is accepted. The verdict's `authorized` goes into the scope under
    `AUTHORIZED_KEY` for the routes and the websocket.
    """

    def __init__(self, app: ASGIApp, policy: AccessPolicy) -> None:
        self.app = app
        self.policy = policy

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}
        verdict = judge(
            self.policy,
            kind=scope["type"],
            method=scope.get("method", "GET"),
            path=scope.get("path", "/"),
            headers=headers,
            query_string=scope.get("query_string", b"").decode("latin-1"),
        )
        if verdict.status:
            log.info("refused %s %s: %s", scope["type"], scope.get("path"), verdict.reason)
            await _refuse(scope, send, verdict, self.policy)
            return
        if verdict.redirect:
            await _send_simple(
                send,
                302,
                b"",
                [
                    (b"location", verdict.redirect.encode()),
                    (b"set-cookie", cookie_header(self.policy).encode()),
                ],
            )
            return
        scope[AUTHORIZED_KEY] = verdict.authorized
        if verdict.stale_cookie and scope["type"] == "http":
            clear = (b"set-cookie", clear_cookie_header(self.policy).encode())

            async def clearing_send(message: Message) -> None:
                if message["type"] == "http.response.start":
                    message = {**message, "headers": [*message.get("headers", []), clear]}
                await send(message)

            await self.app(scope, receive, clearing_send)
            return
        await self.app(scope, receive, send)


async def _refuse(scope: Scope, send: Send, verdict: Verdict, policy: AccessPolicy) -> None:
    body = json.dumps({"detail": verdict.reason}).encode()
    extra = [(b"www-authenticate", b"Bearer")] if verdict.status == 401 else []
    if verdict.stale_cookie:
        extra.append((b"set-cookie", clear_cookie_header(policy).encode()))
    if verdict.reason == STALE_PAGE_REASON and scope["type"] == "http":
        page = STALE_PAGE.encode()
        await _send_simple(
            send, 401, page, [(b"content-type", b"text/html; charset=utf-8"), *extra]
        )
        return
    if scope["type"] == "websocket":
        # A denial before accept: the server answers the handshake with this HTTP response.
        await send(
            {
                "type": "websocket.http.response.start",
                "status": verdict.status,
                "headers": [(b"content-type", b"application/json"), *extra],
            }
        )
        await send({"type": "websocket.http.response.body", "body": body})
        return
    await _send_simple(send, verdict.status, body, [(b"content-type", b"application/json"), *extra])


async def _send_simple(
    send: Send, status: int, body: bytes, headers: list[tuple[bytes, bytes]]
) -> None:
    headers = [*headers, (b"content-length", str(len(body)).encode())]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})


# -- FastAPI dependencies: what control routes require -------------------------------------------

bearer_scheme = HTTPBearer(
    auto_error=False,
    scheme_name="token",
    description="The run's token (printed by `botlab serve` in the dashboard URL; "
    "`BOTLAB_TOKEN` fixes it): `Authorization: Bearer TOKEN`.",
)


def is_authorized(request: Request) -> bool:
    """The middleware found the right token on this request (always True with auth off)."""
    return bool(request.scope.get(AUTHORIZED_KEY, False))


def require_not_form(request: Request) -> None:
    """415 unless the request is one a plain HTML form cannot send (see the module docstring)."""
    headers = request.headers
    media = headers.get("content-type", "").split(";", 1)[0].strip().lower()
    if media == "application/json" or "authorization" in headers or CONTROL_HEADER in headers:
        return
    raise HTTPException(
        415,
        "control requests need a JSON body (Content-Type: application/json), a bearer token "
        f"or an {CONTROL_HEADER} header",
    )


def require_control(
    request: Request,
    _credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)],
) -> None:
    """401 without the run's token, 415 for what a form could send."""
    if not is_authorized(request):
        raise HTTPException(
            401,
            "this action needs the run's token: Authorization: Bearer TOKEN (the dashboard URL "
            "botlab serve prints carries it)",
            headers={"WWW-Authenticate": "Bearer"},
        )
    require_not_form(request)


def require_token(
    request: Request,
    _credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(bearer_scheme)],
) -> None:
    """401 without the run's token, for a read that hands out what a recording or a node's
    log holds (any local user could download them)."""
    if not is_authorized(request):
        raise HTTPException(
            401,
            "this read needs the run's token: Authorization: Bearer TOKEN (the dashboard URL "
            "botlab serve prints carries it)",
            headers={"WWW-Authenticate": "Bearer"},
        )


TOKEN_READ = [Depends(require_token)]
"""Reads that need the token even on loopback: recordings' contents, node logs."""

CONTROL = [Depends(require_control)]
"""`dependencies=` of every route that moves the bot or changes state."""
NOT_FORM = [Depends(require_not_form)]
"""`dependencies=` of `POST /api/stop` (no token needed: it can only stop the robot)."""
ERROR_BODY: dict[str, Any] = {
    "content": {
        "application/json": {
            "schema": {
                "type": "object",
                "properties": {"detail": {"type": "string"}},
                "required": ["detail"],
            }
        }
    }
}
ACCESS_RESPONSES: dict[int | str, dict[str, Any]] = {
    401: {"description": "no token, or a wrong one", **ERROR_BODY},
    403: {"description": "Host or Origin not allowed", **ERROR_BODY},
}
"""Responses every operation may give (declared in the OpenAPI)."""
CONTROL_RESPONSES: dict[int | str, dict[str, Any]] = {
    400: {"description": "the body is not JSON", **ERROR_BODY},
    413: {"description": "the body is larger than `max_body_bytes`", **ERROR_BODY},
    415: {"description": "sent as a form could: needs a JSON body or a header", **ERROR_BODY},
    409: {"description": "refused while a replay is shown (control is off)", **ERROR_BODY},
}
"""Responses control operations may give beside `ACCESS_RESPONSES`."""
