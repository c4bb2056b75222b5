"""Missions: a manual goal, a waypoint list driven through the planner and guidance, or a
frontier exploration.

A pure state machine: events in (the codec's `PlannerStatus` / `GuidanceStatus` /
`ExplorationStatus`, poses, the time `now` in seconds), commands out (`RequestPath`,
`CancelPath`, `StartExploration`, `StopExploration`). The server's adapter
(`server.control.mission_control.MissionControl`) feeds it and has
`server.control.commands.Commands` publish.

Goal and waypoint missions (a manual goal is a one-waypoint mission of kind "goal"): waypoint
i is sent as a PATH_REQUEST. The planner answers on PLANNER_STATUS (PLANNED / GOAL_ADJUSTED
give the goal it planned to; NO_PATH / GOAL_OUTSIDE_MAP fail the mission; NO_MAP waits, as the
planner plans on its first map; IDLE answers no request); a request no planner answered is
sent again every `plan_retry_s`, up to `max_sends` times, as a planner that was still starting
missed it. The waypoint is reached when GUIDANCE_STATUS says REACHED for that goal (the
planned one, or the waypoint itself, within `goal_match_m`); guidance FAILED for it fails the
mission; so does a waypoint timeout. Then waypoint i+1, until the last: succeeded.
Explore mission: EXPLORATION_CMD START, done when EXPLORATION_STATUS reports completion
(after having reported exploring), failed when it reports failure; its figures (known area,
frontiers left) come on EXPLORATION_PROGRESS. A mission that ends (reached, failed, cancelled,
complete) cancels the path, so no stale goal or path stays behind.
One mission is active at a time; newer ones wait (pending) in order. A new goal replaces every
pending and active mission (`go_to`). Missions are numbered m1, m2, ... and manual goals g1, g2,
... apart, so a goal clicked between two missions does not take a mission's number.
`pause` holds guidance (the pose estimate was set: the old path is in the old frame): the path
is cancelled, an exploration stopped, statuses are ignored and nothing is re-sent until
`resume` (the current waypoint is planned again from the new pose, the exploration started
again), a new goal, or the end of the mission.
"""

from __future__ import annotations

import copy
import itertools
import math
import threading
from collections import deque
from dataclasses import dataclass, field
from typing import Literal

from botlab.codes import ExplorationResult, ExplorationState, GuidanceState, PlanCode
from botlab.messages import ExplorationProgress, ExplorationStatus, GuidanceStatus, PlannerStatus
from botlab.types import Pose2D

MissionKind = Literal["goal", "waypoints", "explore"]
MissionState = Literal["pending", "active", "succeeded", "failed", "cancelled", "interrupted"]
"""`interrupted`: a server stopped (crashed) while it was pending or active (see
`server.control.mission_store`); never set by the runner itself."""

PLANNED_CODES = frozenset({PlanCode.PLANNED, PlanCode.GOAL_ADJUSTED})
PLANNER_FAILURES = {PlanCode.NO_PATH: "no path", PlanCode.GOAL_OUTSIDE_MAP: "goal outside the map"}
# NO_MAP is not a failure: the planner keeps the request and plans on its first map.
EXPLORING = frozenset(
    {ExplorationState.INITIALIZING, ExplorationState.EXPLORING_MAP, ExplorationState.RETURNING_HOME}
)


@dataclass(frozen=True)
class RequestPath:
    """Ask the planner for a path to `goal` (map frame; a NaN heading: face the goal)."""

    goal: Pose2D


@dataclass(frozen=True)
class CancelPath:
    """Stop following (an empty path)."""


@dataclass(frozen=True)
class StartExploration:
    """EXPLORATION_CMD START."""

    return_home: bool


@dataclass(frozen=True)
class StopExploration:
    """EXPLORATION_CMD STOP."""


Command = RequestPath | CancelPath | StartExploration | StopExploration


