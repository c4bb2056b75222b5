"""Missions: a waypoint list driven through the planner and guidance, or a frontier exploration.

A pure state machine: events in (planner / guidance / exploration status, poses, the time `now`
in seconds), commands out (`RequestPath`, `CancelPath`, `StartExploration`, `StopExploration`).
The server's adapter (`server.commands.Commands`) turns those into LCM messages.

Waypoint mission: waypoint i is sent as a PATH_REQUEST. The planner answers on PLANNER_STATUS
(PLANNED / GOAL_ADJUSTED give the goal it planned to; NO_PATH / GOAL_OUTSIDE_MAP fail the
mission; NO_MAP waits, as the planner plans on its first map; a request no planner answered
is sent again every `plan_retry_s`, up to `max_sends` times, as a planner that was still
starting missed it).
The waypoint is reached when GUIDANCE_STATUS says REACHED (3) for that goal (the
planned one, or the waypoint itself, within `goal_match_m`); guidance FAILED (6) for it fails the
mission; so does a waypoint timeout. Then waypoint i+1, until the last: succeeded.
Explore mission: EXPLORATION_CMD START, done when EXPLORATION_STATUS reports completion
(after having reported exploring), failed when it reports failure.
One mission is active at a time; newer ones wait (pending) in order.
"""

from __future__ import annotations

import itertools
import math
import threading
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

from botlab.types import Pose2D

MissionKind = Literal["waypoints", "explore"]
MissionState = Literal["pending", "active", "succeeded", "failed", "cancelled"]

# planner_status_t.result, guidance_status_t.state, exploration_status_t constants
PLANNER_PLANNED, PLANNER_NO_PATH, PLANNER_OUTSIDE, PLANNER_ADJUSTED, PLANNER_NO_MAP = 1, 2, 3, 4, 5
PLANNER_FAILURES = {PLANNER_NO_PATH: "no path", PLANNER_OUTSIDE: "goal outside the map"}
# NO_MAP is not a failure: the planner keeps the request and plans on its first map.
GUIDANCE_REACHED, GUIDANCE_FAILED = 3, 6
GUIDANCE_ACTIVE = {1, 2, 4, 5}
EXPLORE_INITIALIZING, EXPLORE_MAPPING, EXPLORE_RETURNING = 0, 1, 2
EXPLORE_COMPLETED, EXPLORE_FAILED = 3, 4
EXPLORE_STATUS_COMPLETE, EXPLORE_STATUS_FAILED = 1, 2


@dataclass(frozen=True)
class RequestPath:
    """Ask the planner for a path to `goal` (map frame)."""

    goal: Pose2D


@dataclass(frozen=True)
class CancelPath:
    """Stop following (an empty path)."""


@dataclass(frozen=True)
class StartExploration:
    return_home: bool


@dataclass(frozen=True)
class StopExploration:
    pass


Command = RequestPath | CancelPath | StartExploration | StopExploration


@dataclass(frozen=True)
class PlannerEvent:
    """What PLANNER_STATUS said: `result` (planner_status_t constants), the goal it planned to."""

    result: int
    goal: Pose2D
    message: str = ""


@dataclass(frozen=True)
class GuidanceEvent:
    """What GUIDANCE_STATUS said: `state` (guidance_status_t constants), the goal it follows."""

    state: int
    goal: Pose2D
    recoveries: int = 0
    message: str = ""


@dataclass(frozen=True)
class ExplorationEvent:
    state: int
    status: int


@dataclass
class WaypointResult:
    """Outcome of one waypoint. Times in s (server clock), distance driven in m."""

    index: int
    x: float
    y: float
    theta: float | None
    reached: bool | None = None
    started_s: float | None = None
    finished_s: float | None = None
    time_s: float | None = None
    distance_m: float = 0.0
    collisions: int | None = None
    recoveries: int = 0
    message: str = ""


