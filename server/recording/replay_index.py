"""The pose side of a recording's state at any moment, computed once per recording.

What the live server keeps from the pose channels (MBOT_ODOMETRY, SLAM_POSE, TRUE_POSE) depends
on their whole history: each trajectory is decimated point after point (`server.station.state.
Trajectory`), and ground truth is aligned to the map frame by the first map-frame pose that
meets a true pose in time (`botlab.alignment.TruthAlignment`; a better alignment clears the
truth trajectory). Both are causal, so one pass over the recording in receive-time order, doing
exactly what the intake does (`server.station.intake`), gives every moment at once: the
trajectory kept up to t is the prefix of the kept points received by t (after the last clear),
the latest pose is a look-up, and the alignment in force at t is the last one fixed before it.
A seek is then a binary search, however long the recording.

Pure: arrays in (`Timeline.trajectory_arrays`), dataclasses out; no LCM, no clock.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from botlab.alignment import TruthAlignment
from botlab.types import FloatArray, Pose2D
from server.station.state import Trajectory
from server.wire.protocol import POSE_CHANNELS, POSE_SOURCES, PoseSource, TrajectoryPoint

TRUTH_BUFFER = 50
"""True poses a `TruthAlignment` remembers (its pairing window)."""
BEST_ORDER: tuple[PoseSource, ...] = ("slam", "odometry", "truth")
"""Which pose the server shows as the robot's (`GroundState.best_pose`)."""

TimedArrays = dict[str, tuple[npt.NDArray[np.int64], FloatArray]]


@dataclass(frozen=True)
class Decimation:
    """How trajectories are kept (the `Settings.trajectory_*` fields).

    Attributes:
        min_step_m: A point is kept when the pose moved this far, m ...
        min_turn_rad: ... or turned this much, rad ...
        max_gap_s: ... or this much time passed, s.
        max_points: Points kept per source (the newest).
    """

    min_step_m: float = 0.02
    min_turn_rad: float = 0.05
    max_gap_s: float = 1.0
    max_points: int = 20_000


@dataclass(frozen=True)
class PosesAt:
    """The pose side of the state at one moment.

    Attributes:
        poses: The latest pose per source (truth in the map frame).
        trajectories: The kept points per source, oldest first.
        alignment: The truth alignment in force, with the true poses it would pair next.
    """

    poses: dict[PoseSource, Pose2D]
    trajectories: dict[PoseSource, list[TrajectoryPoint]]
    alignment: TruthAlignment


@dataclass
class _Source:
    """One pose source through the whole recording."""

    all_us: list[int] = field(default_factory=list)
    all_rows: list[TrajectoryPoint] = field(default_factory=list)
    kept_us: list[int] = field(default_factory=list)
    kept_rows: list[TrajectoryPoint] = field(default_factory=list)


@dataclass(frozen=True)
class _AlignmentChange:
    receive_us: int
    map_from_world: Pose2D | None
    source: str | None


