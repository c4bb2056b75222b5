"""Client messages go to the handlers the rooms registered; each is the body of its REST route."""

from __future__ import annotations

import json

import pytest
from fastapi.testclient import TestClient

from server.control.commands import CommandError
from server.wire.dispatch import ClientHandlers
from server.wire.protocol import (
    CLIENT_MESSAGES,
    GoalMessage,
    Rect,
    ResumeMessage,
    StopMessage,
)


def test_handlers_run_in_order_and_refusals_come_back_as_error_frames() -> None:
    calls: list[str] = []
    handlers = ClientHandlers(refusals=(CommandError,))
    handlers.register(StopMessage, lambda _m: calls.append("missions"))
    handlers.register(StopMessage, lambda _m: calls.append("workbench"))
    assert handlers.handle('{"type": "stop"}') is None and calls == ["missions", "workbench"]

    def refuse(message: GoalMessage) -> None:
        raise CommandError(f"goal {message.x} m beyond the map")

    handlers.register(GoalMessage, refuse)
    error = json.loads(handlers.handle('{"type": "goal", "x": 90, "y": 0}') or "")
    assert error == {"type": "error", "message": "goal: goal 90.0 m beyond the map"}

    def broken(_message: ResumeMessage) -> None:
        raise RuntimeError("injected")

    handlers.register(ResumeMessage, broken)
    error = json.loads(handlers.handle('{"type": "resume"}') or "")
    assert error["message"] == "resume: server error: injected"
    unhandled = json.loads(handlers.handle('{"type": "ack_alert"}') or "")
    assert "does not handle" in unhandled["message"]
    pong = json.loads(handlers.handle('{"type": "ping", "id": 3}') or "")
    assert pong == {"type": "pong", "id": 3}
    refused = json.loads(handlers.handle('{"type": "stop"}', authorized=False) or "null")
    assert refused is None  # stop needs no token
    refused = json.loads(handlers.handle('{"type": "resume"}', authorized=False) or "")
    assert "not authorized" in refused["message"]
    with pytest.raises(TypeError):
        handlers.register(Rect, lambda _m: None)  # not a client message


def test_the_app_handles_every_client_message(client: TestClient) -> None:
    runtime = client.app.state.runtime  # type: ignore[attr-defined]
    assert runtime.handlers.handled() == set(CLIENT_MESSAGES)


def test_each_client_message_is_the_body_of_its_rest_route(client: TestClient) -> None:
    """One schema per command: the OpenAPI's body of the route `REST` is the message itself."""
    paths = client.app.openapi()["paths"]  # type: ignore[attr-defined]
    for message in CLIENT_MESSAGES:
        if not message.REST:
            continue
        method, path = message.REST.split(" ")
        operation = paths[path][method.lower()]
        if method == "DELETE":
            assert "requestBody" not in operation, message.REST
            continue
        schema = operation["requestBody"]["content"]["application/json"]["schema"]
        refs = [schema.get("$ref")] + [s.get("$ref") for s in schema.get("anyOf", [])]
        assert f"#/components/schemas/{message.__name__}" in refs, message.REST
    # the same JSON for both: a websocket message, `type` and all, is a good REST body
    assert client.post("/api/alerts/ack", json={"type": "ack_alert"}).status_code == 200
    assert client.post("/api/alerts/ack", json={"type": "goal"}).status_code == 422
    assert client.post("/api/stop", json={"type": "stop"}).status_code == 200
    assert client.post("/api/stop").status_code == 200  # a body-less stop still stops
