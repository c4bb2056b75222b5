"""UMBmark on a bot through a `SquareDriver` (`bot.calibration.node` is the one on LCM).

Each run: the bot drives an L × L square with its own motion commands; the odometry's end
position (and heading change) is taken in the frame of the pose it had when the run began (no
odometry reset is needed); the true end position is either typed in by the user (measured on
the floor) or, for the fake bot, taken from its ground truth the same way, with the heading.
Gyrodometry is off during the runs (wheels only: UMBmark calibrates the wheels) and the setting
in force before is restored.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

from bot.calibration.umbmark import CalibrationError, Direction, SquareRun
from botlab.messages import OdometryStatus
from botlab.types import Pose2D, wrap_angle

DIRECTIONS: tuple[Direction, Direction] = ("cw", "ccw")


class SquareDriver(Protocol):
    """What the procedure needs from a bot."""

    def settings(self) -> OdometryStatus:
        """The odometry settings in force (c_L, c_R, track, gyrodometry)."""
        ...

    def set_gyrodometry(self, enabled: bool) -> None:
        """Gyrodometry on or off (other settings kept), once it is in force."""
        ...

    def truth(self) -> Pose2D:
        """The true pose (the sim's ground truth; a real bot has none)."""
        ...

    def square(self, direction: Direction, side_m: float) -> tuple[Pose2D, Pose2D]:
        """Drive one square; (odometry at the start, odometry at the end), odometry frame."""
        ...


def relative_xy(origin: Pose2D, pose: Pose2D) -> tuple[float, float]:
    """(x, y) of `pose` in the frame of `origin`, m."""
    rel = pose.relative_to(origin)
    return rel.x, rel.y


def parse_xy(text: str) -> tuple[float, float]:
    """Two numbers "x y" or "x, y" (m), finite.

    Raises:
        CalibrationError: on anything else.
    """
    parts = text.replace(",", " ").split()
    try:
        if len(parts) != 2:
            raise ValueError("want two numbers")
        x, y = float(parts[0]), float(parts[1])
        if not (math.isfinite(x) and math.isfinite(y)):
            raise ValueError("not finite")
    except ValueError as exc:
        raise CalibrationError(f"{text!r}: {exc} (x y in metres)") from exc
    return x, y


def measure_runs(
    driver: SquareDriver,
    *,
    runs: int,
    side_m: float,
    ask: Callable[[str], str] | None,
    wheels_only: bool = True,
    place: Callable[[Direction, int], None] | None = None,
    on_run: Callable[[SquareRun], None] | None = None,
) -> list[SquareRun]:
    """`runs` CW then `runs` CCW squares on the bot; true ends typed in (`ask`) or ground truth.

    With `ask` (a real bot), before each run the user is asked to put the robot on its start
    mark, and after it to type the measured end "x y" (m, start frame). With `ask=None` (the fake
    bot) the true end and heading come from `driver.truth()`, and each run starts where the last
    ended unless `place(direction, k)` puts the robot on its mark first (k: the run's index in
    its direction). `on_run` gets each run when it is done.
    """
    if runs < 1:
        raise CalibrationError(f"runs must be ≥ 1, got {runs}")
    before = driver.settings()
    if wheels_only and before.gyrodometry_enabled:
        driver.set_gyrodometry(False)
    result = []
    try:
        for direction in DIRECTIONS:
            for k in range(runs):
                label = f"{direction.upper()} run {k + 1}/{runs}"
                if place is not None and ask is None:
                    place(direction, k)
                result.append(_one_run(driver, direction, side_m, label, ask))
                if on_run is not None:
                    on_run(result[-1])
    finally:
        if wheels_only and before.gyrodometry_enabled:
            driver.set_gyrodometry(True)
    return result


def _one_run(
    driver: SquareDriver,
    direction: Direction,
    side_m: float,
    label: str,
    ask: Callable[[str], str] | None,
) -> SquareRun:
    if ask is not None:
        side = "left" if direction == "ccw" else "right"
        ask(
            f"{label}: put the robot on the {direction.upper()} start mark (the square lies to "
            f"its {side}), then press Enter "
        )
    true_start = driver.truth() if ask is None else None
    odo_start, odo_end = driver.square(direction, side_m)
    odo_x, odo_y = relative_xy(odo_start, odo_end)
    odo_theta = wrap_angle(odo_end.theta - odo_start.theta)
    if true_start is not None:
        true_end = driver.truth()
        true_x, true_y = relative_xy(true_start, true_end)
        true_theta: float | None = wrap_angle(true_end.theta - true_start.theta)
    else:
        assert ask is not None
        true_x, true_y = _ask_xy(ask, f"{label}: measured end x y, m (x forward, y left): ")
        true_theta = None
    return SquareRun(direction, true_x, true_y, odo_x, odo_y, true_theta, odo_theta)


def _ask_xy(ask: Callable[[str], str], prompt: str) -> tuple[float, float]:
    """Ask until the answer parses (EOF from `ask` ends it)."""
    while True:
        try:
            return parse_xy(ask(prompt))
        except CalibrationError as exc:
            prompt = f"{exc}; again: "
