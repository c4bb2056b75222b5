"""Missions at the edge: the pure `MissionRunner` fed with the bus's statuses, its commands
published by `Commands`, its latest mission shown in the state.

Everything an operator asks that involves the planner goes through here: a manual goal (a
one-waypoint mission with the runner's retry), waypoint and explore missions, cancelling, STOP,
and a new pose estimate (which pauses guidance until the operator resumes or sends a goal).
The intake hands it PLANNER_STATUS / GUIDANCE_STATUS / EXPLORATION_STATUS /
EXPLORATION_PROGRESS (the codec's dataclasses), odometry poses and the sim's collision count;
`run_ticker` repeats unanswered requests and times waypoints out about once a second.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from botlab.clock import Clock, SimClock
from botlab.jsonable import to_jsonable
from botlab.messages import ExplorationProgress, ExplorationStatus, GuidanceStatus, PlannerStatus
from botlab.types import OccupancyGrid, Pose2D
from server.control.commands import CommandError, Commands, GoalOutsideMapError
from server.control.gate import ControlRefusedError
from server.control.mission_store import MissionStore
from server.core.clock import WALL_DATES
from server.model.alerts import AlertLevel
from server.model.missions import (
    CancelPath,
    Command,
    Mission,
    MissionKind,
)
from server.model.missions import MissionRunner as Runner
from server.station.state import GroundState
from server.station.ticker import run_every
from server.wire.dispatch import ClientHandlers
from server.wire.protocol import (
    CancelGoalMessage,
    GoalMessage,
    ResumeMessage,
    SetPoseMessage,
    StopMessage,
)

log = logging.getLogger(__name__)

TICK_PERIOD_S = 1.0
MAP_LOSS_FRACTION = 0.5
"""An exploration whose map stays below this share of the known cells it had for
`MAP_LOSS_CONFIRM_S` is paused, with an error alert: SLAM lost its map (a restart without its
checkpoint, a reset), and exploring on would end in a "complete" that is a lie."""
MAP_LOSS_CONFIRM_S = 5.0
"""A fall of the known cells counts as a loss once it lasted this long, s: a SLAM restart that
resumes its checkpoint sends the map again as a new generation, tile messages at a time, and
is whole again within a few seconds."""
HISTORY_KEPT = 100
"""Missions of earlier server runs listed by `GET /api/missions`."""
POSE_SET = "the pose estimate was set"


class NotResumableError(Exception):
    """Only an `interrupted` mission that was not taken up yet can be resumed (a 409)."""


class MissionControl:
    """The mission runner wired to the bus and the state.

    Args:
        runner: The pure state machine.
        commands: Publishes what it asks for.
        state: Where the latest mission is shown (the status board) and alerts raised.
        clock: The station's dates (mission times and timeouts): the wall's, or the sim's under
            `--sim-time` (`server.core.clock`), before whose first stamp a goal or mission is
            refused and nothing times out. A test steps its own.
        store: Where missions are persisted (None: in memory only). Missions an earlier run
            left unfinished are marked interrupted now, and new ids continue after its.
    """

    def __init__(
        self,
        runner: Runner,
        commands: Commands,
        state: GroundState,
        clock: Clock = WALL_DATES,
        store: MissionStore | None = None,
    ) -> None:
        self.runner, self.commands, self.state = runner, commands, state
        self.time_source = clock
        self.clock: Callable[[], float] = clock.now_s
        self.store = store
        self.history: list[dict[str, Any]] = []
        """Missions of earlier server runs (their public JSON), oldest first."""
        self._saved: dict[str, str] = {}
        self._known_peak = 0
        self._loss_since_s: float | None = None
        if store is not None:
            # a sim's clock has not started yet: the interruption is dated on the wall's
            noticed_s = self.clock() if clock.started else WALL_DATES.now_s()
            interrupted = store.interrupt_unfinished(noticed_s)
            if interrupted:
                log.warning("missions interrupted by the last server stop: %s", interrupted)
            self.history = store.earlier(HISTORY_KEPT)
            runner.continue_ids(store.last_number("m"), store.last_number("g"))

    # -- operator requests -------------------------------------------------------------------

    def set_goal(self, x: float, y: float, theta: float | None = None) -> Mission:
        """Drive to (x, y) (map frame, m / rad); running missions are cancelled."""
        self.commands.gate.check("goal")
        self._require_clock("goal")
        self.commands.check_goal(x, y, theta)
        goal = Pose2D(x, y, float("nan") if theta is None else theta)
        mission, commands = self.runner.go_to(goal, self.clock())
        self._carry_out(commands)
        return mission

    def cancel_goal(self) -> None:
        """Stop following: the goal's mission cancelled, an empty path and a zero velocity."""
        active = self.runner.active()
        goal = active is not None and active.kind == "goal"
        after = self.runner.cancel(active.id, self.clock()) if active and goal else []
        self.commands.cancel_path()
        self.commands.velocity(0.0, 0.0)
        self._carry_out([c for c in after if not isinstance(c, CancelPath)])

    def create(
        self, kind: MissionKind, waypoints: list[Pose2D], *, return_home: bool = False
    ) -> Mission:
        """A mission; a waypoints mission with `return_home` ends where the robot is now."""
        self.commands.gate.check("mission")
        self._require_clock("mission")
        if kind == "waypoints" and return_home and waypoints:
            best = self.state.best_pose()
            if best is None:
                raise CommandError("return_home needs a pose: nothing on SLAM_POSE or odometry")
            waypoints = [*waypoints, Pose2D(best[1].x, best[1].y, best[1].theta)]
        for i, wp in enumerate(waypoints):
            try:
                self.commands.check_goal(wp.x, wp.y)
            except GoalOutsideMapError as exc:
                raise GoalOutsideMapError(f"waypoint {i}: {exc}") from None
        try:
            mission, commands = self.runner.create(
                kind, waypoints, self.clock(), return_home=return_home
            )
        except ValueError as exc:
            raise CommandError(str(exc)) from None
        self._persist(mission)
        self._carry_out(commands)
        return mission

    def cancel(self, mission_id: str) -> dict[str, Any]:
        """Cancel a mission (KeyError when unknown); its public JSON. An earlier run's
        `interrupted` mission becomes `cancelled` (in the database too): the operator has
        decided it will not be taken up; an earlier run's finished mission is left as it is."""
        if mission_id in self._earlier():
            return self._cancel_earlier(mission_id)
        self._carry_out(self.runner.cancel(mission_id, self.clock()))
        body: dict[str, Any] = to_jsonable(self.runner.get(mission_id))
        return body

    def resume_interrupted(self, mission_id: str) -> Mission:
        """Take up an earlier run's `interrupted` mission as a new mission (a new id, queued as
        `POST /api/missions` queues): a goal is driven to again, a waypoints mission goes on
        with the waypoints it had not reached (from the one it was driving to), an exploration
        starts again on the map SLAM resumed. The old mission stays `interrupted`, with
        `resumed_as` the new one's id (and the new one's `resumed_from` the old one's).

        Raises:
            KeyError: No such mission of an earlier run.
            NotResumableError: It is not interrupted, or was resumed already.
            CommandError: A waypoint is no longer reachable (outside the map), or the gate is
                closed (replaying).
        """
        body = self._earlier()[mission_id]
        if body["state"] != "interrupted" or body.get("resumed_as"):
            taken = f" (resumed as {body['resumed_as']})" if body.get("resumed_as") else ""
            raise NotResumableError(
                f"mission {mission_id} is {body['state']}{taken}: only an interrupted mission "
                "can be resumed, once"
            )
        self._require_clock("mission")
        left = [w for w in body["waypoints"] if not w["reached"]]
        poses = [
            Pose2D(w["x"], w["y"], float("nan") if w["theta"] is None else w["theta"]) for w in left
        ]
        kind: MissionKind = body["kind"]
        if kind == "goal":
            self.commands.gate.check("goal")
            goal = poses[0]
            self.commands.check_goal(goal.x, goal.y, None if math.isnan(goal.theta) else goal.theta)
            mission, commands = self.runner.go_to(goal, self.clock(), resumed_from=mission_id)
        else:
            self.commands.gate.check("mission")
            for wp in poses:
                self.commands.check_goal(wp.x, wp.y)
            try:
                mission, commands = self.runner.create(
                    kind,
                    poses,
                    self.clock(),
                    return_home=bool(body["return_home"]),
                    resumed_from=mission_id,
                )
            except ValueError as exc:
                raise CommandError(str(exc)) from None
        body["resumed_as"] = mission.id
        body["message"] = f"{body['message']}; resumed as {mission.id}"
        self._store_earlier(body)
        self._persist(mission)
        self._carry_out(commands)
        return self.runner.get(mission.id)

    def _require_clock(self, what: str) -> None:
        """A mission is timed: refused (`ControlRefusedError`, a 409) while the station's
        clock does not run yet."""
        if not self.time_source.started:
            raise ControlRefusedError(
                f"{what} refused: no sim clock yet (the ground station runs on sim time, "
                "--sim-time, and no SIM_CLOCK has come: start the sim with --publish-clock)"
            )

    def _earlier(self) -> dict[str, dict[str, Any]]:
        return {body["id"]: body for body in self.history}

    def _cancel_earlier(self, mission_id: str) -> dict[str, Any]:
        body = self._earlier()[mission_id]
        if body["state"] == "interrupted" and not body.get("resumed_as"):
            body["state"] = "cancelled"
            body["message"] = f"cancelled after it was {body['message']}"
            self._store_earlier(body)
        return body

    def _store_earlier(self, body: dict[str, Any]) -> None:
        """Save an earlier run's mission as changed here (a failure is an alert, as in
        `_persist`: this server shows the change, the next one would not)."""
        if self.store is None:
            return
        try:
            self.store.update_earlier(body, self.clock())
        except Exception as exc:
            log.exception("saving mission %s failed", body["id"])
            self.state.raise_alert(
                "server:mission-store",
                AlertLevel.ERROR,
                "server",
                f"missions are not being saved: {exc!r}",
            )

    def stop(self) -> None:
        """Everything stops: zero velocity, STOP motion, every mission and the goal cancelled."""
        self.commands.halt()
        self._carry_out(self.runner.cancel_all(self.clock()))
        self.cancel_goal()

    def set_pose(self, x: float, y: float, theta: float, *, relocate_slam: bool = True) -> None:
        """A new pose estimate (`Commands.set_pose`); guidance holds until `resume` or a goal
        (the path it followed was planned in the old frame)."""
        self.commands.set_pose(x, y, theta, relocate_slam=relocate_slam)
        self._carry_out(self.runner.pause(POSE_SET, self.clock()))
        self.commands.velocity(0.0, 0.0)

    def resume(self) -> Mission | None:
        """Go on after a pause: the current waypoint planned again from the new pose, or the
        exploration started again; the mission resumed (None: there was none)."""
        self._carry_out(self.runner.resume(self.clock()))
        return self.runner.latest(goals=True) if self.runner.active() else None

    def register_handlers(self, handlers: ClientHandlers) -> None:
        """What the websocket's goal, cancel_goal, stop, set_pose and resume messages do."""
        handlers.register(GoalMessage, lambda m: self.set_goal(m.x, m.y, m.theta))
        handlers.register(CancelGoalMessage, lambda _m: self.cancel_goal())
        handlers.register(StopMessage, lambda _m: self.stop())
        handlers.register(
            SetPoseMessage,
            lambda m: self.set_pose(m.x, m.y, m.theta, relocate_slam=m.relocate_slam),
        )
        handlers.register(ResumeMessage, lambda _m: self.resume())

    def _set_pose(self, message: SetPoseMessage) -> None:
        self.set_pose(message.x, message.y, message.theta, relocate_slam=message.relocate_slam)

    # -- events (the intake, on the LCM thread) ------------------------------------------------

    def on_planner(self, status: PlannerStatus) -> None:
        self._carry_out(self.runner.on_planner(status, self.clock()))

    def on_guidance(self, status: GuidanceStatus) -> None:
        self._carry_out(self.runner.on_guidance(status, self.clock()))

    def on_exploration(self, status: ExplorationStatus) -> None:
        self._carry_out(self.runner.on_exploration(status, self.clock()))

    def on_exploration_progress(self, progress: ExplorationProgress) -> None:
        self.runner.on_exploration_progress(progress)
        self._show()

    def on_pose(self, pose: Pose2D) -> None:
        self.runner.on_pose(pose)

    def on_collisions(self, total: int) -> None:
        self.runner.on_collisions(total)

    def on_map(self, grid: OccupancyGrid) -> None:
        """SLAM_MAP: an exploration whose map lost most of its known cells, for longer than
        `MAP_LOSS_CONFIRM_S`, is paused with an error alert (resume it to explore the new map,
        or cancel it)."""
        known = int(np.count_nonzero(grid.cells))
        active = self.runner.active()
        if active is None or active.kind != "explore" or active.paused:
            self._known_peak, self._loss_since_s = known if active is not None else 0, None
            return
        self._known_peak = max(self._known_peak, known)
        if known >= MAP_LOSS_FRACTION * self._known_peak or not self.time_source.started:
            self._loss_since_s = None
            return
        now = self.clock()
        if self._loss_since_s is None:
            self._loss_since_s = now
        if now - self._loss_since_s < MAP_LOSS_CONFIRM_S:
            return
        reason = (
            f"SLAM lost its map: known cells fell from {self._known_peak} to {known} "
            f"for {MAP_LOSS_CONFIRM_S:g} s (a SLAM restart without its checkpoint, or a reset)"
        )
        self._known_peak, self._loss_since_s = known, None
        self._carry_out(self.runner.pause(reason, now))
        self.state.raise_alert(
            f"mission:{active.id}:map",
            AlertLevel.ERROR,
            "missions",
            f"mission {active.id} paused: {reason}; resume it to explore the new map, or cancel it",
        )

    # -- time --------------------------------------------------------------------------------

    def tick(self) -> None:
        """Mission timeouts and re-sent requests (about once a second; none while the
        station's clock does not run)."""
        if not self.time_source.started:
            return
        # on sim time, re-sent requests wait for the wall's seconds too (`MissionRunner.tick`)
        wall_s = time.monotonic() if isinstance(self.time_source, SimClock) else None
        self._carry_out(self.runner.tick(self.clock(), wall_s=wall_s))

    async def run_ticker(self) -> None:
        """`tick` every TICK_PERIOD_S forever (cancel the task to stop)."""
        await run_every(TICK_PERIOD_S, self.tick, self.state, "server:missions", "mission tick")

    def _carry_out(self, commands: list[Command]) -> None:
        self.commands.execute(commands)
        ended = self.runner.take_ended()
        for mission in ended:
            self._persist(mission)
        active = self.runner.active()
        if active is not None:
            self._persist(self.runner.get(active.id))
        for mission in ended:
            if mission.state == "failed":
                what = "goal" if mission.kind == "goal" else f"mission {mission.id}"
                self.state.raise_alert(
                    f"mission:{mission.id}",
                    AlertLevel.WARNING,
                    "missions",
                    f"{what} failed: {mission.message}",
                )
        self._show()

    def _persist(self, mission: Mission) -> None:
        """Save `mission` when it changed since it was last saved (a failure is an alert)."""
        if self.store is None:
            return
        body: dict[str, Any] = to_jsonable(mission)
        key = repr(sorted(body.items()))
        if self._saved.get(mission.id) == key:
            return
        try:
            self.store.save(body, self.clock())
        except Exception as exc:  # a full disk must not stop the robot's missions
            log.exception("saving mission %s failed", mission.id)
            self.state.raise_alert(
                "server:mission-store",
                AlertLevel.ERROR,
                "server",
                f"missions are not being saved: {exc!r}",
            )
            return
        self._saved[mission.id] = key
        if len(self._saved) > 4 * self.runner.max_kept:
            self._saved.clear()  # only a cache of what was written

    def _show(self) -> None:
        """The latest mission (manual goals not counted) and the pause on the status board."""
        self.state.update_status(mission=self.runner.latest(goals=False), paused=self.runner.paused)
