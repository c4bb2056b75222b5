"""The SLAM trace redrawn from optimised keyframe poses (pure: arrays in, arrays out)."""

from __future__ import annotations

import itertools
import math
from collections import deque
from dataclasses import replace

import numpy as np
import pytest

from botlab.types import Pose2D
from server.model.trace_correction import TraceCorrectionError, correct_trace
from server.station.state import Trajectory

DT_S = 0.1
KEYFRAME_EVERY = 5


def truth(n: int, t0_s: float = 0.0, step_m: float = 0.05) -> list[Pose2D]:
    """A drive along an S-curve at 10 Hz (a pose per scan, `step_m` apart along x)."""
    poses = []
    for i in range(n):
        s = step_m * i
        theta = math.atan2(0.6 * math.cos(s), 1.0)
        poses.append(Pose2D(s, 0.6 * math.sin(s), theta, t0_s + DT_S * i))
    return poses


def rows(poses: list[Pose2D]) -> np.ndarray:
    return np.array([(p.t, p.x, p.y, p.theta) for p in poses], dtype=np.float64).reshape(-1, 4)


DRIFT = Pose2D(0.002, -0.001, 0.004)
"""The scan matcher's error per scan (body frame): 2 mm, 1 mm, 0.23°."""


def front_end(true: list[Pose2D]) -> list[Pose2D]:
    """The scan matcher's poses: each step's true motion with an error of DRIFT, compounded
    (a trajectory that drifts away smoothly, as SLAM's does before a loop closes)."""
    poses = [true[0]]
    for before, pose in itertools.pairwise(true):
        p = poses[-1].compose(pose.relative_to(before)).compose(DRIFT)
        poses.append(Pose2D(p.x, p.y, p.theta, pose.t))
    return poses


