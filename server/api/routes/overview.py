"""`GET /api/state`: poses, velocity, goal, map, statuses, nodes, alerts, rates, websocket."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from fastapi import APIRouter

from botlab.jsonable import to_jsonable
from botlab.messages import MotionStatus
from botlab.types import Pose2D, Twist2D
from server.api.deps import RuntimeDep
from server.api.runtime import Runtime
from server.feed.broadcast import channel_rates
from server.model.alerts import Alert
from server.wire.protocol import POSE_SOURCES, NodeInfo, PoseSource

router = APIRouter(prefix="/state", tags=["state"])


@dataclass(frozen=True)
class BestPose:
    """The pose the robot is believed at.

    Attributes:
        source: SLAM if it runs, else odometry, else truth.
        x: Map x, m.
        y: Map y, m.
        theta: Heading, rad.
        t: Time stamp, s.
    """

    source: PoseSource
    x: float
    y: float
    theta: float
    t: float


@dataclass(frozen=True)
class MapSummary:
    """The SLAM map's size.

    Attributes:
        width: Columns.
        height: Rows.
        cell_size_m: Side of one cell, m.
        version: Raised on each change.
    """

    width: int
    height: int
    cell_size_m: float
    version: int


@dataclass(frozen=True)
class ScanSummary:
    """The latest scan.

    Attributes:
        t: Its time, s.
        beams: Its number of beams.
    """

    t: float
    beams: int


@dataclass(frozen=True)
class TrajectorySummary:
    """One source's kept trajectory (the points: `GET /api/trajectory`).

    Attributes:
        points: Points kept.
        corrections: Times it was redrawn from corrected poses (SLAM_TRAJECTORY, after a loop
            closure).
    """

    points: int
    corrections: int


@dataclass(frozen=True)
class Overview:
    """What `GET /api/state` answers, beside the status board's fields.

    Attributes:
        pose: The best pose; null before any.
        poses: The latest pose per source.
        trajectories: The kept trajectory per source.
        velocity: The last MBOT_VEL.
        goal: The goal shown.
        path_length: Waypoints of the path followed.
        map: The SLAM map's size; null before any.
        motion: The last MOTION_STATUS.
        scan: The latest scan; null before any.
        nodes: The supervised nodes.
        alerts: The kept alerts.
        rates: Messages per second per channel.
        dropped: Messages dropped per channel.
        dropped_total: Their sum.
        ws: Websocket clients: count, frames dropped, per client.
        lcm_url: The bus.
        viz3d_url: The 3D view, when it runs.
    """

    pose: BestPose | None
    poses: dict[str, Pose2D]
    trajectories: dict[str, TrajectorySummary]
    velocity: Twist2D | None
    goal: Pose2D | None
    path_length: int
    map: MapSummary | None
    motion: MotionStatus | None
    scan: ScanSummary | None
    nodes: list[NodeInfo]
    alerts: list[Alert]
    rates: dict[str, float]
    dropped: dict[str, int]
    dropped_total: int
    ws: dict[str, Any]
    lcm_url: str
    viz3d_url: str | None


def _xyzt(pose: Pose2D) -> tuple[float, float, float, float]:
    return pose.x, pose.y, pose.theta, pose.t


def overview(runtime: Runtime) -> Overview:
    """The state's overview (taken under the state's lock)."""
    state = runtime.state
    rates, dropped = channel_rates(runtime.bus.stats)
    with state.lock:
        best = state.best_pose()
        pose = None if best is None else BestPose(best[0], *_xyzt(best[1]))
        layer, scan = state.map, state.scan
        return Overview(
            pose=None
            if best is None or pose is None
            else BestPose(best[0], pose.x, pose.y, pose.theta, pose.t),
            poses={s: state.poses[s] for s in POSE_SOURCES if s in state.poses},
            trajectories={
                s: TrajectorySummary(len(t.points), t.corrections)
                for s, t in state.trajectories.items()
            },
            velocity=state.velocity,
            goal=state.goal,
            path_length=len(state.path.poses),
            map=None
            if layer is None
            else MapSummary(
                int(layer.cells.shape[1]),
                int(layer.cells.shape[0]),
                layer.cell_size_m,
                layer.version,
            ),
            motion=state.motion,
            scan=None if scan is None else ScanSummary(scan.t, len(scan)),
            nodes=runtime.supervisor.public(),
            alerts=state.alerts(),
            rates=rates,
            dropped=dropped,
            dropped_total=sum(dropped.values()),
            ws={
                "clients": len(runtime.hub.clients),
                "dropped": runtime.hub.ws_dropped_total(),
                "per_client": runtime.hub.client_stats(),
            },
            lcm_url=runtime.settings.lcm_url,
            viz3d_url=getattr(runtime.viz3d, "url", None),
        )


@router.get("")
def get_state(runtime: RuntimeDep) -> dict[str, Any]:
    """Everything the status bar shows, and the status board (mission, exploration, slam,
    odometry, planner, guidance, sim, replay), in one JSON object."""
    body: dict[str, Any] = to_jsonable(overview(runtime))
    status: dict[str, Any] = to_jsonable(runtime.state.status)
    del status["type"]
    return {**body, **status}
