"""The front end's motion model where there is no odometry: constant velocity, and a search
window sized from how wrong that prediction has been lately.

Without wheel odometry the front end predicts each scan's pose by repeating the last scan's
motion (constant velocity, per scan: a keyframe log's scans are a metre apart whatever their
time stamps say). How good that is depends on the log: at 8 Hz the robot's motion changes by
millimetres between scans, in a log of keyframes a metre and half a radian apart it changes by
as much as the motion itself. So the window searched around the prediction is not fixed: it is
the largest residual (matched pose against predicted, in the robot frame) of the last
`residual_scans` matches, times `gain`, plus a margin, within bounds; with no residual yet (the
first scans) it is the widest (Cartographer's real-time correlative matcher with its window
set from the data instead of by hand).

Pure: dataclasses in and out.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

from botlab.types import Pose2D
from server.slam.matcher import Window


@dataclass(frozen=True)
class MotionModelConfig:
    """Bounds of the motion model's window.

    Attributes:
        residual_scans: The window follows the residuals of this many last matches.
        gain: The window is this many times the largest of them ...
        margin_m: ... plus this, m ...
        margin_rad: ... and this in heading, rad ...
        max_m: ... at most this (also the window before `residual_scans` residuals are
            known, with any heading), m ...
        max_rad: ... and this in heading, rad (a corridor matched the wrong way round is
            π off).
    """

    residual_scans: int = 10
    gain: float = 1.5
    margin_m: float = 0.1
    margin_rad: float = 0.1
    max_m: float = 2.0
    max_rad: float = 2.0


class MotionModel:
    """Constant velocity (the last scan's motion repeated) and a window from its residuals."""

    def __init__(self, config: MotionModelConfig) -> None:
        self.config = config
        self.velocity = Pose2D()
        self._residuals: deque[tuple[float, float]] = deque(maxlen=max(1, config.residual_scans))

    def predict(self, last: Pose2D, t_s: float) -> Pose2D:
        """The pose after `last` (local frame) with the last motion repeated, at `t_s`."""
        ahead = last.compose(self.velocity)
        return Pose2D(ahead.x, ahead.y, ahead.theta, t_s)

    def window(self) -> Window:
        """The search window around the prediction."""
        c = self.config
        if len(self._residuals) < self._residuals.maxlen:  # type: ignore[operator]
            return Window(c.max_m, math.pi)  # no idea yet how good the prediction is
        xy = max(r for r, _ in self._residuals)
        th = max(r for _, r in self._residuals)
        return Window(
            min(c.max_m, c.gain * xy + c.margin_m), min(c.max_rad, c.gain * th + c.margin_rad)
        )

    def observe(self, last: Pose2D, predicted: Pose2D, matched: Pose2D | None) -> None:
        """After a scan: `matched` its pose found by scan matching (None: not matched, the
        prediction kept), `predicted` the prediction, `last` the scan before's pose."""
        pose = predicted if matched is None else matched
        self.velocity = pose.relative_to(last)
        if matched is not None:
            miss = matched.relative_to(predicted)
            self._residuals.append((math.hypot(miss.x, miss.y), abs(miss.theta)))

    def widest(self) -> None:
        """Forget the residuals: the next window is the widest (after the track was lost)."""
        self._residuals.clear()
