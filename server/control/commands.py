"""The only place that publishes to the bot: every message built with its codec, every limit
checked once.

The REST routes, the websocket messages and the 3D view reach these methods (goals and missions
through `server.control.mission_control.MissionControl`), so each action is published one way and
refused one way (`CommandError`, which the API answers with 422 and the websocket with an
`error` frame). While control is off (a replay is open: `server.control.gate`), whatever would make
the bot move or change its configuration raises `ControlRefusedError` (409); stopping never does.
The server never publishes `MBOT_TIMESYNC` (it would reset the bot's clock offset) and never
reads raw encoder ticks.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from botlab import channels as ch
from botlab import codec
from botlab.bus import Bus
from botlab.codec import FLOAT32_MAX
from botlab.codes import ExplorationAction, MotionKind, SlamMode
from botlab.maptiles import POSE_LIMIT_M, distance_beyond_m, known_bounds_m, pose_within_limit
from botlab.messages import (
    ExplorationCommand,
    MotionCommand,
    OdometryCalibration,
    Path2D,
    PidGains,
    PlannerRequest,
    PlannerStatus,
    SlamReset,
)
from botlab.types import Pose2D, Twist2D
from server.control.gate import ControlGate
from server.model.missions import (
    CancelPath,
    Command,
    RequestPath,
    StartExploration,
    StopExploration,
)
from server.planning.config import PlannerConfig
from server.station.state import GroundState
from server.wire.dispatch import ClientHandlers
from server.wire.protocol import VelocityMessage


class CommandError(ValueError):
    """A request that cannot be carried out as asked (the API answers 4xx with the message)."""


class GoalOutsideMapError(CommandError):
    """The goal lies outside the current map."""


@dataclass(frozen=True)
class Limits:
    """What the server accepts from an operator.

    Attributes:
        max_vx_m_s: Largest teleop forward speed, m/s.
        max_wz_rad_s: Largest teleop turn rate, rad/s.
    """

    max_vx_m_s: float = 1.0
    max_wz_rad_s: float = 6.0


def check_finite(**values: float | None) -> None:
    """CommandError naming the values that are not finite float32 numbers (None is allowed)."""
    bad = [
        k
        for k, v in values.items()
        if v is not None and not (math.isfinite(v) and abs(v) <= FLOAT32_MAX)
    ]
    if bad:
        raise CommandError(f"{', '.join(bad)} must be finite numbers within float32 range")


class Commands:
    """Publishes on the bus and records in the state what the server itself set.

    Args:
        bus: The bot's bus.
        state: Read for the map (goal checks), the pose (goal headings), SLAM's mode; written
            with the goal this server requests and the trajectory reset of a new pose.
        limits: Teleop limits.
        clock: Wall clock, s (time stamps of the messages).
        gate: Whether control is on (default: always).
        max_goal_beyond_m: Goals farther than this beyond the map's known cells are refused, m
            (the planner's `max_goal_beyond_m`).
    """

    def __init__(
        self,
        bus: Bus,
        state: GroundState,
        limits: Limits,
        clock: Callable[[], float] = time.time,
        gate: ControlGate | None = None,
        max_goal_beyond_m: float = PlannerConfig().max_goal_beyond_m,
    ) -> None:
        self.bus, self.state, self.limits, self.clock = bus, state, limits, clock
        self.gate = gate or ControlGate()
        self.max_goal_beyond_m = max_goal_beyond_m
        self._motion_ids = itertools.count(1)

    # -- checks ------------------------------------------------------------------------------

    def check_goal(self, x: float, y: float, theta: float | None = None) -> None:
        """Finite, and at most `max_goal_beyond_m` beyond the known part of the current map
        when there is one (else GoalOutsideMapError): the planner plans into unknown space."""
        check_finite(x=x, y=y, theta=theta)
        grid = self.state.occupancy_grid()
        bounds = None if grid is None else known_bounds_m(grid)
        if bounds is None:
            return
        beyond = distance_beyond_m(bounds, x, y)
        if beyond > self.max_goal_beyond_m:
            x0, y0, x1, y1 = bounds
            raise GoalOutsideMapError(
                f"goal ({x:.3f}, {y:.3f}) m is outside the map, {beyond:.1f} m beyond its known "
                f"part, which spans x {x0:.3f} ... {x1:.3f} m and y {y0:.3f} ... {y1:.3f} m; "
                f"goals up to {self.max_goal_beyond_m:.1f} m beyond it are planned to through "
                "unknown space"
            )

    def check_velocity(self, vx: float, wz: float) -> None:
        check_finite(vx=vx, wz=wz)
        lim = self.limits
        if abs(vx) > lim.max_vx_m_s or abs(wz) > lim.max_wz_rad_s:
            raise CommandError(
                f"velocity limits: |vx| <= {lim.max_vx_m_s} m/s, |wz| <= {lim.max_wz_rad_s} rad/s"
            )

    # -- paths and exploration (what missions ask for) -----------------------------------------

    def execute(self, commands: list[Command]) -> None:
        """Publish what the mission runner asked for."""
        for command in commands:
            if isinstance(command, RequestPath):
                self.request_path(command.goal)
            elif isinstance(command, CancelPath):
                self.cancel_path()
            elif isinstance(command, StartExploration):
                self._explore(ExplorationAction.START, command.return_home)
            elif isinstance(command, StopExploration):
                self._explore(ExplorationAction.STOP, False)

    def request_path(self, goal: Pose2D) -> Pose2D:
        """PATH_REQUEST to `goal` (a NaN heading faces the goal from the robot); the goal sent."""
        theta = goal.theta if math.isfinite(goal.theta) else self._heading_to(goal.x, goal.y)
        now = self.clock()
        goal = Pose2D(goal.x, goal.y, theta, now)
        self.bus.send(ch.PATH_REQUEST, codec.PLANNER_REQUEST, PlannerRequest(goal, True, now))
        self.state.set_goal(goal)
        return goal

    def cancel_path(self) -> None:
        """Guidance stops following and the goal is cleared: an empty CONTROLLER_PATH and,
        when a BotLab planner answers (it reports PLANNER_STATUS), a PATH_REQUEST with a NaN
        goal, its cancel (else it would replan on the next map and send a new path)."""
        now = self.clock()
        if self.state.status.latest(ch.PLANNER_STATUS, PlannerStatus) is not None:
            cancel = PlannerRequest(Pose2D(math.nan, math.nan, math.nan, now), False, now)
            self.bus.send(ch.PATH_REQUEST, codec.PLANNER_REQUEST, cancel)
        self.bus.send(ch.CONTROLLER_PATH, codec.PATH, Path2D((), now))
        self.state.set_goal(None)

    def _explore(self, action: ExplorationAction, return_home: bool) -> None:
        command = ExplorationCommand(action, return_home, self.clock())
        self.bus.send(ch.EXPLORATION_CMD, codec.EXPLORATION_CMD, command)

    def _heading_to(self, x: float, y: float) -> float:
        """Heading from the current pose toward (x, y) (for a goal given without theta)."""
        best = self.state.best_pose()
        if best is None:
            return 0.0
        pose = best[1]
        if math.hypot(x - pose.x, y - pose.y) < 1e-6:
            return pose.theta
        return math.atan2(y - pose.y, x - pose.x)

    # -- driving -----------------------------------------------------------------------------

    def velocity(self, vx: float, wz: float) -> None:
        """Body velocity command (m/s forward, rad/s CCW) on MBOT_VEL_CMD, within the limits."""
        self.check_velocity(vx, wz)
        if vx != 0.0 or wz != 0.0:
            self.gate.check("velocity")
        self.bus.send(ch.MBOT_VEL_CMD, codec.TWIST, Twist2D(vx, wz, self.clock()))

    def register_handlers(self, handlers: ClientHandlers) -> None:
        """What the websocket's velocity message does."""
        handlers.register(VelocityMessage, lambda m: self.velocity(m.vx, m.wz))

    def motion(
        self,
        *,
        forward_m: float | None = None,
        turn_rad: float | None = None,
        speed: float = 0.0,
        tolerance: float = 0.0,
    ) -> int:
        """A "forward d" / "turn θ" command on MOTION_CMD; returns its id."""
        self.gate.check("motion")
        if (forward_m is None) == (turn_rad is None):
            raise CommandError("give exactly one of forward_m and turn_rad")
        check_finite(forward_m=forward_m, turn_rad=turn_rad, speed=speed, tolerance=tolerance)
        kind = MotionKind.FORWARD if forward_m is not None else MotionKind.TURN
        amount = forward_m if forward_m is not None else turn_rad
        command = MotionCommand.of(
            kind,
            float(amount or 0.0),
            speed=abs(speed),
            tolerance=abs(tolerance),
            id=next(self._motion_ids),
            t=self.clock(),
        )
        self.bus.send(ch.MOTION_CMD, codec.MOTION_CMD, command)
        return command.id

    def halt(self) -> None:
        """The bot stops: a zero velocity and a STOP motion (missions: `MissionControl.stop`)."""
        self.velocity(0.0, 0.0)
        stop = MotionCommand.of(MotionKind.STOP, id=next(self._motion_ids), t=self.clock())
        self.bus.send(ch.MOTION_CMD, codec.MOTION_CMD, stop)

    # -- configuration -----------------------------------------------------------------------

    def set_pid(self, gains: PidGains) -> None:
        """New wheel PID gains on PID_GAINS_SET (the bot reports them back on PID_GAINS)."""
        self.gate.check("PID gains")
        for side, wheel in (("left", gains.left), ("right", gains.right)):
            check_finite(**{f"{side}.{k}": v for k, v in vars(wheel).items()})
        stamped = PidGains(gains.left, gains.right, self.clock())
        self.bus.send(ch.PID_GAINS_SET, codec.PID_GAINS, stamped)

    def calibrate(self, calibration: OdometryCalibration) -> None:
        """Odometry calibration on ODOMETRY_CONFIG (0 keeps a value)."""
        self.gate.check("calibration")
        c = calibration
        check_finite(
            c_left=c.c_left,
            c_right=c.c_right,
            track_m=c.track_m,
            gyro_threshold_rad=c.gyro_threshold_rad,
        )
        stamped = dataclasses.replace(calibration, t=self.clock())
        self.bus.send(ch.ODOMETRY_CONFIG, codec.ODOMETRY_CALIBRATION, stamped)

    def set_pose(self, x: float, y: float, theta: float, *, relocate_slam: bool = True) -> None:
        """Set the pose estimate.

        Odometry is moved there (MBOT_ODOMETRY_RESET). With `relocate_slam`, SLAM is told the
        robot is there (SLAM_INITIAL_POSE): it relocalizes on its current map, which is never
        cleared; the trajectories are (the estimate jumps).
        """
        self.gate.check("pose estimate")
        check_finite(x=x, y=y, theta=theta)
        if not pose_within_limit(x, y):
            raise CommandError(
                f"pose ({x:.6g}, {y:.6g}) m is beyond what SLAM's map can hold: |x| and |y| must "
                f"be at most {POSE_LIMIT_M:g} m"
            )
        now = self.clock()
        pose = Pose2D(x, y, theta, now)
        self.bus.send(ch.MBOT_ODOMETRY_RESET, codec.POSE, pose)
        if relocate_slam:
            self.bus.send(ch.SLAM_INITIAL_POSE, codec.POSE, pose)
            # the estimate jumps; the map frame does not: truth stays where it is, aligned as
            # before (it shows how far off the new estimate is, never moves with it)
            self.state.clear_trajectories("slam", "odometry")

    def new_map(self) -> None:
        """SLAM starts a blank map in full SLAM mode with the robot at the origin, and odometry
        starts there too (MBOT_SYSTEM_RESET, MBOT_ODOMETRY_RESET to 0, 0, 0); the one thing
        that clears the map, asked for on purpose. A new map is a new map frame: the
        trajectories and the truth alignment start over."""
        now = self.clock()
        reset = SlamReset(SlamMode.FULL_SLAM, "", retain_pose=False, t=now)
        self.bus.send(ch.MBOT_ODOMETRY_RESET, codec.POSE, Pose2D(0.0, 0.0, 0.0, now))
        self.bus.send(ch.MBOT_SYSTEM_RESET, codec.SLAM_RESET, reset)
        self.state.clear_trajectories()

    def localize_on(self, map_yaml: str) -> None:
        """SLAM localizes on the saved map `map_yaml` (localization only: the map is fixed)."""
        reset = SlamReset(SlamMode.LOCALIZATION_ONLY, map_yaml, retain_pose=True, t=self.clock())
        self.bus.send(ch.MBOT_SYSTEM_RESET, codec.SLAM_RESET, reset)
