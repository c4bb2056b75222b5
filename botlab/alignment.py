"""Simulator ground truth shown in the map frame.

TRUE_POSE is in the simulator's world frame; SLAM's map frame (and the odometry frame) start
wherever the robot booted. The transform between them is fixed the first time a map-frame pose
and a true pose carry (nearly) the same time stamp: SLAM's pose when there is one, since SLAM
defines the map frame, else odometry's. Pure: poses in, poses out.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

from botlab.types import Pose2D

ReferenceSource = Literal["slam", "odometry"]
RANK: dict[ReferenceSource, int] = {"odometry": 1, "slam": 2}


@dataclass
class TruthAlignment:
    """Maps world-frame truth into the map frame.

    Attributes:
        max_gap_s: Largest time difference between a reference pose and a true pose that may
            be paired, s.
        map_from_world: The transform in force (None: not yet aligned; truth passes unchanged).
        source: What the transform was fixed from.
    """

    max_gap_s: float = 0.03
    map_from_world: Pose2D | None = None
    source: ReferenceSource | None = None
    _truth: list[Pose2D] = field(default_factory=list)

    def on_truth(self, truth: Pose2D) -> Pose2D:
        """Remember a true pose and return it in the map frame."""
        self._truth = [*self._truth[-49:], truth]
        if self.map_from_world is None:
            return truth
        aligned = self.map_from_world.compose(truth)
        return Pose2D(aligned.x, aligned.y, aligned.theta, truth.t)

    def on_reference(self, pose: Pose2D, source: ReferenceSource) -> bool:
        """Offer a map-frame pose; True when it fixed a (better) transform."""
        if self.source is not None and RANK[source] <= RANK[self.source]:
            return False
        nearest = min(self._truth, key=lambda p: abs(p.t - pose.t), default=None)
        if nearest is None or abs(nearest.t - pose.t) > self.max_gap_s:
            return False
        self.map_from_world = pose.compose(nearest.inverse())
        self.source = source
        return True

    def reset(self) -> None:
        """Forget the transform (the map frame was reset)."""
        self.map_from_world, self.source = None, None
