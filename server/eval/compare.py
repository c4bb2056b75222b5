"""Two SLAM results on one recording, side by side: maps, trajectories and their metrics.

Each side is a recording's SLAM: its SLAM_POSE trajectory and its last SLAM_MAP (a recording
as recorded, or one made by re-running SLAM on it: `server.recording.slam_runs`). Between the
two, the relation metric of Kümmerle et al. 2009 (`server.eval.metrics`) of B against relations
taken from A's trajectory every `spacing_s` (how far B's motion departs from A's, whatever their
map frames); where the recording has TRUE_POSE, each side's relation metric against the
truth's relations and its ATE after the best SE(2) alignment (SLAM's map frame is not the
simulator's world frame). Poses are paired by message time (the scans' times).

Pure: file reads (`botlab.recording.timeline`), numbers out.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from botlab import channels as ch
from botlab.recording.timeline import Timeline
from botlab.types import FloatArray, OccupancyGrid, Pose2D
from server.eval.metrics import (
    AteResult,
    Relation,
    RelationResult,
    ate,
    relation_metric,
    relations_from_truth,
)

SPACING_S = 1.0
"""Time between the two poses of a relation, s."""


@dataclass(frozen=True)
class SlamSide:
    """One recording's SLAM result.

    Attributes:
        name: The recording.
        trajectory: (N, 4) rows of (message time s, x m, y m, theta rad) on SLAM_POSE.
        grid: The last SLAM_MAP (None: the recording holds none).
        truth: (M, 4) rows on TRUE_POSE, world frame (empty: none).
    """

    name: str
    trajectory: FloatArray
    grid: OccupancyGrid | None
    truth: FloatArray


@dataclass(frozen=True)
class SideMetrics:
    """One side against the truth.

    Attributes:
        relations: Relation metric against the truth's relations (None: no truth or no
            overlap).
        ate: ATE after SE(2) alignment (None: no truth or no overlap).
    """

    relations: RelationResult | None
    ate: AteResult | None


@dataclass(frozen=True)
class Comparison:
    """A against B.

    Attributes:
        b_against_a: Relation metric of B's trajectory against relations from A's (None: a
            side has no SLAM_POSE, or they do not overlap in time).
        a_truth: A against the truth.
        b_truth: B against the truth.
        has_truth: The recordings hold TRUE_POSE.
    """

    b_against_a: RelationResult | None
    a_truth: SideMetrics
    b_truth: SideMetrics
    has_truth: bool


def read_side(path: str | Path) -> SlamSide:
    """A recording's SLAM trajectory, last map and truth."""
    with Timeline(path) as timeline:
        arrays = timeline.trajectory_arrays()
        grid = timeline.state_at(timeline.duration_s).grid
    empty = np.zeros((0, 4))
    slam = arrays.get(ch.SLAM_POSE, (None, empty))[1]
    truth = arrays.get(ch.TRUE_POSE, (None, empty))[1]
    return SlamSide(Path(path).name, slam, grid, truth)


def poses(rows: FloatArray) -> list[Pose2D]:
    return [Pose2D(x, y, theta, t) for t, x, y, theta in rows.tolist()]


def compare(a: SlamSide, b: SlamSide, spacing_s: float = SPACING_S) -> Comparison:
    """The metrics between `a` and `b` and against the truth (taken from `a`, else `b`)."""
    truth_rows = a.truth if len(a.truth) else b.truth
    truth = poses(truth_rows)
    truth_relations = relations_from_truth(truth, spacing_s=spacing_s) if truth else []
    between = None
    if len(a.trajectory) > 1 and len(b.trajectory) > 1:
        relations = relations_from_truth(poses(a.trajectory), spacing_s=spacing_s)
        between = _relations(poses(b.trajectory), relations)
    return Comparison(
        b_against_a=between,
        a_truth=_against_truth(a, truth, truth_relations),
        b_truth=_against_truth(b, truth, truth_relations),
        has_truth=bool(truth),
    )


def _against_truth(side: SlamSide, truth: list[Pose2D], relations: list[Relation]) -> SideMetrics:
    if not truth or len(side.trajectory) < 2:
        return SideMetrics(None, None)
    estimate = poses(side.trajectory)
    try:
        aligned = ate(estimate, truth, align=True)
    except ValueError:
        aligned = None
    return SideMetrics(_relations(estimate, relations), aligned)


def _relations(estimate: list[Pose2D], relations: list[Relation]) -> RelationResult | None:
    try:
        return relation_metric(estimate, relations) if relations else None
    except ValueError:  # no relation inside the estimate's time span
        return None