class PoseHistory:
    """Every moment's poses, trajectories and truth alignment of one recording.

    Args:
        arrays: Per pose channel, receive times (N,) µs and (N, 4) rows (message time s, x m,
            y m, theta rad) in receive-time order (`Timeline.trajectory_arrays()`).
        decimation: How the server keeps trajectories.
    """

    def __init__(self, arrays: TimedArrays, decimation: Decimation | None = None) -> None:
        self.decimation = decimation or Decimation()
        self.rejected = 0
        """Poses with a non-finite value (the intake drops them too)."""
        self._sources = {source: _Source() for source in POSE_SOURCES}
        self._truth_clears: list[tuple[int, int]] = []
        self._alignments: list[_AlignmentChange] = []
        self._raw_truth_us: list[int] = []
        self._raw_truth: list[Pose2D] = []
        self._run(arrays)
        self._all_us = {s: np.asarray(v.all_us, dtype=np.int64) for s, v in self._sources.items()}
        self._kept_us = {s: np.asarray(v.kept_us, dtype=np.int64) for s, v in self._sources.items()}
        self._raw_truth_us_array = np.asarray(self._raw_truth_us, dtype=np.int64)

    def _run(self, arrays: TimedArrays) -> None:
        d = self.decimation
        trajectories = {
            s: Trajectory(deque(maxlen=2), d.min_step_m, d.min_turn_rad, d.max_gap_s)
            for s in POSE_SOURCES
        }
        alignment = TruthAlignment()
        for receive_us, source, row in _merged(arrays):
            pose = Pose2D(row[1], row[2], row[3], row[0])
            if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)):
                self.rejected += 1
                continue
            if source == "truth":
                self._raw_truth_us.append(receive_us)
                self._raw_truth.append(pose)
                pose = alignment.on_truth(pose)
            elif alignment.on_reference(pose, source):  # type: ignore[arg-type]
                trajectories["truth"].points.clear()
                self._truth_clears.append((receive_us, len(self._sources["truth"].kept_us)))
                self._alignments.append(
                    _AlignmentChange(receive_us, alignment.map_from_world, alignment.source)
                )
            entry = self._sources[source]
            point = (pose.t, pose.x, pose.y, pose.theta)
            entry.all_us.append(receive_us)
            entry.all_rows.append(point)
            if trajectories[source].add(pose):
                entry.kept_us.append(receive_us)
                entry.kept_rows.append(point)

    def at(self, t_us: int) -> PosesAt:
        """The pose side of the state once everything received by `t_us` (µs, log time) is in."""
        poses: dict[PoseSource, Pose2D] = {}
        trajectories: dict[PoseSource, list[TrajectoryPoint]] = {}
        for source, entry in self._sources.items():
            n = int(np.searchsorted(self._all_us[source], t_us, side="right"))
            if n:
                t, x, y, theta = entry.all_rows[n - 1]
                poses[source] = Pose2D(x, y, theta, t)
            k = int(np.searchsorted(self._kept_us[source], t_us, side="right"))
            start = self._truth_start(t_us) if source == "truth" else 0
            trajectories[source] = entry.kept_rows[max(start, k - self.decimation.max_points) : k]
        return PosesAt(poses, trajectories, self._alignment_at(t_us))

    def best_at(self, t_us: int) -> Pose2D | None:
        """The pose the server showed as the robot's at `t_us` (SLAM, else odometry, else
        truth): what a scan received then is drawn at."""
        for source in BEST_ORDER:
            n = int(np.searchsorted(self._all_us[source], t_us, side="right"))
            if n:
                t, x, y, theta = self._sources[source].all_rows[n - 1]
                return Pose2D(x, y, theta, t)
        return None

    def _truth_start(self, t_us: int) -> int:
        start = 0
        for receive_us, index in self._truth_clears:
            if receive_us > t_us:
                break
            start = index
        return start

    def _alignment_at(self, t_us: int) -> TruthAlignment:
        change = next((c for c in reversed(self._alignments) if c.receive_us <= t_us), None)
        n = int(np.searchsorted(self._raw_truth_us_array, t_us, side="right"))
        buffer = self._raw_truth[max(0, n - TRUTH_BUFFER) : n]
        if change is None:
            return TruthAlignment(_truth=list(buffer))
        return TruthAlignment(
            map_from_world=change.map_from_world,
            source=change.source,  # type: ignore[arg-type]
            _truth=list(buffer),
        )


def _merged(arrays: TimedArrays) -> list[tuple[int, PoseSource, tuple[float, ...]]]:
    """Every pose event of the pose channels, in receive-time order (ties: channel order)."""
    times, sources, rows = [], [], []
    for channel, source in POSE_CHANNELS.items():
        if channel not in arrays:
            continue
        times_us, poses = arrays[channel]
        times.append(times_us)
        sources.extend([source] * len(times_us))
        rows.append(poses)
    if not times:
        return []
    all_times = np.concatenate(times)
    all_rows = np.concatenate(rows).tolist()
    order = np.argsort(all_times, kind="stable")
    all_list = all_times.tolist()
    return [(all_list[i], sources[i], tuple(all_rows[i])) for i in order.tolist()]
