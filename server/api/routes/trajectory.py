"""`GET /api/trajectory`: the kept trajectory of one pose source, JSON or TUM text."""

from __future__ import annotations

import math
from typing import Any, Literal

from fastapi import APIRouter
from fastapi.responses import PlainTextResponse, Response

from server.api.deps import StateDep
from server.api.models import Accepted
from server.core.security import CONTROL, CONTROL_RESPONSES
from server.wire.protocol import PoseSource

router = APIRouter(prefix="/trajectory", tags=["trajectory"])


def tum_lines(points: list[tuple[float, float, float, float]]) -> str:
    """TUM format: `timestamp tx ty tz qx qy qz qw` per line (z = 0, yaw-only quaternion)."""
    lines = ["# timestamp tx ty tz qx qy qz qw"]
    for t, x, y, theta in points:
        qz, qw = math.sin(theta / 2), math.cos(theta / 2)
        lines.append(f"{t:.6f} {x:.6f} {y:.6f} 0.000000 0.000000 0.000000 {qz:.9f} {qw:.9f}")
    return "\n".join(lines) + "\n"


@router.get(
    "",
    response_model=None,
    responses={200: {"content": {"application/json": {}, "text/plain": {}}}},
)
def get_trajectory(
    state: StateDep,
    source: PoseSource | None = None,
    format: Literal["json", "tum"] = "json",
) -> dict[str, Any] | Response:
    """The trajectory of `source` (default: SLAM if it has points, else odometry)."""
    if source is None:
        source = "slam" if state.trajectory("slam") else "odometry"
    points = state.trajectory(source)
    if format == "tum":
        return PlainTextResponse(
            tum_lines(points),
            headers={"Content-Disposition": f'attachment; filename="trajectory_{source}.tum"'},
        )
    return {"source": source, "points": [list(p) for p in points]}


@router.delete("", response_model=Accepted, dependencies=CONTROL, responses=CONTROL_RESPONSES)
def clear_trajectories(state: StateDep) -> Accepted:
    """Clear the SLAM, odometry and truth traces (the dashboard's *Clear traces*): every
    browser's trails start again from here. Nothing is sent to the robot; the poses, the map and
    the truth alignment stay."""
    state.clear_trajectories("slam", "odometry", "truth")
    return Accepted(detail="traces cleared")
