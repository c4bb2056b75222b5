"""A time-ordered series of poses with interpolation (odometry or ground truth at scan times)."""

from __future__ import annotations

import bisect
import math

from botlab.types import Pose2D, wrap_angle


class PoseTimeline:
    """Poses in increasing time; `at(t)` interpolates x, y linearly and theta on the circle.

    Args:
        max_gap_s: `at` refuses to interpolate across a gap longer than this, s.
        max_extrapolation_s: `at` returns the end pose for t up to this far past either end, s.
        max_length: Oldest poses are forgotten beyond this many.
    """

    def __init__(
        self, *, max_gap_s: float = 1.0, max_extrapolation_s: float = 0.1, max_length: int = 0
    ) -> None:
        self._t: list[float] = []
        self._poses: list[Pose2D] = []
        self.max_gap_s = max_gap_s
        self.max_extrapolation_s = max_extrapolation_s
        self.max_length = max_length
        self.rejected = 0

    def __len__(self) -> int:
        return len(self._poses)

    @property
    def last(self) -> Pose2D | None:
        return self._poses[-1] if self._poses else None

    def poses(self) -> list[Pose2D]:
        """Every pose, oldest first."""
        return list(self._poses)

    def clear(self) -> None:
        self._t.clear()
        self._poses.clear()

    def append(self, pose: Pose2D) -> bool:
        """Add a pose; a non-finite one, or one not later than the last, is rejected (counted)."""
        finite = all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta, pose.t))
        if not finite or (self._t and pose.t <= self._t[-1]):
            self.rejected += 1
            return False
        self._t.append(pose.t)
        self._poses.append(pose)
        if self.max_length and len(self._t) > self.max_length:
            drop = len(self._t) - self.max_length
            del self._t[:drop]
            del self._poses[:drop]
        return True

    def at(self, t_s: float) -> Pose2D | None:
        """The pose at `t_s`, or None when `t_s` is outside the data or inside a long gap."""
        if not self._t:
            return None
        i = bisect.bisect_left(self._t, t_s)
        if i == 0:
            first = self._poses[0]
            ok = self._t[0] - t_s <= self.max_extrapolation_s
            return Pose2D(first.x, first.y, first.theta, t_s) if ok else None
        if i == len(self._t):
            last = self._poses[-1]
            ok = t_s - self._t[-1] <= self.max_extrapolation_s
            return Pose2D(last.x, last.y, last.theta, t_s) if ok else None
        a, b = self._poses[i - 1], self._poses[i]
        span = b.t - a.t
        if span > self.max_gap_s:
            return None
        f = (t_s - a.t) / span
        theta = wrap_angle(a.theta + f * wrap_angle(b.theta - a.theta))
        return Pose2D(a.x + f * (b.x - a.x), a.y + f * (b.y - a.y), theta, t_s)
