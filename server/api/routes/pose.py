"""`POST /api/pose`: set the pose estimate (odometry reset, SLAM relocalized there on its kept
map); guidance pauses until `POST /api/missions/resume` or a new goal."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.deps import MissionsDep
from server.api.guards import unprocessable
from server.api.models import Accepted
from server.control.commands import CommandError
from server.core.security import CONTROL, CONTROL_RESPONSES
from server.wire.protocol import SetPoseMessage

router = APIRouter(prefix="/pose", tags=["pose"])


@router.post(
    "", response_model=Accepted, status_code=202, dependencies=CONTROL, responses=CONTROL_RESPONSES
)
def post_pose(body: SetPoseMessage, missions: MissionsDep) -> Accepted:
    """The websocket's `set_pose` message over REST. MBOT_ODOMETRY_RESET to (x, y, theta); with
    `relocate_slam`, SLAM_INITIAL_POSE too (the map is kept). The path is cancelled and guidance
    holds (a running mission pauses) until `POST /api/missions/resume` or a new goal: the old path
    is in the old frame. 422 for a pose beyond what SLAM's map can hold
    (`botlab.maptiles.POSE_LIMIT_M` in x and in y)."""
    try:
        missions.set_pose(body.x, body.y, body.theta, relocate_slam=body.relocate_slam)
    except CommandError as exc:
        raise unprocessable(str(exc)) from None
    sent = "MBOT_ODOMETRY_RESET" + (" + SLAM_INITIAL_POSE" if body.relocate_slam else "")
    return Accepted(detail=f"sent {sent}; guidance paused until resumed or a new goal")
