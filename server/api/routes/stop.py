"""`POST /api/stop`: zero velocity, STOP motion, cancel the goal, every mission and a running
workbench procedure."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Body, HTTPException

from server.api.deps import RuntimeDep
from server.api.models import Accepted
from server.core.security import CONTROL_RESPONSES, NOT_FORM
from server.wire.protocol import ErrorFrame, StopMessage

router = APIRouter(prefix="/stop", tags=["drive"])


ANY_BODY: dict[str, Any] = {
    "requestBody": {
        "description": "ignored: stopping never depends on what came with it",
        "content": {"application/json": {"schema": {"anyOf": [{}]}}},
    }
}
"""The body is drained unread (`server.api.guards.BodyLimitMiddleware`): any is taken."""


@router.post(
    "",
    response_model=Accepted,
    dependencies=NOT_FORM,
    responses=CONTROL_RESPONSES,
    openapi_extra=ANY_BODY,
)
def post_stop(runtime: RuntimeDep, body: Annotated[StopMessage | None, Body()] = None) -> Accepted:
    """The websocket's `stop` message over REST (its body may be left out), carried out by the
    same handlers (the missions, the workbench). Open without the token (it can only stop the
    robot) and whatever its body (it is not read), but never to a form."""
    reply = runtime.handlers.dispatch(body or StopMessage())
    if isinstance(reply, ErrorFrame):
        raise HTTPException(500, reply.message)
    return Accepted(detail="stopped")
