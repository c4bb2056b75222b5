"""The Foxglove port behind the same gate as the rest: Host allowlist, Origin check, the token.

foxglove-sdk's WebSocket server takes any Host and any Origin and has no hook to refuse a
handshake, so a page the user merely visited could read the map, the poses and the raw bus from
it. The SDK's server therefore listens on a loopback port of its own, chosen by the kernel, and
this gate owns the Foxglove port (`Settings.foxglove_port`): it checks every handshake, then
relays the frames both ways. The checks (`foxglove_verdict`, pure) are the dashboard's
(`server.core.security.judge`) with Foxglove's own origins:

1. **Host** must name this server (`AccessPolicy.host_allowed`: DNS rebinding).
2. **Origin**, when a browser sends one, must be Foxglove's app (`https://app.foxglove.dev`,
   `Settings.foxglove_allowed_origins`), a loopback origin (a Foxglove run locally), or one of
   `Settings.allowed_origins`. Foxglove's desktop app and scripts send none.
3. **Token**: a wrong one is a 401; a client off loopback must present it (`?token=` or
   `Authorization: Bearer`), as reads off loopback need it on the HTTP port.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import threading
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from http import HTTPStatus
from urllib.parse import urlsplit

from websockets.asyncio.client import ClientConnection, connect
from websockets.asyncio.server import Server, ServerConnection, serve
from websockets.datastructures import Headers
from websockets.exceptions import ConnectionClosed
from websockets.http11 import Request, Response
from websockets.typing import Subprotocol

from server.core.config import LOOPBACK_NAMES, is_loopback
from server.core.security import AccessPolicy, presented_token

log = logging.getLogger(__name__)

FOXGLOVE_APP_ORIGIN = "https://app.foxglove.dev"
"""Foxglove's web app (the default of `Settings.foxglove_allowed_origins`)."""
SUBPROTOCOLS = (Subprotocol("foxglove.sdk.v1"), Subprotocol("foxglove.websocket.v1"))
"""The Foxglove WebSocket protocols a client may ask for (relayed to the SDK's server)."""


@dataclass(frozen=True)
class FoxgloveAccess:
    """What the gate lets in.

    Attributes:
        policy: The HTTP port's policy (its Host allowlist, token and extra origins).
        origins: Origins allowed beside loopback ones (lower case, no trailing slash).
    """

    policy: AccessPolicy
    origins: frozenset[str]

    @classmethod
    def build(cls, policy: AccessPolicy, origins: Iterable[str]) -> FoxgloveAccess:
        return cls(policy, frozenset(o.rstrip("/").lower() for o in origins) | policy.origins)

    def origin_allowed(self, origin: str | None) -> bool:
        """No Origin, Foxglove's app (or another allowed one), or a loopback origin."""
        if origin is None:
            return True
        value = origin.strip().rstrip("/").lower()
        if value in self.origins or "*" in self.origins:
            return True
        parts = urlsplit(value)
        return parts.scheme in ("http", "https") and (parts.hostname or "") in {
            n.strip("[]") for n in LOOPBACK_NAMES
        }


def foxglove_verdict(
    access: FoxgloveAccess, headers: Mapping[str, str], query_string: str, remote_host: str
) -> tuple[int, str]:
    """(0, "") to let a handshake in, else (HTTP status, reason); pure.

    Args:
        access: What is allowed.
        headers: The handshake's headers, lower-case names.
        query_string: Its raw query string.
        remote_host: The client's address.
    """
    policy = access.policy
    host = headers.get("host")
    if not policy.host_allowed(host):
        return 403, f"Host {host!r} is not allowed (DNS rebinding protection)"
    origin = headers.get("origin")
    if not access.origin_allowed(origin):
        return 403, f"Origin {origin!r} is not allowed on the Foxglove port"
    if not policy.auth:
        return 0, ""
    shown = presented_token(dict(headers), query_string, policy.cookie)
    if shown.token is not None and not policy.token_matches(shown.token):
        return 401, "wrong token"
    if shown.token is None and (policy.reads_need_token or not is_loopback(remote_host)):
        return 401, "this server needs its token: ws://HOST:PORT/?token=..."
    return 0, ""


