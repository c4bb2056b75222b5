"""`POST /api/stop`: zero velocity, STOP motion, cancel the goal and every mission."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.deps import MissionsDep
from server.api.models import Accepted

router = APIRouter(prefix="/stop", tags=["drive"])


@router.post("", response_model=Accepted)
def post_stop(missions: MissionsDep) -> Accepted:
    missions.stop()
    return Accepted(detail="stopped")