@dataclass
class WaypointResult:
    """Outcome of one waypoint.

    Attributes:
        index: Its place in the mission, from 0.
        x: Map x, m.
        y: Map y, m.
        theta: Heading asked for, rad; null: any.
        reached: True when reached, false when failed, null while open.
        started_s: When it became current, s (server clock).
        finished_s: When it was reached or failed, s.
        time_s: From started to finished, s.
        distance_m: Distance driven meanwhile (odometry), m.
        collisions: Wall contacts meanwhile (when the bot reports them).
        recoveries: Guidance recoveries meanwhile.
        message: Why it failed, or what it waits for.
    """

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
    """One mission as `GET /api/missions/{id}` and the `status` frame show it.

    Attributes:
        id: "m1", "m2", ... for waypoint and explore missions; "g1", "g2", ... for manual goals
            (numbered apart: the missions' numbers have no gaps where goals were clicked).
        kind: A manual goal, a waypoint list or an exploration.
        state: Where it is.
        created_s: When it was created, s (server clock).
        waypoints: Per waypoint, its outcome (none for an exploration).
        return_home: Drive back to the start at the end.
        started_s: When it became active, s.
        finished_s: When it ended, s.
        current: The waypoint being driven to.
        message: How it ended, or what it does.
        exploration_state: The explorer's last state (explore missions).
        exploration: The explorer's last figures (explore missions): known area, frontiers
            left, distance to the current goal.
        paused: Guidance holds for this mission until it is resumed (`MissionRunner.pause`).
        progress: Share done, 0 ... 1; null while an exploration runs (the area still to see
            is not known: its figures are in `exploration`).
        resumed_from: The interrupted mission (of an earlier server run) this one takes up.
        resumed_as: The mission that took this interrupted one up (set by the server on the
            stored mission; null in the runner).
    """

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
    exploration_state: ExplorationState | None = None
    exploration: ExplorationProgress | None = None
    paused: bool = False
    progress: float | None = 0.0
    resumed_from: str | None = None
    resumed_as: str | None = None

    def update_progress(self) -> None:
        """Recompute `progress` from the state and the waypoints."""
        if self.state == "succeeded":
            self.progress = 1.0
        elif self.kind == "explore":
            self.progress = None
        elif self.waypoints:
            self.progress = sum(1 for w in self.waypoints if w.reached) / len(self.waypoints)