def _lower(headers: Headers) -> dict[str, str]:
    return {k.lower(): v for k, v in headers.raw_items()}


class FoxgloveGate:
    """Owns the Foxglove port on a thread of its own; relays admitted clients to `upstream_port`.

    Args:
        access: What is allowed.
        host: Address to bind.
        port: The Foxglove port (0: any free one).
        upstream_port: The SDK server's loopback port.
    """

    def __init__(self, access: FoxgloveAccess, host: str, port: int, upstream_port: int) -> None:
        self.access, self.host, self.upstream_port = access, host, upstream_port
        self._port = port
        self.refused = 0
        """Handshakes refused so far."""
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server: Server | None = None
        self._thread: threading.Thread | None = None

    @property
    def port(self) -> int:
        return self._port

    @property
    def url(self) -> str:
        return f"ws://{self.host}:{self._port}"

    def start(self) -> None:
        """Bind the port (RuntimeError when it cannot be bound) and serve on a thread."""
        ready = threading.Event()
        failure: list[BaseException] = []
        loop = asyncio.new_event_loop()

        async def open_server() -> None:
            self._server = await serve(
                self._relay,
                self.host,
                self._port,
                process_request=self._check,
                select_subprotocol=_choose,
                max_size=None,
                compression=None,
            )
            sockets = list(self._server.sockets)
            self._port = int(sockets[0].getsockname()[1]) if sockets else self._port

        def run() -> None:
            asyncio.set_event_loop(loop)
            try:
                loop.run_until_complete(open_server())
            except BaseException as exc:
                failure.append(exc)
                ready.set()
                loop.close()
                return
            ready.set()
            loop.run_forever()
            loop.run_until_complete(loop.shutdown_asyncgens())
            loop.close()

        self._loop = loop
        self._thread = threading.Thread(target=run, name="foxglove-gate", daemon=True)
        self._thread.start()
        ready.wait()
        if failure:
            self._loop = self._thread = None
            raise RuntimeError(f"could not open the Foxglove port {self._port}: {failure[0]}")

    def stop(self) -> None:
        loop, server = self._loop, self._server
        if loop is None or server is None:
            return

        async def close() -> None:
            server.close()
            with contextlib.suppress(Exception):
                await asyncio.wait_for(server.wait_closed(), 3.0)
            loop.stop()

        asyncio.run_coroutine_threadsafe(close(), loop)
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._loop = self._server = self._thread = None

    def _check(self, connection: ServerConnection, request: Request) -> Response | None:
        remote = connection.remote_address
        remote_host = str(remote[0]) if remote else ""
        query = urlsplit(request.path).query
        status, reason = foxglove_verdict(self.access, _lower(request.headers), query, remote_host)
        if status == 0:
            return None
        self.refused += 1
        log.warning("Foxglove port: refused %s (%s)", remote_host, reason)
        return connection.respond(HTTPStatus(status), reason + "\n")

    async def _relay(self, client: ServerConnection) -> None:
        chosen = client.subprotocol
        url = f"ws://127.0.0.1:{self.upstream_port}/"
        try:
            async with connect(
                url,
                subprotocols=[chosen] if chosen else None,
                max_size=None,
                compression=None,
                open_timeout=5,
            ) as upstream:
                pumps = [
                    asyncio.ensure_future(_pump(upstream, client)),
                    asyncio.ensure_future(_pump(client, upstream)),
                ]
                _done, pending = await asyncio.wait(pumps, return_when=asyncio.FIRST_COMPLETED)
                for task in pending:
                    task.cancel()
        except (OSError, ConnectionClosed, TimeoutError) as exc:
            log.debug("Foxglove relay ended: %r", exc)


async def _pump(
    source: ServerConnection | ClientConnection, sink: ServerConnection | ClientConnection
) -> None:
    with contextlib.suppress(ConnectionClosed):
        async for message in source:
            await sink.send(message)


def _choose(_connection: ServerConnection, offered: Sequence[Subprotocol]) -> Subprotocol | None:
    """The first Foxglove protocol the client offers (None: the handshake goes on without)."""
    for name in offered:
        if name in SUBPROTOCOLS:
            return name
    return None
