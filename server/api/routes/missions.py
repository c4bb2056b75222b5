"""`/api/missions`: create (waypoints or explore), list, inspect, cancel, resume after a pause."""

from __future__ import annotations

import math

from fastapi import APIRouter, HTTPException

from botlab.jsonable import to_jsonable
from botlab.types import Pose2D
from server.api.deps import MissionsDep
from server.api.models import MissionCreate, MissionPublic, Resumed
from server.commands import CommandError
from server.missions import Mission

router = APIRouter(prefix="/missions", tags=["missions"])


def _public(mission: Mission) -> MissionPublic:
    return MissionPublic.model_validate(to_jsonable(mission))


@router.post("", response_model=MissionPublic, status_code=201)
def create_mission(body: MissionCreate, missions: MissionsDep) -> MissionPublic:
    """Queue a mission; it starts at once when none is active."""
    waypoints = [Pose2D(w.x, w.y, math.nan if w.theta is None else w.theta) for w in body.waypoints]
    try:
        mission = missions.create(body.kind, waypoints, return_home=body.return_home)
    except CommandError as exc:
        raise HTTPException(422, str(exc)) from None
    return _public(mission)


@router.post("/resume", response_model=Resumed)
def resume(missions: MissionsDep) -> Resumed:
    """Guidance goes on after a pause (the pose estimate was set): the current waypoint is
    planned again from the new pose, an exploration started again."""
    was = missions.runner.paused
    mission = missions.resume()
    return Resumed(resumed=bool(was), mission=None if mission is None else _public(mission))


@router.get("", response_model=list[MissionPublic])
def list_missions(missions: MissionsDep) -> list[MissionPublic]:
    return [_public(m) for m in missions.runner.all()]


@router.get("/{mission_id}", response_model=MissionPublic)
def get_mission(mission_id: str, missions: MissionsDep) -> MissionPublic:
    try:
        return _public(missions.runner.get(mission_id))
    except KeyError:
        raise HTTPException(404, f"no mission {mission_id!r}") from None


@router.delete("/{mission_id}", response_model=MissionPublic)
def cancel_mission(mission_id: str, missions: MissionsDep) -> MissionPublic:
    try:
        return _public(missions.cancel(mission_id))
    except KeyError:
        raise HTTPException(404, f"no mission {mission_id!r}") from None