@dataclass
class _Tracking:
    """Per-waypoint matching state."""

    target: Pose2D
    requested_s: float
    requested_wall_s: float | None = None
    """Wall time of the last send as `tick` saw it (None: not yet), s."""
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
    _explore_sent_wall_s: float | None = None
    _collisions: int | None = None
    _paused: str = ""
    _paused_since_s: float = 0.0
    _ended: deque[Mission] = field(default_factory=lambda: deque(maxlen=100))
    _ids: itertools.count[int] = field(default_factory=lambda: itertools.count(1))
    _goal_ids: itertools.count[int] = field(default_factory=lambda: itertools.count(1))
    _lock: threading.RLock = field(default_factory=threading.RLock)

    # -- requests ----------------------------------------------------------------------------

    def create(
        self,
        kind: MissionKind,
        waypoints: list[Pose2D],
        now: float,
        *,
        return_home: bool = False,
        resumed_from: str | None = None,
    ) -> tuple[Mission, list[Command]]:
        """A new mission (pending, or active at once when none is running); a snapshot.
        `resumed_from`: the interrupted mission it takes up (kept on it, for the record)."""
        if kind == "waypoints" and not waypoints:
            raise ValueError("a waypoints mission needs at least one waypoint")
        if kind == "goal" and len(waypoints) != 1:
            raise ValueError("a goal mission has exactly one waypoint")
        with self._lock:
            active = self.active()
            if kind != "goal" and active is not None and active.kind == "goal":
                self._finish(active, "cancelled", now, "replaced by a mission")
            mission_id = f"g{next(self._goal_ids)}" if kind == "goal" else f"m{next(self._ids)}"
            results = [
                WaypointResult(i, p.x, p.y, None if math.isnan(p.theta) else p.theta)
                for i, p in enumerate(waypoints)
            ]
            mission = Mission(mission_id, kind, "pending", now, results, return_home)
            mission.resumed_from = resumed_from
            self.missions[mission_id] = mission
            self._queue.append(mission_id)
            self._forget_old()
            out = self._start_next(now)
            return _snapshot(mission), out

    def go_to(
        self, goal: Pose2D, now: float, *, resumed_from: str | None = None
    ) -> tuple[Mission, list[Command]]:
        """A manual goal: every pending and active mission is cancelled, then the goal driven.

        A goal or waypoint mission it replaces sends no CancelPath (the new request supersedes
        its path, so the robot does not stop in between); an exploration is stopped.
        """
        with self._lock:
            for mission_id in list(self._queue):
                self.cancel(mission_id, now)
            out: list[Command] = []
            active = self.active()
            if active is not None:
                out = [StopExploration()] if active.kind == "explore" else []
                self._finish(active, "cancelled", now, "replaced by a new goal")
            self._paused = ""
            mission, start = self.create("goal", [goal], now, resumed_from=resumed_from)
            return mission, out + start

    @property
    def paused(self) -> str:
        """Why guidance holds ("" when it does not)."""
        with self._lock:
            return self._paused

    def pause(self, reason: str, now: float) -> list[Command]:
        """Hold guidance: the path cancelled (an exploration stopped) until `resume`."""
        with self._lock:
            active = self.active()
            if not self._paused:
                self._paused_since_s = now
            self._paused = reason
            if active is None:
                return [CancelPath()]
            active.paused = True
            if active.kind == "explore":
                self._seen_exploring = False
                return [StopExploration(), CancelPath()]
            return [CancelPath()]

    def resume(self, now: float) -> list[Command]:
        """Go on after `pause`: plan the current waypoint again, or explore again."""
        with self._lock:
            if not self._paused:
                return []
            self._paused = ""
            active = self.active()
            if active is None:
                return []
            active.paused = False
            if active.kind == "explore":
                self._seen_exploring = False
                self._explore_sent_s, self._explore_sent_wall_s = now, None
                return [StartExploration(active.return_home)]
            assert active.current is not None and self._track is not None
            wp = active.waypoints[active.current]
            if wp.started_s is not None:
                wp.started_s += now - self._paused_since_s  # the pause does not count
            track = self._track
            self._track = _Tracking(
                track.target,
                now,
                last_pose=track.last_pose,
                collisions_at_start=track.collisions_at_start,
            )
            return [RequestPath(track.target)]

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
            self._paused = ""
            if self._active is None:
                return []
            return self.cancel(self._active, now)

    def abort(self, mission_id: str, now: float, reason: str) -> list[Command]:
        """Fail the active mission `mission_id` for `reason` (e.g. SLAM lost its map); no-op
        for any other."""
        with self._lock:
            mission = self.missions.get(mission_id)
            if mission is None or mission.state != "active":
                return []
            out = self._stop_commands(mission)
            self._finish(mission, "failed", now, reason)
            return out + self._start_next(now)

    def continue_ids(self, after: int, goals_after: int = 0) -> None:
        """Number new missions from m`after` + 1 and new goals from g`goals_after` + 1 (ids stay
        unique across server runs)."""
        with self._lock:
            self._ids = itertools.count(after + 1)
            self._goal_ids = itertools.count(goals_after + 1)

    def get(self, mission_id: str) -> Mission:
        """A snapshot of one mission (KeyError if unknown)."""
        with self._lock:
            return _snapshot(self.missions[mission_id])

    def all(self) -> list[Mission]:
        """Snapshots of every kept mission, oldest first."""
        with self._lock:
            return [_snapshot(m) for m in self.missions.values()]

    def active(self) -> Mission | None:
        """The active mission itself (not a copy: for the runner and its tests)."""
        with self._lock:
            return None if self._active is None else self.missions[self._active]

    def latest(self, *, goals: bool = True) -> Mission | None:
        """A snapshot of the active mission, else of the most recent one.

        Args:
            goals: Count manual goals (kind "goal") as missions.
        """
        with self._lock:
            active = self.active()
            if active is not None and (goals or active.kind != "goal"):
                return _snapshot(active)
            kept = (m for m in reversed(self.missions.values()) if goals or m.kind != "goal")
            latest = next(kept, None)
            return None if latest is None else _snapshot(latest)

    def take_ended(self) -> list[Mission]:
        """Snapshots of the missions that ended since the last call, in order."""
        with self._lock:
            ended = list(self._ended)
            self._ended.clear()
            return ended

    # -- events ------------------------------------------------------------------------------

    def on_planner(self, status: PlannerStatus, now: float) -> list[Command]:
        """PLANNER_STATUS: the answer to the current waypoint's request, or to someone else's."""
        with self._lock:
            mission, track = self._current_waypoint()
            if mission is None or track is None or status.result == PlanCode.IDLE:
                return []
            if self._paused:
                return []
            if not (track.awaiting_plan or self._matches(status.goal, track)):
                return []
            track.answered = True
            if status.result in PLANNED_CODES:
                track.planned = status.goal
                track.awaiting_plan = False
                return []
            failure = PLANNER_FAILURES.get(status.result)
            if failure is not None:
                return self._fail_waypoint(mission, now, f"planner: {status.message or failure}")
            if status.result == PlanCode.NO_MAP and mission.current is not None:
                mission.waypoints[mission.current].message = status.message or "waiting for a map"
            return []

    def on_guidance(self, status: GuidanceStatus, now: float) -> list[Command]:
        """GUIDANCE_STATUS: REACHED or FAILED for the current waypoint's goal ends it."""
        with self._lock:
            mission, track = self._current_waypoint()
            if mission is None or track is None or not self._matches(status.goal, track):
                return []
            if self._paused:
                return []
            assert mission.current is not None
            mission.waypoints[mission.current].recoveries = status.recoveries
            if status.state == GuidanceState.REACHED:
                return self._reach_waypoint(mission, now)
            if status.state == GuidanceState.FAILED:
                return self._fail_waypoint(mission, now, f"guidance: {status.message or 'failed'}")
            return []

    def on_exploration(self, status: ExplorationStatus, now: float) -> list[Command]:
        """EXPLORATION_STATUS: completion or failure ends the explore mission."""
        with self._lock:
            mission = self.active()
            if mission is None or mission.kind != "explore" or self._paused:
                return []
            mission.exploration_state = status.state
            if status.state in EXPLORING:
                self._seen_exploring = True
                return []
            if not self._seen_exploring:
                return []  # a status left over from an earlier exploration
            completed = status.state == ExplorationState.COMPLETED_EXPLORATION
            if completed or status.status == ExplorationResult.COMPLETE:
                self._finish(mission, "succeeded", now, "exploration complete")
                return [CancelPath(), *self._start_next(now)]
            failed = status.state == ExplorationState.FAILED_EXPLORATION
            if failed or status.status == ExplorationResult.FAILED:
                self._finish(mission, "failed", now, "exploration failed")
                return [CancelPath(), *self._start_next(now)]
            return []

    def on_exploration_progress(self, progress: ExplorationProgress) -> None:
        """EXPLORATION_PROGRESS: the active exploration's figures."""
        with self._lock:
            mission = self.active()
            if mission is not None and mission.kind == "explore":
                mission.exploration = progress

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

    def tick(self, now: float, *, wall_s: float | None = None) -> list[Command]:
        """Fail a waypoint that took too long; repeat requests nobody answered.

        Args:
            now: The missions' time, s (the sim's on sim time).
            wall_s: The wall's monotonic time, s, when `now` is not it (sim time): a request is
                repeated only once `plan_retry_s` passed on both, so that a sim catching up in a
                burst does not spend the `max_sends` tries on a planner that is still starting
                (a process starts in wall time).
        """
        with self._lock:
            active = self.active()
            if self._paused:
                return []
            if active is not None and active.kind == "explore":
                if self._explore_sent_wall_s is None:
                    self._explore_sent_wall_s = wall_s  # the send as this tick sees it
                waited = now - self._explore_sent_s >= self.plan_retry_s
                due = _wall_due(self._explore_sent_wall_s, wall_s, self.plan_retry_s)
                if not self._seen_exploring and waited and due:
                    self._explore_sent_s, self._explore_sent_wall_s = now, wall_s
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
            if track.requested_wall_s is None:
                track.requested_wall_s = wall_s  # the send as this tick sees it
            due = now - track.requested_s >= self.plan_retry_s
            due = due and _wall_due(track.requested_wall_s, wall_s, self.plan_retry_s)
            if not track.answered and due and track.sends < self.max_sends:
                track.requested_s, track.requested_wall_s = now, wall_s
                track.sends += 1
                return [RequestPath(track.target)]
            return []

    # -- internals ---------------------------------------------------------------------------

    def _current_waypoint(self) -> tuple[Mission | None, _Tracking | None]:
        mission = self.active()
        if mission is None or mission.kind == "explore":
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
        self._paused = ""
        mission.state = "active"
        mission.started_s = now
        if mission.kind == "explore":
            self._seen_exploring = False
            self._explore_sent_s, self._explore_sent_wall_s = now, None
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
        return [CancelPath(), *self._start_next(now)]

    def _fail_waypoint(self, mission: Mission, now: float, reason: str) -> list[Command]:
        assert mission.current is not None
        wp = mission.waypoints[mission.current]
        wp.reached, wp.finished_s, wp.message = False, now, reason
        wp.time_s = now - (now if wp.started_s is None else wp.started_s)
        self._finish(mission, "failed", now, f"waypoint {mission.current}: {reason}")
        return [CancelPath(), *self._start_next(now)]

    def _stop_commands(self, mission: Mission) -> list[Command]:
        return [StopExploration(), CancelPath()] if mission.kind == "explore" else [CancelPath()]

    def _finish(self, mission: Mission, state: MissionState, now: float, message: str) -> None:
        mission.state, mission.finished_s, mission.message = state, now, message
        mission.paused = False
        self._ended.append(_snapshot(mission))
        if self._active == mission.id:
            self._active = None
            self._track = None
            self._paused = ""

    def _forget_old(self) -> None:
        finished = [m.id for m in self.missions.values() if m.state not in ("pending", "active")]
        for mission_id in finished[: max(0, len(self.missions) - self.max_kept)]:
            del self.missions[mission_id]


def _snapshot(mission: Mission) -> Mission:
    """A copy of `mission` with its progress up to date (the caller holds the lock)."""
    copied = copy.deepcopy(mission)
    copied.update_progress()
    return copied


def _wall_due(sent_wall_s: float | None, wall_s: float | None, period_s: float) -> bool:
    """Whether a re-send is due on the wall clock too: always when the missions' time is the
    wall's (`wall_s` None); else once `period_s` passed since the send as `tick` saw it."""
    if wall_s is None:
        return True
    return sent_wall_s is not None and wall_s - sent_wall_s >= period_s
