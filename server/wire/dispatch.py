"""Client messages to their handlers: each room registers what a message means to it (as viser's
`register_handler`); the transport only hands over the text and sends back the reply.

    handlers = ClientHandlers(refusals=(CommandError, ControlRefusedError))
    handlers.register(GoalMessage, lambda m: missions.set_goal(m.x, m.y, m.theta))

`handle(text)` refuses a message longer than `max_bytes`, parses it (`parse_client_message`),
refuses a control message from a connection without the token (`OPEN_MESSAGES` need none), then
calls the message's handlers in the order they were registered (STOP: the missions, then the
workbench). A handler's result is sent back when it is a server frame (`ping`'s `pong`). A
handler that raises one of `refusals` gets an `error` frame with the reason; any other exception
is logged and answered as a server error: the connection stays open either way.
"""

from __future__ import annotations

import logging
from collections import defaultdict
from collections.abc import Callable
from typing import Any, TypeVar

from server.wire.protocol import (
    CLIENT_MESSAGES,
    OPEN_MESSAGES,
    SERVER_FRAMES,
    ClientMessage,
    ClientMessageError,
    ErrorFrame,
    PingMessage,
    PongFrame,
    ServerFrame,
    encode,
    parse_client_message,
)

log = logging.getLogger(__name__)

M = TypeVar("M")
NOT_AUTHORIZED = (
    "not authorized: connect with ?token=TOKEN (the dashboard URL botlab serve prints carries it)"
)


class ClientHandlers:
    """The handlers of the client messages, by message class.

    Args:
        refusals: Exceptions that mean "not as asked" (the reason goes back to the client);
            any other exception of a handler is a failure of the server.
    """

    def __init__(self, refusals: tuple[type[Exception], ...] = ()) -> None:
        self.refusals = refusals
        self._handlers: defaultdict[type[Any], list[Callable[[Any], object]]] = defaultdict(list)
        self.register(PingMessage, lambda message: PongFrame(id=message.id))

    def register(self, kind: type[M], handler: Callable[[M], object]) -> None:
        """Call `handler(message)` for every `kind` message (after the ones registered before)."""
        if kind not in CLIENT_MESSAGES:
            raise TypeError(f"{kind.__name__} is not a client message of the protocol")
        self._handlers[kind].append(handler)

    def handled(self) -> set[type[Any]]:
        """The message classes that have a handler."""
        return {kind for kind, handlers in self._handlers.items() if handlers}

    def handle(self, text: str, *, authorized: bool = True, max_bytes: int = 65_536) -> str | None:
        """Carry out one client text frame; returns the reply frame (`pong`, `error`) or None.

        Args:
            text: The text frame.
            authorized: The connection presented the run's token: it may send control messages.
            max_bytes: Longer messages are refused unparsed.
        """
        if len(text) > max_bytes:
            return _error(f"message of {len(text)} bytes: at most {max_bytes}")
        try:
            message = parse_client_message(text)
        except ClientMessageError as exc:
            return _error(str(exc))
        if not authorized and not isinstance(message, OPEN_MESSAGES):
            return _error(f"{message.type}: {NOT_AUTHORIZED}")
        reply = self.dispatch(message)
        return None if reply is None else encode(reply)

    def dispatch(self, message: ClientMessage) -> ServerFrame | None:
        """Run the handlers of a parsed message; the first server frame one returns, an
        `error` frame when one refuses or fails (the later handlers do not run)."""
        handlers = self._handlers.get(type(message))
        if not handlers:
            return ErrorFrame(message=f"{message.type}: this server does not handle it")
        reply: ServerFrame | None = None
        for handler in handlers:
            try:
                result = handler(message)
            except self.refusals as exc:
                return ErrorFrame(message=f"{message.type}: {exc}")
            except Exception as exc:  # a failure inside the server: tell the client, go on
                log.exception("websocket message %r failed", message.type)
                return ErrorFrame(message=f"{message.type}: server error: {exc}")
            if reply is None and isinstance(result, SERVER_FRAMES):
                reply = result
        return reply


def _error(message: str) -> str:
    return encode(ErrorFrame(message=message))
