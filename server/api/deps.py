"""What routes need, as `Annotated` dependency aliases (the lifespan puts a `Runtime` there)."""

from __future__ import annotations

from typing import Annotated

from fastapi import Depends, Request
from starlette.requests import HTTPConnection

from server.api.runtime import Runtime
from server.control.commands import Commands
from server.control.mission_control import MissionControl
from server.core.config import Settings, get_settings
from server.station.state import GroundState
from server.supervision.supervisor import Supervisor


def get_runtime(conn: HTTPConnection) -> Runtime:
    runtime: Runtime = conn.app.state.runtime
    return runtime


def get_state(request: Request) -> GroundState:
    return get_runtime(request).state


def get_commands(request: Request) -> Commands:
    return get_runtime(request).commands


def get_missions(request: Request) -> MissionControl:
    return get_runtime(request).missions


def get_supervisor(request: Request) -> Supervisor:
    return get_runtime(request).supervisor


RuntimeDep = Annotated[Runtime, Depends(get_runtime)]
StateDep = Annotated[GroundState, Depends(get_state)]
CommandsDep = Annotated[Commands, Depends(get_commands)]
MissionsDep = Annotated[MissionControl, Depends(get_missions)]
SupervisorDep = Annotated[Supervisor, Depends(get_supervisor)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
