"""`POST /api/stop`: zero velocity, STOP motion, cancel the goal, every mission and a running
workbench procedure."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.deps import MissionsDep, RuntimeDep
from server.api.models import Accepted
from server.core.security import CONTROL_RESPONSES, NOT_FORM

router = APIRouter(prefix="/stop", tags=["drive"])


@router.post("", response_model=Accepted, dependencies=NOT_FORM, responses=CONTROL_RESPONSES)
def post_stop(missions: MissionsDep, runtime: RuntimeDep) -> Accepted:
    """Open without the token (it can only stop the robot), but never to a form."""
    missions.stop()
    if runtime.bench is not None:
        runtime.bench.stop()
    return Accepted(detail="stopped")
