"""UMBmark on a bot over LCM (a real MaeBot running `bot/`, or `botlab sim`): the adapter.

The bot drives each square with its own motion commands (MOTION_CMD, completion seen on
MOTION_STATUS); the odometry's end position comes from MBOT_ODOMETRY, expressed in the frame of
the pose it had when the run began (no odometry reset is needed); the true end position is either
typed in by the user (measured on the floor) or, for the fake bot, taken from TRUE_POSE the same
way. During the runs gyrodometry is turned off on ODOMETRY_CONFIG and the setting in force
before is restored afterwards; the factors in force are read from ODOMETRY_STATUS.

This module is an adapter: LCM is imported only inside the functions that use it, so importing
it (as the purity test does) loads no transport.
"""

from __future__ import annotations

import math
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

from bot.calibration import CalibrationError, Direction, SquareRun
from botlab import codec
from botlab.types import Pose2D

if TYPE_CHECKING:
    from botlab.bus import Bus

DIRECTIONS: tuple[Direction, Direction] = ("cw", "ccw")
T = TypeVar("T")


@dataclass(frozen=True)
class OdometrySettings:
    """What ODOMETRY_STATUS says is in force.

    Attributes:
        c_left: Left factor.
        c_right: Right factor.
        track_m: Track, m.
        gyrodometry: Gyrodometry enabled.
    """

    c_left: float
    c_right: float
    track_m: float
    gyrodometry: bool


class BusSquareDriver:
    """Drives UMBmark squares on the bot at the other end of `bus` (started by this class).

    Args:
        bus: An open bus; this driver subscribes and starts its background thread.
        timeout_s: Wall time a motion command or a status may take, s.
        settle_s: Wall time at rest after a square before its end is read, s.
    """

    def __init__(self, bus: Bus, *, timeout_s: float = 60.0, settle_s: float = 0.5) -> None:
        from botlab import channels as ch
        from lcmtypes import motion_status_t, odometry_status_t, pose2D_t

        self.bus = bus
        self.timeout_s = timeout_s
        self.settle_s = settle_s
        self._lock = threading.Lock()
        self._odometry: Pose2D | None = None
        self._truth: Pose2D | None = None
        self._status: dict[int, int] = {}
        self._settings: OdometrySettings | None = None
        self._next_id = random.randrange(1 << 20) * 64
        bus.subscribe(ch.MBOT_ODOMETRY, pose2D_t, self._on_odometry)
        bus.subscribe(ch.TRUE_POSE, pose2D_t, self._on_truth)
        bus.subscribe(ch.MOTION_STATUS, motion_status_t, self._on_status)
        bus.subscribe(ch.ODOMETRY_STATUS, odometry_status_t, self._on_settings)
        bus.start()

    # -- what the bot reports --------------------------------------------------------------
    def _on_odometry(self, msg: Any) -> None:
        from botlab.codec import pose_from_lcm

        self._odometry = pose_from_lcm(msg)

    def _on_truth(self, msg: Any) -> None:
        from botlab.codec import pose_from_lcm

        self._truth = pose_from_lcm(msg)

    def _on_status(self, msg: Any) -> None:
        with self._lock:
            self._status[int(msg.id)] = int(msg.state)

    def _on_settings(self, msg: Any) -> None:
        self._settings = OdometrySettings(
            float(msg.c_left), float(msg.c_right), float(msg.track_m), bool(msg.gyrodometry_enabled)
        )

    def odometry(self) -> Pose2D:
        return self._wait_for(lambda: self._odometry, "MBOT_ODOMETRY")

    def truth(self) -> Pose2D:
        return self._wait_for(lambda: self._truth, "TRUE_POSE")

    def settings(self) -> OdometrySettings:
        return self._wait_for(lambda: self._settings, "ODOMETRY_STATUS")

    # -- commands ------------------------------------------------------------------------------
    def set_gyrodometry(self, enabled: bool) -> None:
        """Gyrodometry on/off (ODOMETRY_CONFIG, other settings kept); waits until in force."""
        from botlab import channels as ch
        from lcmtypes import odometry_config_t

        msg = odometry_config_t()
        msg.gyrodometry_enabled = enabled
        self._send_until(
            ch.ODOMETRY_CONFIG,
            msg,
            lambda: self._settings is not None and self._settings.gyrodometry == enabled,
            "gyrodometry setting in ODOMETRY_STATUS",
        )

    def motion(self, kind: int, amount: float, speed: float = 0.0) -> None:
        """One motion command (motion_cmd_t.FORWARD/TURN), to completion.

        Raises:
            CalibrationError: when the bot aborts it or does not finish in time.
        """
        from botlab import channels as ch
        from botlab.codes import MotionKind
        from botlab.messages import MotionCommand
        from lcmtypes import motion_status_t

        self._next_id += 1
        cmd_id = self._next_id
        cmd = MotionCommand.of(MotionKind(kind), amount, speed=speed, id=cmd_id)
        msg = codec.MOTION_CMD.to_lcm(cmd)
        # Resent only until the bot shows the id: a resend would restart the motion.
        self._send_until(ch.MOTION_CMD, msg, lambda: cmd_id in self._status, f"motion {cmd_id}")
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            state = self._status.get(cmd_id)
            if state == motion_status_t.DONE:
                return
            if state == motion_status_t.ABORTED:
                raise CalibrationError(f"the bot aborted motion {cmd_id} (kind {kind})")
            time.sleep(0.01)
        raise CalibrationError(f"motion {cmd_id} not done after {self.timeout_s} s")

    def square(
        self, direction: Direction, side_m: float, *, speed_m_s: float = 0.0
    ) -> tuple[Pose2D, Pose2D]:
        """Drive one square; (odometry at the start, odometry at the end), odometry frame."""
        from lcmtypes import motion_cmd_t

        start = self.odometry()
        turn = math.copysign(0.5 * math.pi, 1.0 if direction == "ccw" else -1.0)
        for _ in range(4):
            self.motion(motion_cmd_t.FORWARD, side_m, speed_m_s)
            self.motion(motion_cmd_t.TURN, turn)
        time.sleep(self.settle_s)
        return start, self.odometry()

    def _send_until(self, channel: str, msg: Any, done: Callable[[], bool], what: str) -> None:
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            msg.utime = int(time.time() * 1e6)
            self.bus.publish(channel, msg)
            resend = time.monotonic() + 1.0
            while time.monotonic() < min(resend, deadline):
                if done():
                    return
                time.sleep(0.01)
        raise CalibrationError(f"no {what} from the bot after {self.timeout_s} s")

    def _wait_for(self, get: Callable[[], T | None], channel: str) -> T:
        deadline = time.monotonic() + self.timeout_s
        while (value := get()) is None:
            if time.monotonic() > deadline:
                raise CalibrationError(f"nothing on {channel} after {self.timeout_s} s")
            time.sleep(0.01)
        return value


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


