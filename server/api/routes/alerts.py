"""`GET /api/alerts` (the kept alerts), `POST /api/alerts/ack` (the operator has seen them)."""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter, HTTPException

from botlab.jsonable import to_jsonable
from server.api.deps import StateDep
from server.api.models import AlertsAcked
from server.core.security import CONTROL, CONTROL_RESPONSES, ERROR_BODY
from server.wire.protocol import AckAlertMessage

router = APIRouter(prefix="/alerts", tags=["alerts"])


@router.get("")
def list_alerts(state: StateDep) -> list[dict[str, Any]]:
    """Oldest first: key, level, source, message, first_s / last_s (wall clock), count,
    active (still the case), acknowledged, detail (e.g. a crashed node's last log lines)."""
    alerts: list[dict[str, Any]] = to_jsonable(state.alerts())
    return alerts


@router.post(
    "/ack",
    response_model=AlertsAcked,
    dependencies=CONTROL,
    responses={**CONTROL_RESPONSES, 404: {"description": "no such alert", **ERROR_BODY}},
)
def acknowledge(body: AckAlertMessage, state: StateDep) -> AlertsAcked:
    """The websocket's `ack_alert` message over REST: mark one alert (`key`) or every alert as seen;
    a new occurrence asks again."""
    try:
        return AlertsAcked(acknowledged=state.acknowledge_alert(body.key))
    except KeyError:
        raise HTTPException(404, f"no alert {body.key!r}") from None