@dataclass
class Mission:
    """One mission as `GET /api/missions/{id}` shows it."""

    id: str
    kind: MissionKind
    state: MissionState
    created_s: float
    waypoints: list[WaypointResult]
    return_home: bool = False
    started_s: float | None = None
    finished_s: float | None = None
    current: int | None = None
    message: str = ""
    exploration_state: int | None = None

    @property
    def progress(self) -> float:
        """Fraction done, 0 ... 1."""
        if self.state == "succeeded":
            return 1.0
        if self.kind == "explore":
            return {EXPLORE_MAPPING: 0.5, EXPLORE_RETURNING: 0.9}.get(
                self.exploration_state or -1, 0.0
            )
        if not self.waypoints:
            return 0.0
        return sum(1 for w in self.waypoints if w.reached) / len(self.waypoints)

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        out["progress"] = round(self.progress, 4)
        return out


@dataclass
class _Tracking:
    """Per-waypoint matching state."""

    target: Pose2D
    requested_s: float
    planned: Pose2D | None = None
    awaiting_plan: bool = True
    answered: bool = False
    sends: int = 1
    last_pose: Pose2D | None = None
    collisions_at_start: int | None = None


@dataclass
class MissionRunner:
    """Drives missions; every method returns the commands to send. Thread-safe.

    Args:
        waypoint_timeout_s: A waypoint not reached within this long fails its mission, s.
        goal_match_m: Two goals closer than this are the same goal, m.
        plan_retry_s: A path request with no planner answer is sent again after this long, s.
        max_sends: ... at most this many times in all (a planner that never reports
            PLANNER_STATUS, like the MBot's own, is not asked forever).
        max_kept: Finished missions kept for `get`.
    """

    waypoint_timeout_s: float = 300.0
    goal_match_m: float = 0.1
    plan_retry_s: float = 2.0
    max_sends: int = 5
    max_kept: int = 100
    missions: dict[str, Mission] = field(default_factory=dict)
    _queue: list[str] = field(default_factory=list)
    _active: str | None = None
    _track: _Tracking | None = None
    _seen_exploring: bool = False
    _explore_sent_s: float = 0.0
    _collisions: int | None = None
    _ids: itertools.count[int] = field(default_factory=lambda: itertools.count(1))
    _lock: threading.RLock = field(default_factory=threading.RLock)

    # -- requests ----------------------------------------------------------------------------

    def create(
        self,
        kind: MissionKind,
        waypoints: list[Pose2D],
        now: float,
        *,
        return_home: bool = False,
    ) -> tuple[Mission, list[Command]]:
        """A new mission (pending, or active at once when none is running)."""
        if kind == "waypoints" and not waypoints:
            raise ValueError("a waypoints mission needs at least one waypoint")
        with self._lock:
            mission_id = f"m{next(self._ids)}"
            results = [
                WaypointResult(i, p.x, p.y, None if math.isnan(p.theta) else p.theta)
                for i, p in enumerate(waypoints)
            ]
            mission = Mission(mission_id, kind, "pending", now, results, return_home)
            self.missions[mission_id] = mission
            self._queue.append(mission_id)
            self._forget_old()
            return mission, self._start_next(now)

    def cancel(self, mission_id: str, now: float) -> list[Command]:
        """Cancel a pending or active mission (KeyError if unknown)."""
        with self._lock:
            mission = self.missions[mission_id]
            if mission.state == "pending":
                self._queue.remove(mission_id)
                self._finish(mission, "cancelled", now, "cancelled")
                return []
            if mission.state != "active":
                return []
            out = self._stop_commands(mission)
            self._finish(mission, "cancelled", now, "cancelled")
            return out + self._start_next(now)

    def cancel_all(self, now: float) -> list[Command]:
        """Cancel every pending and the active mission (the STOP button)."""
        with self._lock:
            for mission_id in list(self._queue):
                self.cancel(mission_id, now)
            if self._active is None:
                return []
            return self.cancel(self._active, now)

    def get(self, mission_id: str) -> Mission:
        with self._lock:
            return self.missions[mission_id]

    def all(self) -> list[Mission]:
        """Every kept mission, oldest first."""
        with self._lock:
            return list(self.missions.values())

    def describe(self, mission: Mission | None) -> dict[str, Any] | None:
        """`mission.to_dict()` taken consistently (events may be updating it meanwhile)."""
        if mission is None:
            return None
        with self._lock:
            return mission.to_dict()

    def active(self) -> Mission | None:
        with self._lock:
            return None if self._active is None else self.missions[self._active]

    def latest(self) -> Mission | None:
        """The active mission, else the most recent one."""
        with self._lock:
            if self._active is not None:
                return self.missions[self._active]
            return next(reversed(self.missions.values()), None)

    # -- events ------------------------------------------------------------------------------

    def on_planner(self, event: PlannerEvent, now: float) -> list[Command]:
        with self._lock:
            mission, track = self._current_waypoint()
            if mission is None or track is None:
                return []
            ours = track.awaiting_plan or self._matches(event.goal, track)
            if not ours:
                return []
            track.answered = True
            if event.result in (PLANNER_PLANNED, PLANNER_ADJUSTED):
                track.planned = event.goal
                track.awaiting_plan = False
                return []
            if event.result in PLANNER_FAILURES:
                reason = event.message or PLANNER_FAILURES[event.result]
                return self._fail_waypoint(mission, now, f"planner: {reason}")
            if event.result == PLANNER_NO_MAP and mission.current is not None:
                mission.waypoints[mission.current].message = event.message or "waiting for a map"
            return []

    def on_guidance(self, event: GuidanceEvent, now: float) -> list[Command]:
        with self._lock:
            mission, track = self._current_waypoint()
            if mission is None or track is None or not self._matches(event.goal, track):
                return []
            assert mission.current is not None
            mission.waypoints[mission.current].recoveries = event.recoveries
            if event.state == GUIDANCE_REACHED:
                return self._reach_waypoint(mission, now)
            if event.state == GUIDANCE_FAILED:
                return self._fail_waypoint(mission, now, f"guidance: {event.message or 'failed'}")
            return []

    def on_exploration(self, event: ExplorationEvent, now: float) -> list[Command]:
        with self._lock:
            mission = self.active()
            if mission is None or mission.kind != "explore":
                return []
            mission.exploration_state = event.state
            if event.state in (EXPLORE_INITIALIZING, EXPLORE_MAPPING, EXPLORE_RETURNING):
                self._seen_exploring = True
                return []
            if not self._seen_exploring:
                return []  # a status left over from an earlier exploration
            if event.state == EXPLORE_COMPLETED or event.status == EXPLORE_STATUS_COMPLETE:
                self._finish(mission, "succeeded", now, "exploration complete")
                return self._start_next(now)
            if event.state == EXPLORE_FAILED or event.status == EXPLORE_STATUS_FAILED:
                self._finish(mission, "failed", now, "exploration failed")
                return self._start_next(now)
            return []

    def on_pose(self, pose: Pose2D) -> None:
        """Accumulate the distance driven for the current waypoint (odometry poses)."""
        with self._lock:
            mission, track = self._current_waypoint()
            if mission is None or track is None or mission.current is None:
                return
            if track.last_pose is not None:
                step = math.hypot(pose.x - track.last_pose.x, pose.y - track.last_pose.y)
                mission.waypoints[mission.current].distance_m += step
            track.last_pose = pose

    def on_collisions(self, total: int) -> None:
        """The bot's running collision count (the sim reports it; a real bot may not)."""
        with self._lock:
            self._collisions = total
            mission, track = self._current_waypoint()
            if mission is None or track is None or mission.current is None:
                return
            if track.collisions_at_start is None:
                track.collisions_at_start = total
            mission.waypoints[mission.current].collisions = total - track.collisions_at_start

    def tick(self, now: float) -> list[Command]:
        """Fail a waypoint that took too long; repeat requests nobody answered."""
        with self._lock:
            active = self.active()
            if active is not None and active.kind == "explore":
                if not self._seen_exploring and now - self._explore_sent_s >= self.plan_retry_s:
                    self._explore_sent_s = now
                    return [StartExploration(active.return_home)]
                return []
            mission, track = self._current_waypoint()
            if mission is None or track is None or mission.current is None:
                return []
            started = mission.waypoints[mission.current].started_s
            if started is not None and now - started > self.waypoint_timeout_s:
                return self._fail_waypoint(
                    mission, now, f"waypoint not reached in {self.waypoint_timeout_s:g} s"
                )
            due = now - track.requested_s >= self.plan_retry_s
            if not track.answered and due and track.sends < self.max_sends:
                track.requested_s = now
                track.sends += 1
                return [RequestPath(track.target)]
            return []

    # -- internals ---------------------------------------------------------------------------

    def _current_waypoint(self) -> tuple[Mission | None, _Tracking | None]:
        mission = self.active()
        if mission is None or mission.kind != "waypoints":
            return None, None
        return mission, self._track

    def _matches(self, goal: Pose2D, track: _Tracking) -> bool:
        for target in (track.planned, track.target):
            if target is not None and math.hypot(goal.x - target.x, goal.y - target.y) <= (
                self.goal_match_m
            ):
                return True
        return False

    def _start_next(self, now: float) -> list[Command]:
        if self._active is not None or not self._queue:
            return []
        mission = self.missions[self._queue.pop(0)]
        self._active = mission.id
        mission.state = "active"
        mission.started_s = now
        if mission.kind == "explore":
            self._seen_exploring = False
            self._explore_sent_s = now
            return [StartExploration(mission.return_home)]
        return self._begin_waypoint(mission, 0, now)

    def _begin_waypoint(self, mission: Mission, index: int, now: float) -> list[Command]:
        mission.current = index
        wp = mission.waypoints[index]
        wp.started_s = now
        target = Pose2D(wp.x, wp.y, math.nan if wp.theta is None else wp.theta, now)
        self._track = _Tracking(target, now, collisions_at_start=self._collisions)
        if self._collisions is not None:
            wp.collisions = 0
        return [RequestPath(target)]

    def _reach_waypoint(self, mission: Mission, now: float) -> list[Command]:
        assert mission.current is not None
        wp = mission.waypoints[mission.current]
        wp.reached, wp.finished_s = True, now
        wp.time_s = now - (now if wp.started_s is None else wp.started_s)
        if mission.current + 1 < len(mission.waypoints):
            return self._begin_waypoint(mission, mission.current + 1, now)
        self._finish(mission, "succeeded", now, "all waypoints reached")
        return self._start_next(now)

    def _fail_waypoint(self, mission: Mission, now: float, reason: str) -> list[Command]:
        assert mission.current is not None
        wp = mission.waypoints[mission.current]
        wp.reached, wp.finished_s, wp.message = False, now, reason
        wp.time_s = now - (now if wp.started_s is None else wp.started_s)
        self._finish(mission, "failed", now, f"waypoint {mission.current}: {reason}")
        return [CancelPath(), *self._start_next(now)]

    def _stop_commands(self, mission: Mission) -> list[Command]:
        return [StopExploration()] if mission.kind == "explore" else [CancelPath()]

    def _finish(self, mission: Mission, state: MissionState, now: float, message: str) -> None:
        mission.state, mission.finished_s, mission.message = state, now, message
        if self._active == mission.id:
            self._active = None
            self._track = None

    def _forget_old(self) -> None:
        finished = [m.id for m in self.missions.values() if m.state not in ("pending", "active")]
        for mission_id in finished[: max(0, len(self.missions) - self.max_kept)]:
            del self.missions[mission_id]
