"""`/api/recordings`: record the bus on the ground station, list, download (LCM or MCAP), delete.

Recordings are standard LCM event logs (`lcm-logger`'s format) in the recordings folder
(`Settings.recordings_folder()`), each with its index sidecar. See docs/recording.md.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Annotated, Literal

from fastapi import APIRouter, HTTPException, Query, Response
from fastapi import Path as PathParam
from fastapi.responses import FileResponse
from pydantic import BaseModel, ConfigDict, Field
from starlette.background import BackgroundTask

from botlab.recording.index import RecordingInfo
from botlab.recording.recorder import RecorderStatus
from botlab.recording.timeline import Timeline
from server.api.deps import RuntimeDep
from server.core.errors import SERVICE_RESPONSES
from server.core.security import CONTROL, CONTROL_RESPONSES, TOKEN_READ
from server.recording.recordings import NAME_PATTERN, FolderUsage

router = APIRouter(prefix="/recordings", tags=["recordings"], responses=SERVICE_RESPONSES)
RecordingName = Annotated[
    str, PathParam(pattern=NAME_PATTERN.pattern, description="a recording's file name")
]


class ChannelPublic(BaseModel):
    messages: int = Field(description="events on the channel")
    bytes: int = Field(description="message bytes (headers not counted)")
    first_s: float = Field(description="receive time of the first event, s since the epoch")
    last_s: float = Field(description="receive time of the last event, s since the epoch")


class RecordingPublic(BaseModel):
    """One recording of the folder."""

    name: str = Field(description="file name (use it in the other routes)")
    size_bytes: int
    start_s: float = Field(description="receive time of the first message, s since the epoch")
    duration_s: float = Field(description="first to last message, s")
    messages: int = Field(description="messages in all")
    channels: dict[str, ChannelPublic] = Field(description="per channel")
    complete: bool = Field(description="closed by the recorder (else indexed by a scan)")
    stop_reason: str = Field(description='"stopped", "size cap", ... ("" if unknown)')
    dropped: int = Field(description="messages the recorder could not write")


class RecorderPublic(BaseModel):
    """The recorder: the recording being written, or the last one."""

    name: str
    recording: bool
    started_at_s: float = Field(description="wall time recording started, s since the epoch")
    duration_s: float
    size_bytes: int
    messages: dict[str, int] = Field(description="messages written per channel")
    dropped: int
    stop_reason: str | None = Field(description="null while recording")
    max_bytes: int | None = Field(description="its size cap: what the folder's cap left")


class UsagePublic(BaseModel):
    folder: str = Field(description="the recordings folder")
    folder_bytes: int = Field(description="bytes of every file in it")
    cap_bytes: int = Field(description="its cap (recordings_max_bytes)")
    disk_free_bytes: int
    disk_total_bytes: int


class RecordingsPublic(BaseModel):
    recordings: list[RecordingPublic] = Field(description="finished recordings, oldest first")
    recorder: RecorderPublic | None = Field(description="null: nothing recorded since start-up")
    usage: UsagePublic


class RecordingAction(BaseModel):
    model_config = ConfigDict(extra="forbid")

    action: Literal["start", "stop"]
    name: Annotated[str, Field(pattern=NAME_PATTERN.pattern)] | None = Field(
        default=None, description="file name for `start` (default rec-YYYYMMDD-HHMMSS.lcm)"
    )


def _public(info: RecordingInfo) -> RecordingPublic:
    return RecordingPublic(
        name=info.name,
        size_bytes=info.size_bytes,
        start_s=info.start_s,
        duration_s=round(info.duration_s, 6),
        messages=info.messages,
        channels={
            name: ChannelPublic(
                messages=c.messages, bytes=c.bytes, first_s=c.first_us / 1e6, last_s=c.last_us / 1e6
            )
            for name, c in info.channels.items()
        },
        complete=info.complete,
        stop_reason=info.stop_reason,
        dropped=info.dropped,
    )


def _recorder(status: RecorderStatus | None) -> RecorderPublic | None:
    if status is None:
        return None
    return RecorderPublic(
        name=Path(status.path).name,
        recording=status.recording,
        started_at_s=status.started_at_s,
        duration_s=round(status.duration_s, 3),
        size_bytes=status.size_bytes,
        messages=status.messages,
        dropped=status.dropped,
        stop_reason=status.stop_reason,
        max_bytes=status.max_bytes,
    )


def _usage(folder: Path, usage: FolderUsage) -> UsagePublic:
    return UsagePublic(folder=str(folder), **vars(usage))


@router.get("", response_model=RecordingsPublic)
def list_recordings(runtime: RuntimeDep) -> RecordingsPublic:
    """Every recording of the folder, the recorder's state and the folder's disk use."""
    service = runtime.recordings
    return RecordingsPublic(
        recordings=[_public(info) for info in service.recordings()],
        recorder=_recorder(service.status()),
        usage=_usage(service.folder, service.usage()),
    )


@router.post(
    "",
    response_model=RecorderPublic,
    dependencies=CONTROL,
    responses=CONTROL_RESPONSES,
)
def post_recording(body: RecordingAction, runtime: RuntimeDep) -> RecorderPublic:
    """Start or stop recording every channel of the bot's bus. 409: already recording / not
    recording / the name is taken; 507: the folder's cap is reached."""
    if body.action == "start":
        status = runtime.recordings.start(body.name)
    else:
        status = runtime.recordings.stop()
    public = _recorder(status)
    assert public is not None
    return public


