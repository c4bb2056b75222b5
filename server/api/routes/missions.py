"""`/api/missions`: create (waypoints or explore), list, inspect, cancel."""

from __future__ import annotations

import math

from fastapi import APIRouter, HTTPException

from botlab.types import Pose2D
from server.api.deps import RuntimeDep
from server.api.models import MissionCreate, MissionPublic
from server.commands import CommandError
from server.missions import Mission
from server.runtime import Runtime

router = APIRouter(prefix="/missions", tags=["missions"])


def _public(runtime: Runtime, mission: Mission) -> MissionPublic:
    return MissionPublic.model_validate(runtime.missions.describe(mission))


@router.post("", response_model=MissionPublic, status_code=201)
def create_mission(body: MissionCreate, runtime: RuntimeDep) -> MissionPublic:
    """Queue a mission; it starts at once when none is active."""
    waypoints = [Pose2D(w.x, w.y, math.nan if w.theta is None else w.theta) for w in body.waypoints]
    try:
        mission = runtime.commands.create_mission(
            body.kind, waypoints, return_home=body.return_home
        )
    except CommandError as exc:
        raise HTTPException(422, str(exc)) from None
    return _public(runtime, mission)


@router.get("", response_model=list[MissionPublic])
def list_missions(runtime: RuntimeDep) -> list[MissionPublic]:
    return [_public(runtime, m) for m in runtime.missions.all()]


@router.get("/{mission_id}", response_model=MissionPublic)
def get_mission(mission_id: str, runtime: RuntimeDep) -> MissionPublic:
    try:
        return _public(runtime, runtime.missions.get(mission_id))
    except KeyError:
        raise HTTPException(404, f"no mission {mission_id!r}") from None


@router.delete("/{mission_id}", response_model=MissionPublic)
def cancel_mission(mission_id: str, runtime: RuntimeDep) -> MissionPublic:
    try:
        return _public(runtime, runtime.commands.cancel_mission(mission_id))
    except KeyError:
        raise HTTPException(404, f"no mission {mission_id!r}") from None
