"""UMBmark on a bot over LCM (a real MaeBot running `bot/`, or `botlab sim`): the adapter.

`BusSquareDriver` is the `bot.calibration.procedure.SquareDriver` of a bot on the bus: it drives
each square with the bot's own motion commands (MOTION_CMD, completion seen on MOTION_STATUS),
reads the odometry on MBOT_ODOMETRY and the sim's ground truth on TRUE_POSE, switches
gyrodometry and sets calibration factors on ODOMETRY_CONFIG, each resent until ODOMETRY_STATUS
shows it in force.
"""

from __future__ import annotations

import math
import random
import threading
import time
from collections.abc import Callable
from dataclasses import replace
from typing import Any, TypeVar

from bot.calibration.umbmark import CalibrationError, Direction
from botlab import channels as ch
from botlab import codec
from botlab.bus import Bus
from botlab.codes import MotionKind, MotionState
from botlab.messages import MotionCommand, MotionStatus, OdometryCalibration, OdometryStatus
from botlab.types import Pose2D

T = TypeVar("T")

RESEND_S = 1.0
"""A command not yet seen in force is sent again after this long, wall s."""


class BusSquareDriver:
    """Drives UMBmark squares on the bot at the other end of `bus` (started by this class).

    Args:
        bus: An open bus; this driver subscribes and starts its background thread.
        timeout_s: Wall time a motion command or a status may take, s.
        settle_s: Wall time at rest after a square before its end is read, s.
    """

    def __init__(self, bus: Bus, *, timeout_s: float = 60.0, settle_s: float = 0.5) -> None:
        self.bus = bus
        self.timeout_s = timeout_s
        self.settle_s = settle_s
        self._lock = threading.Lock()
        self._odometry: Pose2D | None = None
        self._truth: Pose2D | None = None
        self._status: dict[int, MotionState] = {}
        self._settings: OdometryStatus | None = None
        self._next_id = random.randrange(1 << 20) * 64
        bus.subscribe(ch.MBOT_ODOMETRY, codec.POSE, self._on_odometry)
        bus.subscribe(ch.TRUE_POSE, codec.POSE, self._on_truth)
        bus.subscribe(ch.MOTION_STATUS, codec.MOTION_STATUS, self._on_status)
        bus.subscribe(ch.ODOMETRY_STATUS, codec.ODOMETRY_STATUS, self._on_settings)
        bus.start()

    # -- what the bot reports --------------------------------------------------------------
    def _on_odometry(self, pose: Pose2D) -> None:
        self._odometry = pose

    def _on_truth(self, pose: Pose2D) -> None:
        self._truth = pose

    def _on_status(self, status: MotionStatus) -> None:
        with self._lock:
            self._status[status.id] = status.state

    def _on_settings(self, status: OdometryStatus) -> None:
        self._settings = status

    def odometry(self) -> Pose2D:
        return self._wait_for(lambda: self._odometry, "MBOT_ODOMETRY")

    def truth(self) -> Pose2D:
        return self._wait_for(lambda: self._truth, "TRUE_POSE")

    def settings(self) -> OdometryStatus:
        return self._wait_for(lambda: self._settings, "ODOMETRY_STATUS")

    # -- commands ------------------------------------------------------------------------------
    def set_gyrodometry(self, enabled: bool) -> None:
        """Gyrodometry on/off (ODOMETRY_CONFIG, other settings kept); waits until in force."""
        self._send_until(
            ch.ODOMETRY_CONFIG,
            codec.ODOMETRY_CALIBRATION,
            OdometryCalibration(gyrodometry_enabled=enabled),
            lambda: self._settings is not None and self._settings.gyrodometry_enabled == enabled,
            "gyrodometry setting in ODOMETRY_STATUS",
        )

    def set_factors(
        self, c_left: float, c_right: float, track_m: float, *, resend_s: float = 0.5
    ) -> None:
        """New c_L, c_R and track (gyrodometry enabled); waits until ODOMETRY_STATUS shows them.

        Raises:
            CalibrationError: when no ODOMETRY_STATUS shows them within `timeout_s`.
        """
        factors = (c_left, c_right, track_m)
        self._send_until(
            ch.ODOMETRY_CONFIG,
            codec.ODOMETRY_CALIBRATION,
            OdometryCalibration(c_left, c_right, track_m, gyrodometry_enabled=True),
            lambda: self._settings is not None and _in_force(self._settings, factors),
            "ODOMETRY_STATUS with the new factors",
            resend_s=resend_s,
        )

    def motion(self, kind: MotionKind, amount: float, speed: float = 0.0) -> None:
        """One motion command (FORWARD m or TURN rad), to completion.

        Raises:
            CalibrationError: when the bot aborts it or does not finish in time.
        """
        self._next_id += 1
        cmd_id = self._next_id
        cmd = MotionCommand.of(kind, amount, speed=speed, id=cmd_id)
        # Resent only until the bot shows the id: a resend would restart the motion.
        self._send_until(
            ch.MOTION_CMD, codec.MOTION_CMD, cmd, lambda: cmd_id in self._status, f"motion {cmd_id}"
        )
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            state = self._status.get(cmd_id)
            if state == MotionState.DONE:
                return
            if state == MotionState.ABORTED:
                raise CalibrationError(f"the bot aborted motion {cmd_id} ({kind.name})")
            time.sleep(0.01)
        raise CalibrationError(f"motion {cmd_id} not done after {self.timeout_s} s")

    def square(
        self, direction: Direction, side_m: float, *, speed_m_s: float = 0.0
    ) -> tuple[Pose2D, Pose2D]:
        """Drive one square; (odometry at the start, odometry at the end), odometry frame."""
        start = self.odometry()
        turn = math.copysign(0.5 * math.pi, 1.0 if direction == "ccw" else -1.0)
        for _ in range(4):
            self.motion(MotionKind.FORWARD, side_m, speed_m_s)
            self.motion(MotionKind.TURN, turn)
        time.sleep(self.settle_s)
        return start, self.odometry()

    def _send_until(
        self,
        channel: str,
        message_codec: codec.Codec[Any],
        value: Any,
        done: Callable[[], bool],
        what: str,
        *,
        resend_s: float = RESEND_S,
    ) -> None:
        """Send `value` (stamped with the wall clock) every `resend_s` until `done()`."""
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            self.bus.send(channel, message_codec, replace(value, t=time.time()))
            resend = time.monotonic() + resend_s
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


def _in_force(status: OdometryStatus, factors: tuple[float, float, float]) -> bool:
    """The status's (c_L, c_R, track) equal `factors` (to float32 precision)."""
    got = (status.c_left, status.c_right, status.track_m)
    return all(math.isclose(g, w, rel_tol=1e-5) for g, w in zip(got, factors, strict=True))
