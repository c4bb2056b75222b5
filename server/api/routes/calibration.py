"""`GET /api/calibration` (ODOMETRY_STATUS), `POST` (ODOMETRY_CONFIG: wheel factors, track)."""

from __future__ import annotations

from fastapi import APIRouter

from server.api.deps import CommandsDep, StateDep
from server.api.models import Accepted, CalibrationCreate, CalibrationPublic
from server.commands import OdometryConfig

router = APIRouter(prefix="/calibration", tags=["calibration"])


@router.get("", response_model=CalibrationPublic)
def get_calibration(state: StateDep) -> CalibrationPublic:
    return CalibrationPublic(status=state.odometry_status)


@router.post("", response_model=Accepted, status_code=202)
def post_calibration(body: CalibrationCreate, commands: CommandsDep) -> Accepted:
    commands.calibrate(OdometryConfig(**body.model_dump()))
    return Accepted(detail="sent on ODOMETRY_CONFIG")
