"""Scores against a log's own reference trajectory (`server.eval.reference`): ATE after an
SE(2) alignment and Kümmerle relations between consecutive scans and across loops."""

from __future__ import annotations

import math

import pytest

from botlab.types import Pose2D
from server.eval.reference import (
    CLOSURE_WRONG_M,
    closure_agreement,
    consecutive_relations,
    loop_relations,
    score_trajectory,
)


def square_loops(laps: int = 2, step_m: float = 0.5, side_m: float = 10.0) -> list[Pose2D]:
    """A robot driving `laps` times round a square, a pose every `step_m` metres, 1 s apart."""
    poses = []
    per_side = round(side_m / step_m)
    x = y = 0.0
    t = 0.0
    for _ in range(laps):
        for side in range(4):
            theta = side * math.pi / 2
            for _ in range(per_side):
                poses.append(Pose2D(x, y, theta, t))
                x += step_m * math.cos(theta)
                y += step_m * math.sin(theta)
                t += 1.0
    return poses


def test_a_perfect_trajectory_scores_zero_moved_as_a_whole() -> None:
    reference = square_loops()
    moved = Pose2D(3.0, -2.0, 0.7)
    estimate = [Pose2D(*_xyz(moved.compose(p)), p.t) for p in reference]
    score = score_trajectory(estimate, reference)
    assert score.ate_m == pytest.approx(0.0, abs=1e-9)
    assert score.consecutive.count == len(reference) - 1
    assert score.consecutive.mean_m == pytest.approx(0.0, abs=1e-9)
    # The second lap passes every place of the first, 80 s later.
    assert score.loops.count >= len(reference) // 2
    assert score.loops.mean_m == pytest.approx(0.0, abs=1e-9) and score.loops.share_bad == 0


def test_a_map_drawn_twice_shows_in_the_loop_relations_not_the_consecutive_ones() -> None:
    reference = square_loops()
    half = len(reference) // 2
    # The second lap is drawn 1 m beside the first: every step is right, every loop is wrong.
    estimate = [
        Pose2D(p.x, p.y + (1.0 if k >= half else 0.0), p.theta, p.t)
        for k, p in enumerate(reference)
    ]
    score = score_trajectory(estimate, reference)
    assert score.consecutive.share_bad == pytest.approx(1 / (len(reference) - 1))
    assert score.consecutive.median_m == pytest.approx(0.0, abs=1e-9)
    # (the end of the second lap meets its own start: those few relations are right)
    assert score.loops.share_bad > 0.9
    assert score.loops.median_m == pytest.approx(1.0, abs=1e-6)


def test_loop_relations_need_time_apart_and_nearness() -> None:
    reference = square_loops(laps=1)
    # One lap of 80 s: the end comes back to within 0.5 m of the start, 79 s later.
    relations = loop_relations(reference)
    assert relations and all(r.t2 - r.t1 >= 60.0 for r in relations)
    assert loop_relations(reference, min_apart_s=100.0) == []
    assert len(consecutive_relations(reference)) == len(reference) - 1


def _xyz(p: Pose2D) -> tuple[float, float, float]:
    return p.x, p.y, p.theta


def test_closure_precision_counts_closures_that_agree_with_the_reference() -> None:
    reference = square_loops()
    half = len(reference) // 2
    old, new = reference[3], reference[half + 3]  # the same place, a lap apart
    right = new.relative_to(old)
    off = Pose2D(right.x + CLOSURE_WRONG_M + 0.05, right.y, right.theta)
    near = Pose2D(right.x + CLOSURE_WRONG_M - 0.05, right.y, right.theta)
    closures = [(old.t, new.t, right), (old.t, new.t, off), (old.t, new.t, near)]
    # A closure whose end has no reference pose (a time between them) is not counted.
    closures.append((old.t + 0.5, new.t, right))
    assert closure_agreement(closures, reference) == (3, 2)
    assert closure_agreement([], reference) == (0, 0)
    assert closure_agreement(closures, []) == (0, 0)
