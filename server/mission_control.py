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

import time
from collections.abc import Callable

from botlab.messages import ExplorationProgress, ExplorationStatus, GuidanceStatus, PlannerStatus
from botlab.types import Pose2D
from server.alerts import AlertLevel
from server.commands import CommandError, Commands, GoalOutsideMapError
from server.missions import CancelPath, Command, Mission, MissionKind
from server.missions import MissionRunner as Runner
from server.state import GroundState
from server.ticker import run_every

TICK_PERIOD_S = 1.0
POSE_SET = "the pose estimate was set"


class MissionControl:
    """The mission runner wired to the bus and the state.

    Args:
        runner: The pure state machine.
        commands: Publishes what it asks for.
        state: Where the latest mission is shown (the status board) and alerts raised.
        clock: Wall clock, s (mission times; a test steps its own).
    """

    def __init__(
        self,
        runner: Runner,
        commands: Commands,
        state: GroundState,
        clock: Callable[[], float] = time.time,
    ) -> None:
        self.runner, self.commands, self.state, self.clock = runner, commands, state, clock

    # -- operator requests -------------------------------------------------------------------

    def set_goal(self, x: float, y: float, theta: float | None = None) -> Mission:
        """Drive to (x, y) (map frame, m / rad); running missions are cancelled."""
        self.commands.gate.check("goal")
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
        self._carry_out(commands)
        return mission

    def cancel(self, mission_id: str) -> Mission:
        """Cancel a mission (KeyError when unknown); its snapshot."""
        self._carry_out(self.runner.cancel(mission_id, self.clock()))
        return self.runner.get(mission_id)

    def stop(self) -> None:
        """Everything stops: zero velocity, STOP motion, every mission and the goal cancelled."""
        self.commands.halt()
        self._carry_out(self.runner.cancel_all(self.clock()))
        self.cancel_goal()

    def set_pose(self, x: float, y: float, theta: float, *, reset_slam: bool = True) -> None:
        """A new pose estimate (`Commands.set_pose`); guidance holds until `resume` or a goal
        (the path it followed was planned in the old frame)."""
        self.commands.set_pose(x, y, theta, reset_slam=reset_slam)
        self._carry_out(self.runner.pause(POSE_SET, self.clock()))
        self.commands.velocity(0.0, 0.0)

    def resume(self) -> Mission | None:
        """Go on after a pause: the current waypoint planned again from the new pose, or the
        exploration started again; the mission resumed (None: there was none)."""
        self._carry_out(self.runner.resume(self.clock()))
        return self.runner.latest(goals=True) if self.runner.active() else None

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

    # -- time --------------------------------------------------------------------------------

    def tick(self) -> None:
        """Mission timeouts and re-sent requests (about once a second)."""
        self._carry_out(self.runner.tick(self.clock()))

    async def run_ticker(self) -> None:
        """`tick` every TICK_PERIOD_S forever (cancel the task to stop)."""
        await run_every(TICK_PERIOD_S, self.tick, self.state, "server:missions", "mission tick")

    def _carry_out(self, commands: list[Command]) -> None:
        self.commands.execute(commands)
        for mission in self.runner.take_ended():
            if mission.state == "failed":
                what = "goal" if mission.kind == "goal" else f"mission {mission.id}"
                self.state.raise_alert(
                    f"mission:{mission.id}",
                    AlertLevel.WARNING,
                    "missions",
                    f"{what} failed: {mission.message}",
                )
        self._show()

    def _show(self) -> None:
        """The latest mission (manual goals not counted) and the pause on the status board."""
        self.state.update_status(mission=self.runner.latest(goals=False), paused=self.runner.paused)