@router.get("/{name}", response_model=RecordingPublic)
def get_recording(name: RecordingName, runtime: RuntimeDep) -> RecordingPublic:
    path = runtime.recordings.path_of(name)
    for info in runtime.recordings.recordings():
        if info.name == path.name:
            return _public(info)
    raise HTTPException(409, f"{name} is being recorded")


@router.get(
    "/{name}/map.png", response_class=Response, responses={200: {"content": {"image/png": {}}}}
)
def recording_map_png(name: RecordingName, runtime: RuntimeDep) -> Response:
    """The recording's last SLAM_MAP as a grey image (north up), as `/api/map.png`."""
    from server.api.routes.maps import png_response

    path = runtime.recordings.path_of(name)
    with Timeline(path) as timeline:
        grid = timeline.state_at(timeline.duration_s).grid
    if grid is None:
        raise HTTPException(404, f"{name} holds no SLAM_MAP")
    return png_response(grid)


@router.get("/{name}/download", response_class=FileResponse, dependencies=TOKEN_READ)
def download_recording(name: RecordingName, runtime: RuntimeDep) -> FileResponse:
    """The LCM event log (lcm-logplayer, lcm-spy, `botlab replay` read it)."""
    path = runtime.recordings.path_of(name)
    return FileResponse(path, media_type="application/octet-stream", filename=path.name)


@router.get("/{name}/mcap", response_class=FileResponse, dependencies=TOKEN_READ)
def download_mcap(
    name: RecordingName,
    runtime: RuntimeDep,
    laser_offset_x_m: Annotated[float, Query(ge=-1.0, le=1.0, allow_inf_nan=False)] = 0.0,
) -> FileResponse:
    """The recording as MCAP for Foxglove (LaserScan, Grid, poses, /tf, status JSON, raw LCM;
    docs/recording.md), written on request."""
    from botlab.recording.mcap_export import export_mcap

    path = runtime.recordings.path_of(name)
    handle, temporary = tempfile.mkstemp(prefix="botlab-", suffix=".mcap")
    os.close(handle)
    try:
        export_mcap(path, temporary, laser_offset_x_m=laser_offset_x_m, overwrite=True)
    except (OSError, ValueError) as exc:
        Path(temporary).unlink(missing_ok=True)
        raise HTTPException(500, f"MCAP export of {name} failed: {exc}") from None
    return FileResponse(
        temporary,
        media_type="application/octet-stream",
        filename=Path(name).stem + ".mcap",
        background=BackgroundTask(Path(temporary).unlink, missing_ok=True),
    )


@router.delete(
    "/{name}",
    status_code=204,
    response_class=Response,
    dependencies=CONTROL,
    responses=CONTROL_RESPONSES,
)
def delete_recording(name: RecordingName, runtime: RuntimeDep) -> Response:
    """Delete the log and its index. 409 while it is recorded or replayed."""
    if runtime.replay.name == name:
        raise HTTPException(409, f"{name} is open for replay: close the replay first")
    runtime.recordings.delete(name)
    return Response(status_code=204)
