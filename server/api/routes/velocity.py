"""`POST /api/velocity`: teleop body velocity on MBOT_VEL_CMD (the bot's watchdog stops it)."""

from __future__ import annotations

from fastapi import APIRouter, HTTPException

from server.api.deps import RuntimeDep
from server.api.models import Accepted, VelocityCreate

router = APIRouter(prefix="/velocity", tags=["drive"])


@router.post("", response_model=Accepted, status_code=202)
def post_velocity(body: VelocityCreate, runtime: RuntimeDep) -> Accepted:
    s = runtime.settings
    if abs(body.vx) > s.max_vx_m_s or abs(body.wz) > s.max_wz_rad_s:
        raise HTTPException(
            422,
            f"velocity limits: |vx| <= {s.max_vx_m_s} m/s, |wz| <= {s.max_wz_rad_s} rad/s",
        )
    runtime.commands.velocity(body.vx, body.wz)
    return Accepted(detail=f"vx={body.vx} m/s wz={body.wz} rad/s")
