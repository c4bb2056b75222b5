"""`/api/replay`: the dashboard's replay of a recording (open, play, pause, seek, speed, close).

While a recording is open the dashboard shows it instead of the live state, and every command
that would move or configure the robot is refused with 409 (stopping never is). See
docs/recording.md.
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter
from pydantic import BaseModel, ConfigDict, Field

from botlab.jsonable import to_jsonable
from server.api.deps import RuntimeDep
from server.core.errors import SERVICE_RESPONSES
from server.core.security import CONTROL, CONTROL_RESPONSES
from server.recording.recordings import NAME_PATTERN
from server.recording.replay import MAX_SPEED, MIN_SPEED

router = APIRouter(prefix="/replay", tags=["replay"], responses=SERVICE_RESPONSES)

Seconds = Annotated[float, Field(strict=True, ge=0.0, allow_inf_nan=False)]
"""Strict: `true` is not 1.0 s."""
Speed = Annotated[float, Field(strict=True, ge=MIN_SPEED, le=MAX_SPEED, allow_inf_nan=False)]


class ReplayOpen(BaseModel):
    model_config = ConfigDict(extra="forbid")

    name: Annotated[str, Field(pattern=NAME_PATTERN.pattern)] = Field(
        description="a recording's name"
    )
    t_s: Seconds = Field(default=0.0, description="where to open it, s after its start")


class ReplayChange(BaseModel):
    model_config = ConfigDict(extra="forbid")

    playing: bool | None = Field(default=None, description="play (true) or pause (false)")
    t_s: Seconds | None = Field(default=None, description="seek: s after the recording's start")
    speed: Speed | None = Field(default=None, description="log seconds per second")


def _body(frame: object) -> dict[str, Any]:
    body: dict[str, Any] = to_jsonable(frame)
    del body["type"]
    return body


@router.get("")
def get_replay(runtime: RuntimeDep) -> dict[str, Any]:
    """The replay as the `replay` frame has it (`open` false: the live view)."""
    return _body(runtime.replay.frame())


@router.get("/events")
def get_replay_events(runtime: RuntimeDep) -> dict[str, Any]:
    """The open recording's timeline markers: alerts, mission starts and ends, loop closures
    (`events`: `t_s`, `kind`, `label`), with `dropped` past the cap and `undecodable` messages.
    409 when nothing is open."""
    body: dict[str, Any] = to_jsonable(runtime.replay.events())
    return body


@router.post("", status_code=201, dependencies=CONTROL, responses=CONTROL_RESPONSES)
def open_replay(body: ReplayOpen, runtime: RuntimeDep) -> dict[str, Any]:
    """Open a recording, paused at `t_s`; control of the robot is off until it is closed.
    409 while a mission runs or the recording is being written."""
    return _body(runtime.replay.open(body.name, body.t_s))


@router.patch("", dependencies=CONTROL, responses=CONTROL_RESPONSES)
def change_replay(body: ReplayChange, runtime: RuntimeDep) -> dict[str, Any]:
    """Seek, change the speed, play or pause. 409 when nothing is open."""
    return _body(runtime.replay.update(playing=body.playing, t_s=body.t_s, speed=body.speed))


@router.delete("", dependencies=CONTROL, responses=CONTROL_RESPONSES)
def close_replay(runtime: RuntimeDep) -> dict[str, Any]:
    """Back to the live view; control is on again."""
    return _body(runtime.replay.close())
