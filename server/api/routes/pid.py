"""`GET /api/pid` (gains as the bot reports them), `POST /api/pid` (PID_GAINS_SET)."""

from __future__ import annotations

from fastapi import APIRouter

from botlab.jsonable import to_jsonable
from botlab.messages import PidGains, WheelGains
from server.api.deps import CommandsDep, StateDep
from server.api.models import PidCreate, PidPublic, WheelGainsModel
from server.core.security import CONTROL, CONTROL_RESPONSES

router = APIRouter(prefix="/pid", tags=["pid"])


@router.get("", response_model=PidPublic)
def get_pid(state: StateDep) -> PidPublic:
    gains = state.pid
    if gains is None:
        return PidPublic(left=None, right=None, reported=False)
    return PidPublic(
        left=WheelGainsModel(**to_jsonable(gains.left)),
        right=WheelGainsModel(**to_jsonable(gains.right)),
        reported=True,
        t=gains.t,
    )


@router.post(
    "", response_model=PidPublic, status_code=202, dependencies=CONTROL, responses=CONTROL_RESPONSES
)
def post_pid(body: PidCreate, commands: CommandsDep) -> PidPublic:
    """Send new gains on PID_GAINS_SET; the bot answers on PID_GAINS (then `GET` shows them)."""
    commands.set_pid(
        PidGains(WheelGains(**body.left.model_dump()), WheelGains(**body.right.model_dump()))
    )
    return PidPublic(left=body.left, right=body.right, reported=False)
