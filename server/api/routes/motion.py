"""`POST /api/motion`: "forward d" / "turn θ" (MOTION_CMD); `GET` the last MOTION_STATUS."""

from __future__ import annotations

from fastapi import APIRouter

from botlab.jsonable import to_jsonable
from server.api.deps import CommandsDep, StateDep
from server.api.models import ForwardCreate, MotionCreate, MotionPublic, TurnCreate
from server.core.security import CONTROL, CONTROL_RESPONSES

router = APIRouter(prefix="/motion", tags=["drive"])


@router.post(
    "",
    response_model=MotionPublic,
    status_code=202,
    dependencies=CONTROL,
    responses=CONTROL_RESPONSES,
)
def post_motion(body: MotionCreate, commands: CommandsDep, state: StateDep) -> MotionPublic:
    forward = body.forward_m if isinstance(body, ForwardCreate) else None
    turn = body.turn_rad if isinstance(body, TurnCreate) else None
    motion_id = commands.motion(
        forward_m=forward, turn_rad=turn, speed=body.speed, tolerance=body.tolerance
    )
    return MotionPublic(id=motion_id, status=to_jsonable(state.motion))


@router.get("", response_model=MotionPublic)
def get_motion(state: StateDep) -> MotionPublic:
    motion = state.motion
    return MotionPublic(id=0 if motion is None else motion.id, status=to_jsonable(motion))
