"""`/api/slam-runs`: re-run SLAM on a recording with other parameters, and compare two SLAM
results of one recording (maps, trajectories, relation metric, against truth where the log has
TRUE_POSE). See docs/recording.md."""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query
from pydantic import BaseModel, ConfigDict, Field

from botlab.jsonable import to_jsonable
from server.api.deps import RuntimeDep
from server.core.errors import SERVICE_RESPONSES
from server.core.security import CONTROL, CONTROL_RESPONSES
from server.eval.compare import compare, read_side
from server.recording.recordings import NAME_PATTERN
from server.recording.slam_runs import parameters

router = APIRouter(prefix="/slam-runs", tags=["slam runs"], responses=SERVICE_RESPONSES)

MAX_POINTS = 2000
"""Trajectory points sent per side for drawing (evenly thinned)."""


class SlamRunCreate(BaseModel):
    model_config = ConfigDict(extra="forbid")

    recording: Annotated[str, Field(pattern=NAME_PATTERN.pattern)] = Field(
        description="a recording's name"
    )
    params: dict[str, str] = Field(
        default_factory=dict,
        max_length=64,
        description='SlamConfig fields as text, e.g. {"hole_width_mm": "300"}',
    )


@router.get("/params")
def get_params() -> list[dict[str, Any]]:
    """Every SLAM parameter a run may set, with the value a run starts from."""
    result: list[dict[str, Any]] = to_jsonable(parameters())
    return result


@router.get("/compare")
def get_compare(
    runtime: RuntimeDep,
    a: Annotated[str, Query(pattern=NAME_PATTERN.pattern, description="a recording")],
    b: Annotated[
        str, Query(pattern=NAME_PATTERN.pattern, description="another one of the same drive")
    ],
) -> dict[str, Any]:
    """Both SLAM results: each recording's last map (`/api/recordings/NAME/map.png`), its
    SLAM_POSE trajectory (thinned), and the metrics: B's relation metric against relations
    from A's trajectory, each against the truth (relations, SE(2)-aligned ATE)."""
    sides = [read_side(runtime.recordings.path_of(name)) for name in (a, b)]
    result = compare(sides[0], sides[1])
    body: dict[str, Any] = to_jsonable(result)
    body["sides"] = [_side(side) for side in sides]
    return body


def _side(side: Any) -> dict[str, Any]:
    rows = side.trajectory
    step = max(1, len(rows) // MAX_POINTS)
    grid = side.grid
    return {
        "name": side.name,
        "trajectory": [[round(v, 4) for v in row] for row in rows[::step].tolist()],
        "map": None
        if grid is None
        else {
            "width": grid.width,
            "height": grid.height,
            "origin_x_m": grid.origin_x_m,
            "origin_y_m": grid.origin_y_m,
            "cell_size_m": grid.cell_size_m,
        },
    }


@router.post("", status_code=202, dependencies=CONTROL, responses=CONTROL_RESPONSES)
def start_run(body: SlamRunCreate, runtime: RuntimeDep) -> dict[str, Any]:
    """Run SLAM on a recording with `params`; when done it is a new recording
    (`STEM.slam-N.lcm`: the recording with this run's SLAM_POSE and SLAM_MAP). 409 while
    another run is on, 422 for an unknown parameter or value."""
    run = runtime.slam_runs.start(body.recording, body.params)
    result: dict[str, Any] = to_jsonable(run)
    return result


@router.get("")
def list_runs(runtime: RuntimeDep) -> list[dict[str, Any]]:
    result: list[dict[str, Any]] = to_jsonable(runtime.slam_runs.runs())
    return result


@router.get("/{run_id}")
def get_run(run_id: int, runtime: RuntimeDep) -> dict[str, Any]:
    result: dict[str, Any] = to_jsonable(runtime.slam_runs.get(run_id))
    return result
