"""`/ws`: the websocket of docs/ws-protocol.md. One sender task per client drains its outbox.

A transport that knows nothing of what messages mean: a text frame goes to the runtime's
`ClientHandlers` (`server.wire.dispatch`), where each room registered what a message does to it,
and the reply (a `pong`, an `error`) comes back to the sender.

A client that does not read only blocks its own sender (its outbox keeps the latest frames and
counts the rest); the LCM thread and the other clients never wait for it. A client that vanishes
is dropped from the hub, whatever it was doing.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from server.api.deps import get_runtime
from server.core.security import AUTHORIZED_KEY
from server.feed.hub import Hub
from server.feed.outbox import MapUpdate, Outbox
from server.wire.protocol import (
    ErrorFrame,
    NodesFrame,
    encode,
)

log = logging.getLogger(__name__)

router = APIRouter(tags=["websocket"])


async def send_loop(websocket: WebSocket, outbox: Outbox, wake: asyncio.Event, hub: Hub) -> None:
    """Send the outbox's frames as they come, until the socket fails."""
    while True:
        frame = outbox.pop()
        if frame is None:
            await wake.wait()
            wake.clear()
            continue
        if isinstance(frame, MapUpdate):
            data = await asyncio.to_thread(hub.render, frame)
            if data is not None:
                await websocket.send_bytes(data)
        elif isinstance(frame, bytes):
            await websocket.send_bytes(frame)
        else:
            await websocket.send_text(frame)


@router.websocket("/ws")
async def websocket_endpoint(websocket: WebSocket) -> None:
    runtime = get_runtime(websocket)
    authorized = bool(websocket.scope.get(AUTHORIZED_KEY, False))
    await websocket.accept()
    loop = asyncio.get_running_loop()
    wake = asyncio.Event()

    def notify() -> None:
        with contextlib.suppress(RuntimeError):  # the loop is closing
            loop.call_soon_threadsafe(wake.set)

    outbox = runtime.views.connect(notify)
    # the state's nodes are from the last state change: their uptimes are stale
    outbox.put(encode(NodesFrame(nodes=runtime.supervisor.public())), "nodes")
    sender = asyncio.create_task(send_loop(websocket, outbox, wake, runtime.hub))
    try:
        while True:
            receive = asyncio.ensure_future(websocket.receive())
            done, _ = await asyncio.wait({receive, sender}, return_when=asyncio.FIRST_COMPLETED)
            if sender in done:
                receive.cancel()
                break
            message = receive.result()
            if message["type"] == "websocket.disconnect":
                break
            text = message.get("text")
            if text is None:
                outbox.put(encode(ErrorFrame(message="send JSON text frames, not binary")))
                continue
            reply = await asyncio.to_thread(
                runtime.handlers.handle,
                text,
                authorized=authorized,
                max_bytes=runtime.settings.ws_max_message_bytes,
            )
            if reply is not None:
                outbox.put(reply)
    except (WebSocketDisconnect, RuntimeError) as exc:
        log.debug("websocket client gone: %r", exc)
    finally:
        runtime.hub.disconnect(outbox)
        sender.cancel()
        with contextlib.suppress(BaseException):
            await sender
