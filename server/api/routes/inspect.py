"""`/api/inspect`: the message inspector. Every channel the ground station hears with its
rate, last size and type; one channel's latest decoded message as a tree with the unit of each
field, and one numeric field over the last messages (for a plot). From the recording while a
replay is shown (what the dashboard shows), else from the live bus."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException, Query
from fastapi import Path as PathParam
from pydantic import BaseModel, Field

from botlab.bus import ChannelStats
from botlab.channels import CHANNELS
from botlab.jsonable import to_jsonable
from server.api.deps import RuntimeDep
from server.api.runtime import Runtime
from server.core.security import ERROR_BODY
from server.station.messages import MessageLog, units_tree

router = APIRouter(prefix="/inspect", tags=["inspect"])

_TYPES = {c.name: c.type_name for c in CHANNELS}


class ChannelSummary(BaseModel):
    channel: str
    type: str = Field(description="the LCM type (botlab.channels)")
    rate_hz: float = Field(description="messages per second lately")
    size_bytes: int = Field(description="size of the last message, bytes")
    received: int = Field(description="messages received")
    dropped: int = Field(description="messages that did not decode or were not handled")


class ChannelMessage(ChannelSummary):
    t_s: float | None = Field(description="wall time the latest message came, s (null: none)")
    message: Any = Field(description="the latest decoded message as JSON (null: none yet)")
    units: Any = Field(description='the same tree with each field\'s unit ("": none)')
    field: str | None = Field(description="the field plotted (its path, e.g. pose.x)")
    series: list[tuple[float, float]] = Field(
        description="(wall time s, value) of `field` in the last messages kept"
    )


def _shown(runtime: Runtime) -> tuple[MessageLog, dict[str, ChannelStats]]:
    stage = runtime.replay.stage()
    if stage is not None:
        return stage.state.messages, stage.bus.stats
    return runtime.state.messages, runtime.bus.stats


def _summary(channel: str, stats: ChannelStats | None) -> ChannelSummary:
    s = stats or ChannelStats()
    return ChannelSummary(
        channel=channel,
        type=_TYPES.get(channel, ""),
        rate_hz=round(s.rate_hz(), 3),
        size_bytes=s.last_size_bytes,
        received=s.received,
        dropped=s.dropped,
    )


@router.get("", response_model=list[ChannelSummary])
def list_channels(runtime: RuntimeDep) -> list[ChannelSummary]:
    """Every channel heard (live, or the replay's), by name."""
    log, stats = _shown(runtime)
    names = sorted(set(log.channels()) | {n for n, s in stats.items() if s.received})
    return [_summary(name, stats.get(name)) for name in names]


@router.get(
    "/{channel}",
    response_model=ChannelMessage,
    responses={404: {"description": "a channel never heard", **ERROR_BODY}},
)
def get_channel(
    channel: Annotated[str, PathParam(max_length=64, pattern=r"^[A-Za-z0-9_]+$")],
    runtime: RuntimeDep,
    field: Annotated[str | None, Query(max_length=128, pattern=r"^[A-Za-z0-9_.]*$")] = None,
) -> ChannelMessage:
    """The latest message of `channel` as a tree with units; with `field`, that number over
    the last messages kept. 404 for a channel never heard."""
    log, stats = _shown(runtime)
    latest = log.latest(channel)
    if latest is None and channel not in stats:
        raise HTTPException(404, f"nothing heard on {channel}")
    tree = None if latest is None else to_jsonable(latest[1])
    return ChannelMessage(
        **_summary(channel, stats.get(channel)).model_dump(),
        t_s=None if latest is None else latest[0],
        message=tree,
        units=units_tree(tree),
        field=field,
        series=log.series(channel, field) if field else [],
    )
