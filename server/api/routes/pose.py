"""`POST /api/pose`: set the pose estimate (odometry reset, and SLAM restarted from it)."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.deps import CommandsDep
from server.api.models import Accepted, PoseCreate
from server.security import CONTROL, CONTROL_RESPONSES

router = APIRouter(prefix="/pose", tags=["pose"])


@router.post(
    "", response_model=Accepted, status_code=202, dependencies=CONTROL, responses=CONTROL_RESPONSES
)
def post_pose(body: PoseCreate, commands: CommandsDep) -> Accepted:
    """MBOT_ODOMETRY_RESET to (x, y, theta); with `reset_slam`, MBOT_SYSTEM_RESET too."""
    commands.set_pose(body.x, body.y, body.theta, reset_slam=body.reset_slam)
    sent = "MBOT_ODOMETRY_RESET" + (" + MBOT_SYSTEM_RESET" if body.reset_slam else "")
    return Accepted(detail=f"sent {sent}")