def measure_over_bus(
    driver: BusSquareDriver,
    *,
    runs: int,
    side_m: float,
    ask: Callable[[str], str] | None,
    wheels_only: bool = True,
) -> list[SquareRun]:
    """`runs` CW then `runs` CCW squares on the bot; true ends typed in (`ask`) or TRUE_POSE.

    With `ask` (a real bot), before each run the user is asked to put the robot on its start
    mark, and after it to type the measured end "x y" (m, start frame). With `ask=None` (the fake
    bot) each run starts where the last ended and its true end comes from TRUE_POSE.
    """
    if runs < 1:
        raise CalibrationError(f"runs must be ≥ 1, got {runs}")
    before = driver.settings()
    if wheels_only and before.gyrodometry:
        driver.set_gyrodometry(False)
    result = []
    try:
        for direction in DIRECTIONS:
            for k in range(runs):
                label = f"{direction.upper()} run {k + 1}/{runs}"
                result.append(_one_run(driver, direction, side_m, label, ask))
    finally:
        if wheels_only and before.gyrodometry:
            driver.set_gyrodometry(True)
    return result


def _one_run(
    driver: BusSquareDriver,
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
    if true_start is not None:
        true_x, true_y = relative_xy(true_start, driver.truth())
    else:
        assert ask is not None
        true_x, true_y = _ask_xy(ask, f"{label}: measured end x y, m (x forward, y left): ")
    return SquareRun(direction, true_x, true_y, odo_x, odo_y)


def _ask_xy(ask: Callable[[str], str], prompt: str) -> tuple[float, float]:
    """Ask until the answer parses (EOF from `ask` ends it)."""
    while True:
        try:
            return parse_xy(ask(prompt))
        except CalibrationError as exc:
            prompt = f"{exc}; again: "
