"""`/ws`: the websocket of docs/ws-protocol.md. One sender task per client drains its outbox.

A client that does not read only blocks its own sender (its outbox keeps the latest frames and
counts the rest); the LCM thread and the other clients never wait for it. A client that vanishes
is dropped from the hub, whatever it was doing.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from typing import Any

from fastapi import APIRouter, WebSocket, WebSocketDisconnect

from server.api.deps import get_runtime
from server.commands import CommandError, Commands
from server.frames import json_frame
from server.hub import Hub
from server.outbox import MapUpdate, Outbox

log = logging.getLogger(__name__)

router = APIRouter(tags=["websocket"])


def _number(msg: dict[str, Any], key: str, default: float | None = None) -> float:
    value = msg.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise CommandError(f"{key!r} must be a number")
    return float(value)


def handle_client_message(
    text: str, commands: Commands, max_vx: float, max_wz: float
) -> str | None:
    """Carry out one client message; returns a reply frame (`pong` / `error`) or None."""
    try:
        msg = json.loads(text)
    except json.JSONDecodeError as exc:
        return json_frame("error", message=f"bad JSON: {exc.msg} at position {exc.pos}")
    if not isinstance(msg, dict) or not isinstance(msg.get("type"), str):
        return json_frame("error", message="a message must be a JSON object with a string 'type'")
    kind = msg["type"]
    try:
        if kind == "ping":
            return json_frame("pong", id=msg.get("id"))
        if kind == "goal":
            theta = msg.get("theta")
            commands.set_goal(
                _number(msg, "x"),
                _number(msg, "y"),
                None if theta is None else _number(msg, "theta"),
            )
        elif kind == "cancel_goal":
            commands.cancel_goal()
        elif kind == "velocity":
            vx, wz = _number(msg, "vx"), _number(msg, "wz", 0.0)
            if abs(vx) > max_vx or abs(wz) > max_wz:
                raise CommandError(f"velocity limits: |vx| <= {max_vx} m/s, |wz| <= {max_wz} rad/s")
            commands.velocity(vx, wz)
        elif kind == "stop":
            commands.stop()
        elif kind == "set_pose":
            commands.set_pose(_number(msg, "x"), _number(msg, "y"), _number(msg, "theta"))
        else:
            return json_frame("error", message=f"unknown message type {kind!r}")
    except CommandError as exc:
        return json_frame("error", message=f"{kind}: {exc}")
    except Exception as exc:  # a failure inside the server: tell the client, keep the socket
        log.exception("websocket message %r failed", kind)
        return json_frame("error", message=f"{kind}: server error: {exc}")
    return None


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
    await websocket.accept()
    loop = asyncio.get_running_loop()
    wake = asyncio.Event()

    def notify() -> None:
        with contextlib.suppress(RuntimeError):  # the loop is closing
            loop.call_soon_threadsafe(wake.set)

    outbox = runtime.hub.connect(notify)
    # the sticky `nodes` frame is from the last state change: its uptimes are stale
    outbox.put(json_frame("nodes", nodes=runtime.supervisor.public()), "nodes")
    sender = asyncio.create_task(send_loop(websocket, outbox, wake, runtime.hub))
    s = runtime.settings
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
                outbox.put(json_frame("error", message="send JSON text frames, not binary"))
                continue
            reply = await asyncio.to_thread(
                handle_client_message, text, runtime.commands, s.max_vx_m_s, s.max_wz_rad_s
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
