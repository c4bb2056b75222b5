"""`/ws`: the websocket of docs/ws-protocol.md. One sender task per client drains its outbox.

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
from server.api.runtime import Runtime
from server.control.commands import CommandError
from server.control.gate import ControlRefusedError
from server.core.security import AUTHORIZED_KEY
from server.feed.hub import Hub
from server.feed.outbox import MapUpdate, Outbox
from server.wire.protocol import (
    AckAlertMessage,
    CancelGoalMessage,
    ClientMessageError,
    ErrorFrame,
    GoalMessage,
    NodesFrame,
    PingMessage,
    PongFrame,
    ResumeMessage,
    SetPoseMessage,
    StopMessage,
    VelocityMessage,
    encode,
    parse_client_message,
)

log = logging.getLogger(__name__)

router = APIRouter(tags=["websocket"])


OPEN_MESSAGES = (PingMessage, StopMessage)
"""Messages a client without the token may send (`stop` can only stop the robot)."""


def handle_client_message(
    text: str, runtime: Runtime, *, authorized: bool = True, max_bytes: int = 65_536
) -> str | None:
    """Carry out one client message; returns a reply frame (`pong` / `error`) or None.

    Args:
        text: The text frame.
        runtime: The commands (velocity), the missions (goals, STOP, pose, resume) and the
            state (alerts acknowledged).
        authorized: The connection presented the run's token: it may send control messages.
        max_bytes: Longer messages are refused unparsed.
    """
    if len(text) > max_bytes:
        return encode(ErrorFrame(message=f"message of {len(text)} bytes: at most {max_bytes}"))
    try:
        message = parse_client_message(text)
    except ClientMessageError as exc:
        return encode(ErrorFrame(message=str(exc)))
    if not authorized and not isinstance(message, OPEN_MESSAGES):
        return encode(
            ErrorFrame(
                message=f"{message.type}: not authorized: connect with ?token=TOKEN (the "
                "dashboard URL botlab serve prints carries it)"
            )
        )
    commands, missions = runtime.commands, runtime.missions
    try:
        if isinstance(message, PingMessage):
            return encode(PongFrame(id=message.id))
        if isinstance(message, GoalMessage):
            missions.set_goal(message.x, message.y, message.theta)
        elif isinstance(message, CancelGoalMessage):
            missions.cancel_goal()
        elif isinstance(message, VelocityMessage):
            commands.velocity(message.vx, message.wz)
        elif isinstance(message, StopMessage):
            missions.stop()
            if runtime.bench is not None:
                runtime.bench.stop()
        elif isinstance(message, SetPoseMessage):
            missions.set_pose(message.x, message.y, message.theta)
        elif isinstance(message, ResumeMessage):
            missions.resume()
        elif isinstance(message, AckAlertMessage):
            runtime.state.acknowledge_alert(message.key)
    except KeyError as exc:
        return encode(ErrorFrame(message=f"{message.type}: no alert {exc}"))
    except (CommandError, ControlRefusedError) as exc:
        return encode(ErrorFrame(message=f"{message.type}: {exc}"))
    except Exception as exc:  # a failure inside the server: tell the client, keep the socket
        log.exception("websocket message %r failed", message.type)
        return encode(ErrorFrame(message=f"{message.type}: server error: {exc}"))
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
                handle_client_message,
                text,
                runtime,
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
