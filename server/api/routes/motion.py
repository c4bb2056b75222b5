"""`POST /api/motion`: "forward d" / "turn θ" (MOTION_CMD); `GET` the last MOTION_STATUS."""

from __future__ import annotations

from fastapi import APIRouter

from botlab.jsonable import to_jsonable
from server.api.deps import CommandsDep, StateDep
from server.api.models import MotionCreate, MotionPublic

router = APIRouter(prefix="/motion", tags=["drive"])


@router.post("", response_model=MotionPublic, status_code=202)
def post_motion(body: MotionCreate, commands: CommandsDep, state: StateDep) -> MotionPublic:
    motion_id = commands.motion(
        forward_m=body.forward_m,
        turn_rad=body.turn_rad,
        speed=body.speed,
        tolerance=body.tolerance,
    )
    return MotionPublic(id=motion_id, status=to_jsonable(state.motion))


@router.get("", response_model=MotionPublic)
def get_motion(state: StateDep) -> MotionPublic:
    motion = state.motion
    return MotionPublic(id=0 if motion is None else motion.id, status=to_jsonable(motion))
