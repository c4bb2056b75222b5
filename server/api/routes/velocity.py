"""`POST /api/velocity`: teleop body velocity on MBOT_VEL_CMD (the bot's watchdog stops it)."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.deps import CommandsDep
from server.api.guards import unprocessable
from server.api.models import Accepted
from server.control.commands import CommandError
from server.core.security import CONTROL, CONTROL_RESPONSES
from server.wire.protocol import VelocityMessage

router = APIRouter(prefix="/velocity", tags=["drive"])


@router.post(
    "", response_model=Accepted, status_code=202, dependencies=CONTROL, responses=CONTROL_RESPONSES
)
def post_velocity(body: VelocityMessage, commands: CommandsDep) -> Accepted:
    """The websocket's `velocity` message over REST; 422 beyond the server's teleop limits
    (`max_vx_m_s`, `max_wz_rad_s`)."""
    try:
        commands.velocity(body.vx, body.wz)
    except CommandError as exc:
        raise unprocessable(str(exc)) from None
    return Accepted(detail=f"vx={body.vx} m/s wz={body.wz} rad/s")
