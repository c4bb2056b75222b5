"""`POST /api/goal` (drive to a goal), `DELETE /api/goal` (stop following it)."""

from __future__ import annotations

from fastapi import APIRouter

from botlab.jsonable import to_jsonable
from server.api.deps import MissionsDep, StateDep
from server.api.guards import unprocessable
from server.api.models import GoalPublic
from server.control.commands import CommandError
from server.core.security import CONTROL, CONTROL_RESPONSES
from server.wire.protocol import GoalMessage

router = APIRouter(prefix="/goal", tags=["goal"])


@router.get("", response_model=GoalPublic)
def get_goal(state: StateDep) -> GoalPublic:
    """The last goal on PATH_REQUEST, whoever sent it (null: none)."""
    return GoalPublic(goal=to_jsonable(state.current_goal()))


@router.post(
    "",
    response_model=GoalPublic,
    status_code=202,
    dependencies=CONTROL,
    responses=CONTROL_RESPONSES,
)
def post_goal(body: GoalMessage, missions: MissionsDep, state: StateDep) -> GoalPublic:
    """The websocket's `goal` message over REST. A one-waypoint mission of kind "goal":
    PATH_REQUEST (planner_request_t), sent again while no planner answers; 422 when the goal is
    outside the map."""
    try:
        missions.set_goal(body.x, body.y, body.theta)
    except CommandError as exc:
        raise unprocessable(str(exc)) from None
    return GoalPublic(goal=to_jsonable(state.current_goal()))


@router.delete("", response_model=GoalPublic, dependencies=CONTROL, responses=CONTROL_RESPONSES)
def delete_goal(missions: MissionsDep) -> GoalPublic:
    """Publish an empty CONTROLLER_PATH (guidance stops) and a zero velocity."""
    missions.cancel_goal()
    return GoalPublic(goal=None)
