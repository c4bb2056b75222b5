"""`/api/presets`: the seed's presets beside today's defaults, per node (planner, SLAM, guidance),
and switching a supervised node to one (it restarts with `--preset NAME`; docs/workbench.md)."""

from __future__ import annotations

import contextlib
from typing import Annotated, Any, Literal

from fastapi import APIRouter
from pydantic import Field

from botlab.jsonable import to_jsonable
from botlab.nodes import NODE_JOIN
from server.api.deps import MissionsDep, RuntimeDep, SupervisorDep
from server.api.models import Strict
from server.core.errors import ServiceError
from server.core.security import CONTROL, CONTROL_RESPONSES, ERROR_BODY
from server.supervision.presets import node_presets, preset_tables, with_preset
from server.supervision.supervisor import Supervisor

router = APIRouter(
    prefix="/presets",
    tags=["presets"],
    responses={
        404: {"description": "no such node, or the node has no such preset", **ERROR_BODY},
        409: {"description": "not now (a mission runs, a replay is shown)", **ERROR_BODY},
    },
)


class PresetChange(Strict):
    node: Literal["planner", "slam", "guidance"]
    preset: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]{0,31}$", description='"seed", ...')]


def _runs(process: str, node: str) -> bool:
    return node in process.split(NODE_JOIN)


def _presets(supervisor: Supervisor) -> list[dict[str, Any]]:
    tables = preset_tables()
    found = []
    for process, proc in supervisor.nodes.items():
        for name in process.split(NODE_JOIN):
            if name in tables:
                with contextlib.suppress(KeyError):  # a command of its own: no part named so
                    found.append(to_jsonable(node_presets(name, proc.argv, tables[name], process)))
    return found


@router.get("")
def list_presets(supervisor: SupervisorDep) -> list[dict[str, Any]]:
    """Per supervised planner / SLAM / guidance node: its presets (each with the settings it
    changes against "default") and the one in force."""
    return _presets(supervisor)


@router.post("", dependencies=CONTROL, responses=CONTROL_RESPONSES)
async def set_preset(
    body: PresetChange, runtime: RuntimeDep, missions: MissionsDep
) -> list[dict[str, Any]]:
    """Restart the process that runs the node with `--preset NAME` in the node's options (its
    other nodes restart too; a SLAM node starts a new map). 409 while a mission runs or a
    replay is shown; 404 for a node not supervised here or an unknown preset."""
    runtime.gate.check("preset change")
    supervisor = runtime.supervisor
    process = next((p for p in supervisor.nodes if _runs(p, body.node)), None)
    if process is None:
        raise ServiceError(404, f"{body.node} is not supervised by this server")
    table = preset_tables()[body.node]
    if body.preset not in table:
        raise ServiceError(404, f"{body.node} has no preset {body.preset!r} ({', '.join(table)})")
    if missions.runner.active() is not None:
        raise ServiceError(409, "a mission is running: cancel it before changing a preset")
    proc = supervisor.nodes[process]
    try:
        proc.argv = with_preset(proc.argv, body.preset, body.node)
    except KeyError:
        raise ServiceError(404, f"{process}'s command has no part for {body.node}") from None
    if proc.wanted:
        await supervisor.restart(process)
    return _presets(supervisor)
