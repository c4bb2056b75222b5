"""What the user can make the bot do: the one adapter from REST / websocket / 3D view to LCM.

Every route, the websocket `goal` / `velocity` / `stop` / `set_pose` messages and the viser view
call these methods, so each action is published one way only. The server never publishes
`MBOT_TIMESYNC` (it would reset the bot's clock offset) and never reads raw encoder ticks.
"""

from __future__ import annotations

import itertools
import logging
import math
import time
from dataclasses import dataclass
from typing import Any

from botlab import channels as ch
from botlab import codec
from botlab.bus import Bus
from botlab.codec import pose_to_lcm, s_to_us, twist_to_lcm
from botlab.codes import MotionKind
from botlab.messages import MotionCommand, Path2D, PidGains
from botlab.types import Pose2D, Twist2D
from lcmtypes import (
    exploration_cmd_t,
    mbot_slam_reset_t,
    motion_cmd_t,
    odometry_config_t,
    pid_gains_t,
    planner_request_t,
)
from server.bridge import Bridge
from server.missions import (
    CancelPath,
    Command,
    Mission,
    MissionKind,
    MissionRunner,
    RequestPath,
    StartExploration,
    StopExploration,
)
from server.state import GroundState

log = logging.getLogger(__name__)


GOAL_RETRY_S = 2.0
"""A manual goal no planner answered is sent again after this long, s (a starting planner)."""
GOAL_MAX_SENDS = 5
"""... at most this many times in all."""
GOAL_ANSWER_RADIUS_M = 0.6
"""A planner answer for a goal this close is the answer to ours (it may move a blocked goal)."""


class CommandError(ValueError):
    """A request that cannot be carried out as asked (the API answers 4xx with the message)."""


class GoalOutsideMapError(CommandError):
    """The goal lies outside the current map."""


@dataclass(frozen=True)
class OdometryConfig:
    """Calibration sent on ODOMETRY_CONFIG (0 keeps the bot's current value)."""

    c_left: float = 0.0
    c_right: float = 0.0
    track_m: float = 0.0
    gyrodometry_enabled: bool = True
    gyro_threshold_rad: float = 0.0


def _now_us() -> int:
    return s_to_us(time.time())


def _check_finite(**values: float | None) -> None:
    bad = [k for k, v in values.items() if v is not None and not math.isfinite(v)]
    if bad:
        raise CommandError(f"{', '.join(bad)} must be finite numbers")


