"""UMBmark (`bot.calibration.umbmark`) on a `FakeBot`, in process, with its own motion commands.

Each run: the operator's part is simulated (the robot is put back on the start mark, at rest, and
its odometry reset to the origin); then the bot drives the square with its own motion controller
("forward L", "turn ±90°", four times, each to completion on its odometry); then the true end
position (ground truth, as a tape measure would give it) and the odometry's end position are
recorded in the start frame. Counter-clockwise runs start at the start pose; clockwise runs start
one side to the left of it, so both squares cover the same L × L patch of floor (in the `square`
world: the patch from (1, 1) to (2, 2), 1 m from every wall).

By default the runs use wheel odometry only (gyrodometry off, restored afterwards): UMBmark
calibrates the wheels, and a gyro taking over would hide what it measures.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from bot.calibration.umbmark import (
    CalibrationError,
    CalibrationResult,
    Direction,
    SquareRun,
    UmbmarkErrors,
    calibrate,
    square_starts,
    umbmark_errors,
)
from bot.sim.fakebot import FakeBot
from botlab.codes import MotionState
from botlab.types import Pose2D, wrap_angle


@dataclass(frozen=True)
class UmbmarkConfig:
    """How the square is driven.

    Attributes:
        runs: Runs per direction (Borenstein & Feng use 5).
        side_m: Side L of the square, m.
        forward_speed_m_s: Cruise speed of the legs, m/s (0 = the motion controller's default).
        turn_speed_rad_s: Cruise rate of the turns, rad/s (0 = default).
        settle_s: Time at rest before a run and after its last motion, s.
        motion_timeout_s: A motion command not done after this long fails the run, s.
        wheels_only: Turn gyrodometry off during the runs (restored after).
    """

    runs: int = 5
    side_m: float = 1.0
    forward_speed_m_s: float = 0.0
    turn_speed_rad_s: float = 0.0
    settle_s: float = 0.5
    motion_timeout_s: float = 30.0
    wheels_only: bool = True


def drive_square(
    bot: FakeBot, direction: Direction, start: Pose2D, config: UmbmarkConfig
) -> SquareRun:
    """Put the bot at `start`, drive one square, return the run (positions in the start frame).

    Raises:
        CalibrationError: when a motion command does not finish or the robot touches a wall.
    """
    bot.plant.teleport(start)
    bot.advance(config.settle_s)
    bot.reset_odometry(Pose2D(t=bot.t))
    origin = bot.true_pose
    collisions = bot.collisions
    turn = math.copysign(0.5 * math.pi, 1.0 if direction == "ccw" else -1.0)
    for _ in range(4):
        _motion(bot, "forward", config.side_m, config.forward_speed_m_s, config)
        _motion(bot, "turn", turn, config.turn_speed_rad_s, config)
    bot.advance(config.settle_s)
    if bot.collisions != collisions:
        raise CalibrationError(f"the {direction} square touched a wall: clear the floor")
    true_x, true_y = _in_frame(origin, bot.true_pose)
    odo = bot.odometry_pose
    turned = wrap_angle(bot.true_pose.theta - origin.theta)
    return SquareRun(direction, true_x, true_y, odo.x, odo.y, turned, odo.theta)


def measure_umbmark(
    bot: FakeBot, config: UmbmarkConfig | None = None, start: Pose2D | None = None
) -> list[SquareRun]:
    """`config.runs` CW then `config.runs` CCW squares from `start` (default the world's start)."""
    cfg = config or UmbmarkConfig()
    if cfg.runs < 1:
        raise CalibrationError(f"runs must be ≥ 1, got {cfg.runs}")
    starts = square_starts(start or bot.world.start, cfg.side_m)
    gyrodometry = bot.onboard.odometry.config.gyrodometry
    if cfg.wheels_only:
        bot.configure_odometry(gyrodometry=False)
    try:
        return [
            drive_square(bot, direction, starts[direction], cfg)
            for direction in ("cw", "ccw")
            for _ in range(cfg.runs)
        ]
    finally:
        bot.configure_odometry(gyrodometry=gyrodometry)


def run_umbmark(
    bot: FakeBot,
    *,
    runs: int = 5,
    side_m: float = 1.0,
    config: UmbmarkConfig | None = None,
    start: Pose2D | None = None,
) -> CalibrationResult:
    """Drive UMBmark and compute new factors relative to those in force (the bot is unchanged).

    `runs` and `side_m` override the fields of `config`. Apply the result with
    `apply_calibration`.
    """
    cfg = config or UmbmarkConfig()
    cfg = UmbmarkConfig(
        runs=runs,
        side_m=side_m,
        forward_speed_m_s=cfg.forward_speed_m_s,
        turn_speed_rad_s=cfg.turn_speed_rad_s,
        settle_s=cfg.settle_s,
        motion_timeout_s=cfg.motion_timeout_s,
        wheels_only=cfg.wheels_only,
    )
    odo = bot.onboard.odometry.config
    return calibrate(
        measure_umbmark(bot, cfg, start),
        side_m=side_m,
        c_left=odo.c_left,
        c_right=odo.c_right,
        track_m=odo.track_m,
    )


def apply_calibration(bot: FakeBot, result: CalibrationResult) -> None:
    """Put the result's c_L, c_R and track into the bot's odometry (as ODOMETRY_CONFIG would)."""
    bot.configure_odometry(c_left=result.c_left, c_right=result.c_right, track_m=result.track_m)


def benchmark(
    bot: FakeBot, config: UmbmarkConfig | None = None, start: Pose2D | None = None
) -> UmbmarkErrors:
    """The UMBmark return-error statistics with the factors in force (the bot is unchanged)."""
    return umbmark_errors(measure_umbmark(bot, config, start))


def _motion(bot: FakeBot, kind: str, amount: float, speed: float, cfg: UmbmarkConfig) -> None:
    bot.command_motion(kind, amount, speed)
    bot.run_motion(cfg.motion_timeout_s)
    state = bot.motion_status.state
    if state != MotionState.DONE:
        bot.stop()
        raise CalibrationError(f"motion {kind} {amount:.3f} ended {state.name}, not DONE")


def _in_frame(origin: Pose2D, pose: Pose2D) -> tuple[float, float]:
    c, s = math.cos(origin.theta), math.sin(origin.theta)
    dx, dy = pose.x - origin.x, pose.y - origin.y
    return c * dx + s * dy, -s * dx + c * dy
