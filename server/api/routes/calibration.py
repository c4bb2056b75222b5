"""`GET /api/calibration` (ODOMETRY_STATUS), `POST` (ODOMETRY_CONFIG: wheel factors, track)."""

from __future__ import annotations

from fastapi import APIRouter

from botlab import channels as ch
from botlab.jsonable import to_jsonable
from botlab.messages import OdometryCalibration, OdometryStatus
from server.api.deps import CommandsDep, StateDep
from server.api.models import Accepted, CalibrationCreate, CalibrationPublic
from server.core.security import CONTROL, CONTROL_RESPONSES

router = APIRouter(prefix="/calibration", tags=["calibration"])


@router.get("", response_model=CalibrationPublic)
def get_calibration(state: StateDep) -> CalibrationPublic:
    return CalibrationPublic(
        status=to_jsonable(state.status.latest(ch.ODOMETRY_STATUS, OdometryStatus))
    )


@router.post(
    "", response_model=Accepted, status_code=202, dependencies=CONTROL, responses=CONTROL_RESPONSES
)
def post_calibration(body: CalibrationCreate, commands: CommandsDep) -> Accepted:
    commands.calibrate(OdometryCalibration(**body.model_dump()))
    return Accepted(detail="sent on ODOMETRY_CONFIG")