class Commands:
    """Publishes commands on the bus and keeps the state and missions in step."""

    def __init__(
        self, bus: Bus, state: GroundState, bridge: Bridge, missions: MissionRunner
    ) -> None:
        self.bus, self.state, self.bridge, self.missions = bus, state, bridge, missions
        self._motion_ids = itertools.count(1)
        # A manual goal no planner has answered yet: (goal, last sent s, times sent).
        self._unanswered: tuple[Pose2D, float, int] | None = None

    # -- goals and missions ------------------------------------------------------------------

    def check_in_map(self, x: float, y: float) -> None:
        """Raise GoalOutsideMapError when a map is known and (x, y) is not on it."""
        grid = self.state.occupancy_grid()
        if grid is None:
            return
        x1 = grid.origin_x_m + grid.width * grid.cell_size_m
        y1 = grid.origin_y_m + grid.height * grid.cell_size_m
        if not (grid.origin_x_m <= x < x1 and grid.origin_y_m <= y < y1):
            raise GoalOutsideMapError(
                f"goal ({x:.3f}, {y:.3f}) m is outside the map, which spans "
                f"x {grid.origin_x_m:.3f} ... {x1:.3f} m and y {grid.origin_y_m:.3f} ... "
                f"{y1:.3f} m"
            )

    def _heading_to(self, x: float, y: float) -> float:
        """Heading from the current pose toward (x, y) (for a goal given without theta)."""
        best = self.state.best_pose()
        if best is None:
            return 0.0
        pose = best[1]
        if math.hypot(x - pose.x, y - pose.y) < 1e-6:
            return pose.theta
        return math.atan2(y - pose.y, x - pose.x)

    def _request_path(self, goal: Pose2D) -> Pose2D:
        theta = goal.theta if math.isfinite(goal.theta) else self._heading_to(goal.x, goal.y)
        goal = Pose2D(goal.x, goal.y, theta, time.time())
        msg = planner_request_t()
        msg.utime = _now_us()
        msg.goal = pose_to_lcm(goal)
        msg.require_plan = True
        self.bus.publish(ch.PATH_REQUEST, msg)
        self.bridge.set_goal(goal)
        return goal

    def set_goal(self, x: float, y: float, theta: float | None = None) -> Pose2D:
        """Send the planner a goal (map frame, m / rad); a running mission is cancelled."""
        _check_finite(x=x, y=y, theta=theta)
        self.check_in_map(x, y)
        if self.missions.active() is not None:
            log.info("a manual goal cancels the running mission")
            self.execute(self.missions.cancel_all(time.time()), set_goal=False)
        goal = self._request_path(Pose2D(x, y, math.nan if theta is None else theta))
        self._unanswered = (goal, time.time(), 1)
        return goal

    def planner_answered(self, result: int, goal: Pose2D) -> None:
        """PLANNER_STATUS arrived (the bridge calls this): a manual goal it answers is done."""
        pending = self._unanswered
        if pending is None or result == 0:  # IDLE answers no request
            return
        if math.hypot(goal.x - pending[0].x, goal.y - pending[0].y) <= GOAL_ANSWER_RADIUS_M:
            self._unanswered = None

    def cancel_goal(self) -> None:
        """Stop following: an empty CONTROLLER_PATH (stop, for guidance) and a zero velocity."""
        self._unanswered = None
        self.bus.publish(ch.CONTROLLER_PATH, codec.PATH.to_lcm(Path2D((), time.time())))
        self.velocity(0.0, 0.0)
        self.bridge.set_goal(None)

    def create_mission(
        self, kind: MissionKind, waypoints: list[Pose2D], *, return_home: bool = False
    ) -> Mission:
        """A mission; a waypoints mission with `return_home` ends where the robot is now."""
        self._unanswered = None
        if kind == "waypoints" and return_home and waypoints:
            best = self.state.best_pose()
            if best is None:
                raise CommandError("return_home needs a pose: nothing on SLAM_POSE or odometry")
            waypoints = [*waypoints, Pose2D(best[1].x, best[1].y, best[1].theta)]
        for i, wp in enumerate(waypoints):
            _check_finite(x=wp.x, y=wp.y)
            try:
                self.check_in_map(wp.x, wp.y)
            except GoalOutsideMapError as exc:
                raise GoalOutsideMapError(f"waypoint {i}: {exc}") from None
        try:
            mission, commands = self.missions.create(
                kind, waypoints, time.time(), return_home=return_home
            )
        except ValueError as exc:
            raise CommandError(str(exc)) from None
        self.execute(commands)
        return mission

    def cancel_mission(self, mission_id: str) -> Mission:
        """Cancel (KeyError when unknown)."""
        self.execute(self.missions.cancel(mission_id, time.time()))
        return self.missions.get(mission_id)

    def execute(self, commands: list[Command], *, set_goal: bool = True) -> None:
        """Publish what the mission runner asked for."""
        for command in commands:
            if isinstance(command, RequestPath):
                self._request_path(command.goal)
            elif isinstance(command, CancelPath):
                self.bus.publish(ch.CONTROLLER_PATH, codec.PATH.to_lcm(Path2D((), time.time())))
                if set_goal:
                    self.bridge.set_goal(None)
            elif isinstance(command, StartExploration | StopExploration):
                msg = exploration_cmd_t()
                msg.utime = _now_us()
                if isinstance(command, StartExploration):
                    msg.command = exploration_cmd_t.START
                    msg.return_home = command.return_home
                else:
                    msg.command = exploration_cmd_t.STOP
                    msg.return_home = False
                self.bus.publish(ch.EXPLORATION_CMD, msg)
        self.bridge.mark_status_dirty()

    def mission_tick(self) -> None:
        """Called about once a second: mission timeouts and re-sent requests."""
        now = time.time()
        self.execute(self.missions.tick(now))
        pending = self._unanswered
        if pending is not None and self.missions.active() is None:
            goal, sent_s, count = pending
            if count >= GOAL_MAX_SENDS:
                log.warning("no planner answered the goal (%.2f, %.2f)", goal.x, goal.y)
                self._unanswered = None
            elif now - sent_s >= GOAL_RETRY_S:
                self._request_path(goal)
                self._unanswered = (goal, now, count + 1)

    # -- driving -----------------------------------------------------------------------------

    def velocity(self, vx: float, wz: float) -> None:
        """Body velocity command (m/s forward, rad/s CCW) on MBOT_VEL_CMD."""
        _check_finite(vx=vx, wz=wz)
        self.bus.publish(ch.MBOT_VEL_CMD, twist_to_lcm(Twist2D(vx, wz, time.time())))

    def motion(
        self,
        *,
        forward_m: float | None = None,
        turn_rad: float | None = None,
        speed: float = 0.0,
        tolerance: float = 0.0,
    ) -> int:
        """A "forward d" / "turn θ" command on MOTION_CMD; returns its id."""
        if (forward_m is None) == (turn_rad is None):
            raise CommandError("give exactly one of forward_m and turn_rad")
        _check_finite(forward_m=forward_m, turn_rad=turn_rad, speed=speed, tolerance=tolerance)
        kind = motion_cmd_t.FORWARD if forward_m is not None else motion_cmd_t.TURN
        amount = forward_m if forward_m is not None else turn_rad
        msg = codec.MOTION_CMD.to_lcm(
            MotionCommand.of(
                MotionKind(kind),
                float(amount or 0.0),
                speed=abs(speed),
                tolerance=abs(tolerance),
                id=next(self._motion_ids),
                t=time.time(),
            )
        )
        self.bus.publish(ch.MOTION_CMD, msg)
        return int(msg.id)

    def stop(self) -> None:
        """Everything stops: zero velocity, STOP motion, goal and missions cancelled."""
        self.velocity(0.0, 0.0)
        stop = codec.MOTION_CMD.to_lcm(
            MotionCommand.of(MotionKind.STOP, id=next(self._motion_ids), t=time.time())
        )
        self.bus.publish(ch.MOTION_CMD, stop)
        self.execute(self.missions.cancel_all(time.time()))
        self.cancel_goal()

    # -- configuration -----------------------------------------------------------------------

    def set_pid(self, gains: PidGains) -> None:
        """New wheel PID gains on PID_GAINS_SET (the bot reports them back on PID_GAINS)."""
        msg = pid_gains_t()
        msg.utime = _now_us()
        wheels = (gains.left, gains.right)
        for name in ("kp", "ki", "kd", "trim", "integral_limit"):
            values = [float(getattr(w, name)) for w in wheels]
            _check_finite(**{f"{name}_{i}": v for i, v in enumerate(values)})
            setattr(msg, name, values)
        self.bus.publish(ch.PID_GAINS_SET, msg)

    def calibrate(self, config: OdometryConfig) -> None:
        """Odometry calibration on ODOMETRY_CONFIG."""
        _check_finite(
            c_left=config.c_left,
            c_right=config.c_right,
            track_m=config.track_m,
            gyro_threshold_rad=config.gyro_threshold_rad,
        )
        msg = odometry_config_t()
        msg.utime = _now_us()
        msg.c_left, msg.c_right, msg.track_m = config.c_left, config.c_right, config.track_m
        msg.gyrodometry_enabled = bool(config.gyrodometry_enabled)
        msg.gyro_threshold_rad = config.gyro_threshold_rad
        self.bus.publish(ch.ODOMETRY_CONFIG, msg)

    def set_pose(self, x: float, y: float, theta: float, *, reset_slam: bool = True) -> None:
        """Set the pose estimate.

        Odometry is moved there (MBOT_ODOMETRY_RESET). With `reset_slam`, SLAM is told to
        start over from the odometry pose: MBOT_SYSTEM_RESET in its current mode (full SLAM
        if unknown) with `retain_pose = False`; the trajectories are cleared.
        """
        _check_finite(x=x, y=y, theta=theta)
        self.bus.publish(ch.MBOT_ODOMETRY_RESET, pose_to_lcm(Pose2D(x, y, theta, time.time())))
        if reset_slam:
            slam: dict[str, Any] = self.state.slam_status or {}
            msg = mbot_slam_reset_t()
            msg.utime = _now_us()
            msg.slam_mode = int(slam.get("mode_id", mbot_slam_reset_t.FULL_SLAM))
            msg.slam_map_location = str(slam.get("map_path", ""))
            msg.retain_pose = False
            self.bus.publish(ch.MBOT_SYSTEM_RESET, msg)
            self.bridge.reset_trajectories()
