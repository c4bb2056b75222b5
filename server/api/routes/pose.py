"""`POST /api/pose`: set the pose estimate (odometry reset, SLAM relocalized there on its kept
map); guidance pauses until `POST /api/missions/resume` or a new goal. `GET /api/pose/fit`: how
well the latest scan fits the map there, beside the current estimate (asked before a set pose)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from botlab.types import Pose2D
from server.api.deps import MissionsDep, StateDep
from server.api.guards import unprocessable
from server.api.models import Accepted, PoseFitPublic
from server.control.commands import CommandError
from server.core.security import CONTROL, CONTROL_RESPONSES
from server.model.scan_fit import pose_fit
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


Coordinate = Annotated[float, Query(allow_inf_nan=False, ge=-1e6, le=1e6)]


@router.get("/fit", response_model=PoseFitPublic)
def get_pose_fit(x: Coordinate, y: Coordinate, theta: Coordinate, state: StateDep) -> PoseFitPublic:
    """The latest scan's fit on the map at (x m, y m, theta rad), beside its fit at the pose it
    was taken at (SLAM's, else odometry's): `much_worse` when the new pose's is lower by more
    than a quarter of the returns (a heading far off). Nothing is sent."""
    latest = state.latest_scan()
    scan, taken_at = latest if latest is not None else (None, None)
    if taken_at is None:
        best = state.best_pose()
        taken_at = None if best is None else best[1]
    fit = pose_fit(state.occupancy_grid(), scan, taken_at, Pose2D(x, y, theta))
    return PoseFitPublic(
        new_fit=fit.new_fit,
        current_fit=fit.current_fit,
        returns=fit.returns,
        much_worse=fit.much_worse,
    )
