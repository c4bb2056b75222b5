"""`POST /api/pose`: set the pose estimate (odometry reset, and SLAM restarted from it);
guidance pauses until `POST /api/missions/resume` or a new goal."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.deps import MissionsDep
from server.api.models import Accepted, PoseCreate

router = APIRouter(prefix="/pose", tags=["pose"])


@router.post("", response_model=Accepted, status_code=202)
def post_pose(body: PoseCreate, missions: MissionsDep) -> Accepted:
    """MBOT_ODOMETRY_RESET to (x, y, theta); with `reset_slam`, MBOT_SYSTEM_RESET too. The
    path is cancelled and guidance holds (a running mission pauses) until
    `POST /api/missions/resume` or a new goal: the old path is in the old frame."""
    missions.set_pose(body.x, body.y, body.theta, reset_slam=body.reset_slam)
    sent = "MBOT_ODOMETRY_RESET" + (" + MBOT_SYSTEM_RESET" if body.reset_slam else "")
    return Accepted(detail=f"sent {sent}; guidance paused until resumed or a new goal")
