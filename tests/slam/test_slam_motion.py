"""The odometry-free motion model: constant velocity, a window sized from its residuals."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.types import Pose2D
from server.slam.grid import FREE
from server.slam.matcher import Window, search
from server.slam.motion import MotionModel, MotionModelConfig
from server.slam.tiles import TiledMap


def test_the_last_motion_is_repeated() -> None:
    model = MotionModel(MotionModelConfig())
    last = Pose2D(1.0, 2.0, math.pi / 2)
    model.observe(Pose2D(1.0, 1.0, math.pi / 2), Pose2D(1.0, 1.5, math.pi / 2), last)
    ahead = model.predict(last, 7.0)
    assert ahead.t == 7.0
    assert ahead.x == pytest.approx(1.0) and ahead.y == pytest.approx(3.0)


def test_the_window_is_widest_until_residuals_are_known_then_follows_them() -> None:
    config = MotionModelConfig(residual_scans=3, gain=2.0, margin_m=0.1, margin_rad=0.05)
    model = MotionModel(config)
    assert model.window() == Window(config.max_m, math.pi)  # no idea yet: any heading
    pose = Pose2D()
    for miss in (0.02, 0.3, 0.01):
        predicted = Pose2D(pose.x + 1.0, pose.y, 0.0)
        matched = Pose2D(predicted.x + miss, predicted.y, 0.1 * miss)
        model.observe(pose, predicted, matched)
        pose = matched
    window = model.window()
    assert window.xy_m == pytest.approx(2.0 * 0.3 + 0.1)  # the largest residual of the 3
    assert window.theta_rad == pytest.approx(2.0 * 0.03 + 0.05)
    for _ in range(3):  # the large miss falls out of the last 3
        predicted = Pose2D(pose.x + 1.0, pose.y, 0.0)
        model.observe(pose, predicted, predicted)
        pose = predicted
    assert model.window() == Window(0.1, 0.05)


def test_the_window_is_bounded_and_a_lost_track_starts_wide_again() -> None:
    config = MotionModelConfig(residual_scans=1, max_m=1.5, max_rad=2.0)
    model = MotionModel(config)
    model.observe(Pose2D(), Pose2D(), Pose2D(5.0, 0.0, 3.0))
    assert model.window() == Window(1.5, 2.0)  # never the reversed corridor's π
    model.observe(Pose2D(), Pose2D(0.2, 0.0, 0.0), None)  # not matched: no residual
    assert model.velocity == Pose2D(0.2, 0.0, 0.0)
    model.widest()
    assert model.window() == Window(1.5, math.pi)


def test_the_wall_band_scores_a_wall_seen_once_as_one_seen_often() -> None:
    # Two parallel walls: one barely seen (0.6 of free), one seen often (0.05 of free).
    tiled = TiledMap(0.05)
    values = np.full((40, 80), FREE, dtype=np.uint16)
    values[10, :] = int(0.6 * FREE)
    values[30, :] = int(0.05 * FREE)
    tiled.write_dense(0, 0, values)
    hx = np.linspace(-1.0, 1.0, 21)
    hy = np.zeros_like(hx)
    # Started between the walls, a little nearer the faint one: the map's values pull the
    # hits to the dark wall; within the band both walls score alike and the nearer wins.
    start = (2.0, 0.95, 0.0)
    window = Window(0.6, 0.0)
    plain = search(tiled, hx, hy, start, window, occupied_threshold=FREE // 2, refine=False)
    banded = search(
        tiled,
        hx,
        hy,
        start,
        window,
        occupied_threshold=FREE // 2,
        refine=False,
        wall_band=(0.65, 0.8),
        prior_at_edge=0.05,
    )
    assert plain.y_m == pytest.approx(1.5, abs=0.05)
    assert banded.y_m == pytest.approx(0.5, abs=0.05)


def test_the_turn_prior_keeps_a_turn_near_the_prediction() -> None:
    # A square room whose walls x = const are darker than y = const, and a scan that sees the
    # y walls with six times more hits: turned by a right angle it fits better (its many hits
    # on the dark walls), unless turns away from the prediction cost.
    tiled = TiledMap(0.05)
    values = np.full((60, 60), FREE, dtype=np.uint16)
    values[9:12, 10:51] = values[49:52, 10:51] = int(0.4 * FREE)  # y = 0.5, 2.5 m: light
    values[10:51, 9:12] = values[10:51, 49:52] = 0  # x = 0.5, 2.5 m: dark
    tiled.write_dense(0, 0, values)
    along = np.linspace(-0.7, 0.7, 30)
    side = np.linspace(-0.4, 0.4, 5)
    hx = np.concatenate([along, along, np.full(5, 1.0), np.full(5, -1.0)]) + 0.025
    hy = np.concatenate([np.full(30, 1.0), np.full(30, -1.0), side, side]) + 0.025
    start = (1.5, 1.5, 0.3)  # the truth is (1.5, 1.5, 0)
    window = Window(0.0, 2.0)
    kwargs = {"occupied_threshold": FREE // 2, "refine": False, "grid_range_m": 5.0}
    free_turn = search(tiled, hx, hy, start, window, **kwargs)  # type: ignore[arg-type]
    kept = search(tiled, hx, hy, start, window, turn_prior_at_edge=1.0, **kwargs)  # type: ignore[arg-type]
    assert abs(abs(free_turn.theta_rad) - math.pi / 2) < 0.1  # turned a right angle
    assert abs(kept.theta_rad) < 0.1  # the walls are three cells thick: a little slack
