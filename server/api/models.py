"""Request (…Create) and response (…Public) bodies of the REST API. Metres, radians, seconds.

The bodies of the commands the websocket takes too (a goal, a pose, a velocity, resume, stop,
an alert seen) are not here: they are the protocol's client messages
(`server.wire.protocol.GoalMessage`, ...), one schema for both.
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from server.wire.protocol import Heading, Wire32

Finite = Wire32
"""Every float that goes to LCM: finite and within float32 range (else a 422)."""
Gain = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0.0, le=1e4)]


class Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class GoalPublic(BaseModel):
    goal: dict[str, float | None] | None = Field(description="{x, y, theta, t}; null: none")


class WaypointCreate(Strict):
    x: Finite = Field(description="m")
    y: Finite = Field(description="m")
    theta: Heading | None = Field(default=None, description="rad; omitted: any heading")


class WaypointsMissionCreate(Strict):
    """Drive through `waypoints` in order."""

    kind: Literal["waypoints"] = "waypoints"
    waypoints: list[WaypointCreate] = Field(
        min_length=1,
        max_length=10_000,
        description="at most `max_waypoints` (server setting, default 500): more is a 413",
    )
    return_home: bool = Field(
        default=False,
        description="drive back to where the robot was when the mission was created, at the end",
    )


class ExploreMissionCreate(Strict):
    """Explore (frontiers) until the map is complete."""

    kind: Literal["explore"]
    return_home: bool = Field(default=False, description="come back to the start at the end")


MissionCreate = WaypointsMissionCreate | ExploreMissionCreate
"""A mission: waypoints (`kind` may be left out) or an exploration."""


class WaypointPublic(BaseModel):
    index: int
    x: float
    y: float
    theta: float | None
    reached: bool | None
    started_s: float | None
    finished_s: float | None
    time_s: float | None
    distance_m: float
    collisions: int | None
    recoveries: int
    message: str


class MissionPublic(BaseModel):
    id: str
    kind: Literal["goal", "waypoints", "explore"]
    state: Literal["pending", "active", "succeeded", "failed", "cancelled", "interrupted"]
    progress: float | None = Field(
        description="0 ... 1; null while an exploration runs (see `exploration`)"
    )
    created_s: float
    started_s: float | None
    finished_s: float | None
    current: int | None
    message: str
    return_home: bool
    exploration_state: str | None = Field(description="the explorer's state, e.g. exploring_map")
    exploration: dict[str, Any] | None = Field(
        description="the explorer's figures (EXPLORATION_PROGRESS): known_free_m2, frontiers, "
        "goal_distance_m, ..."
    )
    paused: bool = Field(description="guidance holds for it until resumed")
    waypoints: list[WaypointPublic]
    resumed_from: str | None = Field(
        default=None,
        description="the interrupted mission (of an earlier server run) this one takes up",
    )
    resumed_as: str | None = Field(
        default=None,
        description="the mission that took this interrupted one up "
        "(`POST /api/missions/{id}/resume`)",
    )


Speed = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0, le=5)]
Tolerance = Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0, le=1)]


class Resumed(BaseModel):
    resumed: bool = Field(description="guidance was paused and goes on")
    mission: MissionPublic | None = Field(description="the mission that goes on, if any")


class AlertsAcked(BaseModel):
    acknowledged: int = Field(description="alerts that were not acknowledged before")


class ForwardCreate(Strict):
    """Drive `forward_m` (signed)."""

    forward_m: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=-20, le=20)]
    speed: Speed = Field(default=0.0, description="m/s; 0 = the bot's default")
    tolerance: Tolerance = Field(default=0.0, description="m; 0 = the bot's default (0.05 m)")


class TurnCreate(Strict):
    """Turn `turn_rad` (signed, CCW positive)."""

    turn_rad: Annotated[
        float, Field(strict=True, allow_inf_nan=False, ge=-4 * math.pi, le=4 * math.pi)
    ]
    speed: Speed = Field(default=0.0, description="rad/s; 0 = the bot's default")
    tolerance: Tolerance = Field(default=0.0, description="rad; 0 = the bot's default (1 deg)")


MotionCreate = ForwardCreate | TurnCreate
"""Drive a distance or turn an angle: exactly one of `forward_m` and `turn_rad`."""


class MotionPublic(BaseModel):
    id: int
    status: dict[str, Any] | None = Field(description="the last MOTION_STATUS")


class WheelGainsModel(Strict):
    kp: Gain = Field(description="duty per (m/s)")
    ki: Gain = Field(description="duty per m")
    kd: Gain = Field(description="duty per (m/s^2)")
    trim: Gain = Field(description="feed-forward duty per (m/s) of setpoint")
    integral_limit: Gain = Field(description="duty")


class PidCreate(Strict):
    left: WheelGainsModel
    right: WheelGainsModel


class PidPublic(BaseModel):
    """Gains per wheel: `GET` shows what the bot last reported on PID_GAINS (null: nothing
    yet, e.g. a bot without BotLab's on-board control); `POST` echoes what was sent."""

    left: WheelGainsModel | None
    right: WheelGainsModel | None
    reported: bool = Field(description="true: reported by the bot; false: only sent")
    t: float | None = Field(default=None, description="s, bot clock of the report")


class CalibrationCreate(Strict):
    """Odometry calibration (0 keeps the bot's current value)."""

    c_left: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0, le=2)] = 0.0
    c_right: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0, le=2)] = 0.0
    track_m: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0, le=2)] = 0.0
    gyrodometry_enabled: bool = True
    gyro_threshold_rad: Annotated[float, Field(strict=True, allow_inf_nan=False, ge=0, le=1)] = 0.0


class CalibrationPublic(BaseModel):
    status: dict[str, Any] | None = Field(description="the last ODOMETRY_STATUS; null: none yet")


class MapPublic(BaseModel):
    """Metadata of the current SLAM map."""

    width: int
    height: int
    cell_size_m: float
    origin_x_m: float
    origin_y_m: float
    t: float
    version: int
    known_fraction: float = Field(description="share of cells that are not unknown")


class NodePublic(BaseModel):
    name: str
    state: Literal["stopped", "starting", "running", "crashed", "restarting"]
    pid: int | None
    restarts: int
    uptime_s: float
    last_exit_code: int | None


class NodeDetail(NodePublic):
    argv: list[str]
    log: list[str] = Field(description="last lines of stdout/stderr")
    log_total: int = Field(description="lines the node has written since the server started")


class NodeLog(BaseModel):
    """Output lines of a node from index `first` on (line indexes count from the server's
    start; ask again with `after=total` for the lines that follow)."""

    name: str
    state: Literal["stopped", "starting", "running", "crashed", "restarting"]
    first: int = Field(description="index of the first line in `lines`")
    total: int = Field(description="lines written so far")
    lines: list[str]


class Accepted(BaseModel):
    ok: bool = True
    detail: str = ""


class PoseFitPublic(BaseModel):
    """How well the latest scan fits the map at a proposed pose, beside the current estimate
    (`server.model.scan_fit`): the check the dashboard makes before it sets a pose."""

    new_fit: float | None = Field(
        description="share of the scan's returns on the known map that end on a wall at the "
        "proposed pose, 0..1 (null: no map, no scan or too few returns on the map)"
    )
    current_fit: float | None = Field(description="the same at the current estimate")
    returns: int = Field(description="returns judged at the proposed pose")
    much_worse: bool = Field(description="the proposed pose fits much worse: ask before taking it")
