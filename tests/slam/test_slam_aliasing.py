"""Loop closure after a drift larger than the loop search's model, along a corridor whose
structure repeats: the true place lies just outside the search window, a place like it (one
period on) inside, alone. The search takes it, and every closure after it agrees with it (a
mutually consistent group of wrong closures that pairwise consistency and the chain-stretch
check both pass). Looking for another fit over twice the window (`loop_ambiguity_reach`)
finds the true place beside the alias: ambiguous, rejected."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from slam_synthetic import SyntheticRun
from slam_worlds import aliased_ring, corridor, drive, segments_array
from test_slam_graph import hits_of, render

from botlab.types import Pose2D
from server.slam.config import MAEBOT_NODE, GraphConfig
from server.slam.graphslam import GraphSlam, loop_search, verify_loop

CONFIG = GraphConfig()
WITHIN_WINDOW = dataclasses.replace(CONFIG, loop_ambiguity_reach=1.0)
"""The behaviour before: another fit looked for inside the window only."""
SLAM = MAEBOT_NODE.with_overrides({"map_size_pixels": "800", "map_size_meters": "20"})
LENGTH_M, WIDTH_M, PERIOD_M = 24.0, 4.0, 4.0


def test_an_alias_inside_the_window_with_the_true_place_just_outside_is_rejected() -> None:
    # Doors every 2 m on alternating sides: the corridor repeats every 4 m.
    world = segments_array(corridor(0.011, 40.0, 0.011, 1.6, pitch=2.0))
    first_pass = render([Pose2D(x, 0.0) for x in np.arange(1.0, 39.0, 0.5)], world, 0.025)
    here = Pose2D(17.0, 0.0, 0.0)
    hits = hits_of(world, here)
    # A 2 m window (62 m since the last closure); the estimate drifted 3.4 m along.
    _, window = loop_search(CONFIG, (2.0 - CONFIG.loop_window_m) / CONFIG.loop_window_per_m)
    assert math.isclose(window.xy_m, 2.0)
    estimate = (here.x + 3.4, 0.05, 0.02)
    wrong, verdict = verify_loop(first_pass, hits, estimate, window, WITHIN_WINDOW)
    # The hard case is hard: within the window only the alias fits, one period off.
    assert verdict == "accepted" and wrong is not None
    assert abs(wrong.x_m - (here.x + PERIOD_M)) < 0.05
    match, verdict = verify_loop(first_pass, hits, estimate, window, CONFIG)
    assert match is None and verdict == "ambiguous"


def ring_drive(scale_error: float) -> SyntheticRun:
    """From the middle of the repeating corridor once round the ring and on along it, with a
    3.5 m lidar and odometry `scale_error` too long."""
    length, width = LENGTH_M, WIDTH_M
    route = [
        (10.5, -0.2),
        (length + 0.2, -0.2),
        (length + 0.2, width + 0.2),
        (-0.2, width + 0.2),
        (-0.2, -0.2),
        (22.0, -0.2),
    ]
    return drive(
        aliased_ring(length, width, PERIOD_M),
        route,
        speed_m_s=1.0,
        max_range_m=3.5,
        odom_scale_error=scale_error,
        odom_heading_drift=0.002,
    )


def closures_judged(config: GraphConfig, data: SyntheticRun) -> tuple[int, int, float]:
    """Graph SLAM over `data`: the closures the final graph holds that agree with the truth
    (within 0.3 m), those that do not, and the final position error, m."""
    slam = GraphSlam(dataclasses.replace(SLAM, graph=config), initial_pose=data.truth[0])
    for scan, odom in zip(data.scans, data.odometry, strict=True):
        slam.update(scan, odom)
    truth_at = {p.t: p for p in data.truth}
    right = wrong = 0
    for closure in slam.closures():
        old, new = slam.keyframes[closure.old_node], slam.keyframes[closure.new_node]
        true = truth_at[new.local.t].relative_to(truth_at[old.local.t])
        off = math.hypot(true.x - closure.relative.x, true.y - closure.relative.y)
        right, wrong = (right + 1, wrong) if off <= 0.3 else (right, wrong + 1)
    final, end = slam.trajectory()[-1], data.truth[-1]
    return right, wrong, math.hypot(final.x - end.x, final.y - end.y)


@pytest.fixture(scope="module")
def drifting() -> SyntheticRun:
    """22 % odometry scale error: about 3.5 m of drift along the corridor on the return,
    beyond the 1.9 m the window allows for 60 m of path."""
    return ring_drive(0.22)


def test_a_consistent_group_of_wrong_closures_is_not_formed(drifting: SyntheticRun) -> None:
    right, wrong, error = closures_judged(WITHIN_WINDOW, drifting)
    # Before: a group of closures one period off, all held (they agree with each other).
    assert wrong >= 4 and right == 0 and error > 0.75 * PERIOD_M
    right, wrong, _ = closures_judged(CONFIG, drifting)
    assert wrong == 0


def test_the_same_corridor_closes_where_the_drift_is_within_the_window() -> None:
    right, wrong, error = closures_judged(CONFIG, ring_drive(0.11))
    assert right >= 1 and wrong == 0 and error <= 0.3
