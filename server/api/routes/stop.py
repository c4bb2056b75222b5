"""`POST /api/stop`: zero velocity, STOP motion, cancel the goal and every mission."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.deps import MissionsDep
from server.api.models import Accepted
from server.security import CONTROL_RESPONSES, NOT_FORM

router = APIRouter(prefix="/stop", tags=["drive"])


@router.post("", response_model=Accepted, dependencies=NOT_FORM, responses=CONTROL_RESPONSES)
def post_stop(missions: MissionsDep) -> Accepted:
    """Open without the token (it can only stop the robot), but never to a form."""
    missions.stop()
    return Accepted(detail="stopped")