def graph(local: list[Pose2D], keyframes: list[Pose2D]) -> list[Pose2D]:
    """Every scan's pose from the graph: its keyframe's pose in `keyframes` (one per
    KEYFRAME_EVERY scans) composed with the front end's motion since that keyframe."""
    out = []
    for i, pose in enumerate(local):
        k = i - i % KEYFRAME_EVERY
        p = keyframes[k // KEYFRAME_EVERY].compose(pose.relative_to(local[k]))
        out.append(Pose2D(p.x, p.y, p.theta, pose.t))
    return out


def slam_run(true: list[Pose2D], closed_at: int) -> tuple[list[Pose2D], list[Pose2D], list[Pose2D]]:
    """What a graph SLAM publishes while a loop closes at scan `closed_at` (a keyframe's):
    before it, the front end's drifting poses; from it on, the poses from the optimised graph,
    whose keyframes up to the closing one are at their true poses, the later ones joined to
    it by the front end's motion. Returns the SLAM_POSEs, the keyframes of the
    SLAM_TRAJECTORY sent after the closure and every scan's pose from that graph."""
    local = front_end(true)
    keyframes = true[: closed_at + 1 : KEYFRAME_EVERY]
    for k in range(closed_at + KEYFRAME_EVERY, len(true), KEYFRAME_EVERY):
        motion = local[k].relative_to(local[k - KEYFRAME_EVERY])
        keyframes.append(replace(keyframes[-1].compose(motion), t=true[k].t))
    optimised = graph(local, keyframes)
    published = local[:closed_at] + optimised[closed_at:]
    return published, keyframes, optimised


def assert_poses_close(a: np.ndarray, b: np.ndarray, atol: float) -> None:
    np.testing.assert_allclose(a[:, :3], b[:, :3], atol=atol)
    dtheta = np.remainder(a[:, 3] - b[:, 3] + math.pi, math.tau) - math.pi
    assert np.abs(dtheta).max(initial=0.0) <= atol


def test_the_corrected_trace_is_the_optimised_graphs_trajectory_and_the_tail_stays() -> None:
    true = truth(63)
    published, keyframes, optimised = slam_run(true, closed_at=50)
    before = rows(published)
    assert np.hypot(*(before[:50, 1:3] - rows(true)[:50, 1:3]).T).max() > 0.15, "drifted"
    out = correct_trace(before, rows(keyframes), latest_t_s=published[-1].t)
    assert_poses_close(out.points, rows(optimised), atol=1e-9)  # where the graph puts each
    # up to the closure, as close to the truth as the front end between two keyframes
    assert_poses_close(out.points[:55], rows(true)[:55], atol=0.021)
    # the poses SLAM published after the closure (the tail, up to the current pose) were
    # already corrected: they stay where they are, the trace joins the robot without a jump
    np.testing.assert_allclose(out.points[50:], before[50:], atol=1e-9)
    assert out.keyframes == len(keyframes) and out.moved_m > 0.15


def test_a_decimated_trace_is_corrected_between_its_points() -> None:
    # the server keeps a point per 2 cm (or 0.05 rad): a keyframe's own pose is often not
    # among them, the loop-closing one is (it jumped)
    true = truth(300, step_m=0.01)
    published, keyframes, optimised = slam_run(true, closed_at=250)
    kept = Trajectory(deque(), min_step_m=0.02, min_turn_rad=0.05, max_gap_s=1.0)
    for pose in published:
        kept.add(pose)
    trace = np.array(kept.points)
    missing = ~np.isin(rows(keyframes)[:, 0], trace[:, 0])
    assert missing.sum() >= len(keyframes) // 3, "many keyframes fall between kept points"
    out = correct_trace(trace, rows(keyframes))
    at_points = np.isin(out.points[:, 0], trace[:, 0])
    expected = rows(optimised)[np.isin(rows(optimised)[:, 0], trace[:, 0])]
    assert_poses_close(out.points[at_points], expected, atol=1e-3)


def test_a_trace_corrected_twice_is_as_the_second_graph_has_it() -> None:
    # after a first correction the trace holds keyframes and moved points; a second closure
    # corrects that trace as it would have corrected the raw one
    true = truth(90)
    published, keyframes, optimised = slam_run(true, closed_at=40)
    first = correct_trace(rows(published[:45]), rows(keyframes[:9]))
    later = rows(optimised[45:])  # published from the first graph since
    shifted = [Pose2D(p.x + 0.1, p.y - 0.05, p.theta + 0.05, p.t) for p in keyframes]
    out = correct_trace(np.concatenate([first.points, later]), rows(shifted))
    assert_poses_close(out.points, rows(graph(front_end(true), shifted)), atol=1e-9)


def test_the_trace_stays_bounded_and_keeps_the_newest_points() -> None:
    true = truth(60)
    published, keyframes, optimised = slam_run(true, closed_at=55)
    out = correct_trace(rows(published), rows(keyframes), max_points=25)
    assert len(out.points) == 25
    assert_poses_close(out.points, rows(optimised)[-25:], atol=1e-9)


def test_keyframes_before_the_trace_are_left_out() -> None:
    # the server joined late (or its trace is full): it keeps only what it saw, corrected
    true = truth(60)
    published, keyframes, optimised = slam_run(true, closed_at=55)
    out = correct_trace(rows(published[22:]), rows(keyframes))
    assert out.points[0, 0] == pytest.approx(true[22].t)
    assert out.keyframes == len(keyframes) - 5  # those at scans 25, 30, ... 55
    assert_poses_close(out.points[3:], rows(optimised)[25:], atol=1e-9)
    # the points before the first keyframe kept move with it: off by the front end's drift
    # over one keyframe's span at most
    assert_poses_close(out.points[:3], rows(optimised)[22:25], atol=0.021)


def test_a_trace_whose_clock_went_back_is_corrected_from_its_last_run() -> None:
    old = rows(truth(30, t0_s=500.0))
    true = truth(40)
    published, keyframes, optimised = slam_run(true, closed_at=35)
    out = correct_trace(np.concatenate([old, rows(published)]), rows(keyframes))
    assert_poses_close(out.points, rows(optimised), atol=1e-9)


@pytest.mark.parametrize(
    ("keyframes", "why"),
    [
        (np.zeros((0, 4)), "empty"),
        (np.array([[1.0, 0.0, math.nan, 0.0]]), "not finite"),
        (np.array([[1.0, 0.0, 0.0, math.inf]]), "not finite"),
        (np.array([[2.0, 0.0, 0.0, 0.0], [1.0, 0.1, 0.0, 0.0]]), "out of order"),
        (np.array([[1.0, 0.0, 0.0, 0.0], [1.0, 0.1, 0.0, 0.0]]), "out of order or repeated"),
        (np.array([[1.0, 0.0, 0.0]]), "rows"),
        # a run before a reset: the trace starts at 10 s
        (np.array([[2.0, 0.0, 0.0, 0.0], [9.5, 1.0, 0.0, 0.0]]), "before a reset"),
        # a run whose clock is far ahead of the poses received (another run)
        (np.array([[11.0, 0.0, 0.0, 0.0], [40.0, 1.0, 0.0, 0.0]]), "another run"),
    ],
)
def test_a_path_that_does_not_fit_the_trace_is_refused(keyframes: np.ndarray, why: str) -> None:
    trace = rows(truth(50, t0_s=10.0))
    with pytest.raises(TraceCorrectionError, match=why):
        correct_trace(trace, keyframes)


def test_a_path_with_no_trace_to_correct_is_refused() -> None:
    with pytest.raises(TraceCorrectionError, match="no SLAM pose"):
        correct_trace(np.zeros((0, 4)), np.array([[1.0, 0.0, 0.0, 0.0]]))


def test_a_keyframe_a_little_after_the_latest_pose_is_accepted() -> None:
    # the SLAM_POSE of the last keyframe's scan was lost: the path comes first
    true = truth(30)
    published, keyframes, optimised = slam_run(true, closed_at=25)
    out = correct_trace(rows(published[:24]), rows(keyframes))
    assert out.points[-1, 0] == pytest.approx(true[25].t)
    assert_poses_close(out.points[:24], rows(optimised)[:24], atol=1e-9)
