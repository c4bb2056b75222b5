"""`GET /api/nodes`, `GET /api/nodes/{name}` (with log tail), `GET /api/nodes/{name}/log`
(lines after an index, for a log viewer), `POST /api/nodes/{name}/{action}`."""

from __future__ import annotations

from typing import Annotated, Any, Literal

from fastapi import APIRouter, HTTPException, Query

from server.api.deps import SupervisorDep
from server.api.models import NodeDetail, NodeLog, NodePublic
from server.core.security import CONTROL, CONTROL_RESPONSES, ERROR_BODY, TOKEN_READ
from server.supervision.supervisor import Node, Supervisor

NOT_FOUND: dict[int | str, dict[str, Any]] = {404: {"description": "no such node", **ERROR_BODY}}

router = APIRouter(prefix="/nodes", tags=["nodes"])


def _node(supervisor: Supervisor, name: str) -> Node:
    try:
        return supervisor.get(name)
    except KeyError:
        known = ", ".join(supervisor.nodes) or "none"
        raise HTTPException(404, f"no node {name!r} (known: {known})") from None


def _detail(node: Node, lines: int) -> NodeDetail:
    _, tail = node.log.since(0, lines)
    return NodeDetail(**vars(node.public()), argv=node.argv, log=tail, log_total=node.log.total)


@router.get("", response_model=list[NodePublic])
def list_nodes(supervisor: SupervisorDep) -> list[NodePublic]:
    return [NodePublic(**vars(n)) for n in supervisor.public()]


@router.get("/{name}", response_model=NodeDetail, responses=NOT_FOUND, dependencies=TOKEN_READ)
def get_node(name: str, supervisor: SupervisorDep, lines: int = 200) -> NodeDetail:
    return _detail(_node(supervisor, name), max(0, lines))


@router.get("/{name}/log", response_model=NodeLog, responses=NOT_FOUND, dependencies=TOKEN_READ)
def get_node_log(
    name: str,
    supervisor: SupervisorDep,
    after: Annotated[int, Query(ge=0, description="first line index wanted")] = 0,
    lines: Annotated[int, Query(ge=0, le=100_000, description="at most this many")] = 400,
) -> NodeLog:
    """The kept output lines with index `after` or later (the last `lines` of them)."""
    node = _node(supervisor, name)
    first, kept = node.log.since(after, lines)
    return NodeLog(name=name, state=node.state, first=first, total=node.log.total, lines=kept)


@router.post(
    "/{name}/{action}",
    response_model=NodeDetail,
    dependencies=CONTROL,
    responses={**CONTROL_RESPONSES, **NOT_FOUND},
)
async def node_action(
    name: str, action: Literal["start", "stop", "restart"], supervisor: SupervisorDep
) -> NodeDetail:
    _node(supervisor, name)
    if action == "start":
        node = await supervisor.start(name)
    elif action == "stop":
        node = await supervisor.stop(name)
    else:
        node = await supervisor.restart(name)
    return _detail(node, 50)
