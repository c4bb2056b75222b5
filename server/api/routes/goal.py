"""`POST /api/goal` (send the planner a goal), `DELETE /api/goal` (stop following it)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException

from server.api.deps import CommandsDep, StateDep
from server.api.models import GoalCreate, GoalPublic
from server.commands import CommandError, GoalOutsideMapError
from server.frames import pose_dict

router = APIRouter(prefix="/goal", tags=["goal"])


@router.get("", response_model=GoalPublic)
def get_goal(state: StateDep) -> GoalPublic:
    goal = state.current_goal()
    return GoalPublic(goal=None if goal is None else pose_dict(goal))


@router.post("", response_model=GoalPublic, status_code=202)
def post_goal(body: GoalCreate, commands: CommandsDep) -> GoalPublic:
    """Publish a PATH_REQUEST (planner_request_t); 422 when the goal is outside the map."""
    try:
        goal = commands.set_goal(body.x, body.y, body.theta)
    except GoalOutsideMapError as exc:
        raise HTTPException(422, str(exc)) from None
    except CommandError as exc:
        raise HTTPException(422, str(exc)) from None
    return GoalPublic(goal=pose_dict(goal))


@router.delete("", response_model=GoalPublic)
def delete_goal(commands: CommandsDep) -> GoalPublic:
    """Publish an empty CONTROLLER_PATH (guidance stops) and a zero velocity."""
    commands.cancel_goal()
    return GoalPublic(goal=None)
