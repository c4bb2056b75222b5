"""`/api/missions`: create (waypoints or explore), list, inspect, cancel, resume after a pause,
resume an interrupted one."""

from __future__ import annotations

import math
from typing import Annotated, Any

from fastapi import APIRouter, Body, HTTPException

from botlab.jsonable import to_jsonable
from botlab.types import Pose2D
from server.api.deps import MissionsDep, SettingsDep
from server.api.guards import unprocessable
from server.api.models import MissionCreate, MissionPublic, Resumed, WaypointsMissionCreate
from server.control.commands import CommandError
from server.control.mission_control import NotResumableError
from server.core.security import CONTROL, CONTROL_RESPONSES, ERROR_BODY
from server.model.missions import Mission
from server.wire.protocol import ResumeMessage

router = APIRouter(prefix="/missions", tags=["missions"])

NOT_FOUND: dict[int | str, dict[str, Any]] = {404: {"description": "no such mission", **ERROR_BODY}}
NOT_RESUMABLE: dict[int | str, dict[str, Any]] = {
    409: {"description": "not an interrupted mission, or resumed already", **ERROR_BODY}
}
TOO_MANY: dict[int | str, dict[str, Any]] = {
    413: {"description": "more waypoints than `max_waypoints`", **ERROR_BODY}
}


def _public(mission: Mission) -> MissionPublic:
    return MissionPublic.model_validate(to_jsonable(mission))


@router.post(
    "",
    response_model=MissionPublic,
    status_code=201,
    dependencies=CONTROL,
    responses={**CONTROL_RESPONSES, **TOO_MANY},
)
def create_mission(
    body: MissionCreate, missions: MissionsDep, settings: SettingsDep
) -> MissionPublic:
    """Queue a mission; it starts at once when none is active. 413 beyond `max_waypoints`,
    422 when `max_pending_missions` wait already."""
    given = body.waypoints if isinstance(body, WaypointsMissionCreate) else []
    if len(given) > settings.max_waypoints:
        raise HTTPException(413, f"{len(given)} waypoints: at most {settings.max_waypoints}")
    pending = sum(1 for m in missions.runner.all() if m.state == "pending")
    if pending >= settings.max_pending_missions:
        raise unprocessable(
            f"{pending} missions wait already (max_pending_missions); cancel some first"
        )
    waypoints = [Pose2D(w.x, w.y, math.nan if w.theta is None else w.theta) for w in given]
    try:
        mission = missions.create(body.kind, waypoints, return_home=body.return_home)
    except CommandError as exc:
        raise unprocessable(str(exc)) from None
    return _public(mission)


@router.post("/resume", response_model=Resumed, dependencies=CONTROL, responses=CONTROL_RESPONSES)
def resume(missions: MissionsDep, body: Annotated[ResumeMessage | None, Body()] = None) -> Resumed:
    """The websocket's `resume` message over REST (its body may be left out): guidance goes on after
    a pause (the pose estimate was set): the current waypoint is planned again from the new pose, an
    exploration started again."""
    was = missions.runner.paused
    mission = missions.resume()
    return Resumed(resumed=bool(was), mission=None if mission is None else _public(mission))


@router.get("", response_model=list[MissionPublic])
def list_missions(missions: MissionsDep) -> list[MissionPublic]:
    """Missions of earlier server runs (from the missions database: finished, or
    `interrupted` by a crash), then this run's, oldest first."""
    earlier = [MissionPublic.model_validate(body) for body in missions.history]
    return earlier + [_public(m) for m in missions.runner.all()]


@router.get("/{mission_id}", response_model=MissionPublic, responses=NOT_FOUND)
def get_mission(mission_id: str, missions: MissionsDep) -> MissionPublic:
    try:
        return _public(missions.runner.get(mission_id))
    except KeyError:
        pass
    for body in missions.history:
        if body["id"] == mission_id:
            return MissionPublic.model_validate(body)
    raise HTTPException(404, f"no mission {mission_id!r}")


@router.delete(
    "/{mission_id}",
    response_model=MissionPublic,
    dependencies=CONTROL,
    responses={**CONTROL_RESPONSES, **NOT_FOUND},
)
def cancel_mission(mission_id: str, missions: MissionsDep) -> MissionPublic:
    """Cancel a pending or active mission; an `interrupted` one (a server stopped while it ran)
    becomes `cancelled`, so it is not taken up. A finished mission is returned as it is."""
    try:
        return MissionPublic.model_validate(missions.cancel(mission_id))
    except KeyError:
        raise HTTPException(404, f"no mission {mission_id!r}") from None


@router.post(
    "/{mission_id}/resume",
    response_model=MissionPublic,
    status_code=201,
    dependencies=CONTROL,
    responses={**CONTROL_RESPONSES, **NOT_FOUND, **NOT_RESUMABLE},
)
def resume_interrupted(
    mission_id: str, missions: MissionsDep, settings: SettingsDep
) -> MissionPublic:
    """Take up an `interrupted` mission (a server stopped while it ran) as a new mission, with
    a new id, queued as `POST /api/missions` queues: what a Nav2 client does when its action
    server died, sending the goal again. A goal is driven to again; a waypoints mission goes on
    from the waypoint it was driving to (those reached are not driven again); an exploration
    starts again on the map SLAM resumed. The new mission's `resumed_from` is the old id, the
    old mission's `resumed_as` the new id (it stays `interrupted`). 409 for any other state or
    a second resume; 422 when a waypoint is outside the map now or `max_pending_missions` wait."""
    pending = sum(1 for m in missions.runner.all() if m.state == "pending")
    if pending >= settings.max_pending_missions:
        raise unprocessable(
            f"{pending} missions wait already (max_pending_missions); cancel some first"
        )
    try:
        return _public(missions.resume_interrupted(mission_id))
    except KeyError:
        raise HTTPException(404, f"no interrupted mission {mission_id!r}") from None
    except NotResumableError as exc:
        raise HTTPException(409, str(exc)) from None
    except CommandError as exc:
        raise unprocessable(str(exc)) from None
