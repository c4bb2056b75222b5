"""ATE and the Kümmerle et al. relation metric on hand-worked trajectories."""

from __future__ import annotations

import math

import numpy as np
import pytest

from botlab.types import Pose2D
from server.eval.metrics import (
    Relation,
    align_se2,
    ate,
    format_relations,
    loop_relations_from_truth,
    parse_relations,
    relation_metric,
    relations_from_truth,
    wall_agreement,
)


def test_ate_of_a_hand_worked_trajectory() -> None:
    truth = [Pose2D(float(k), 0.0, 0.0, float(k)) for k in range(5)]
    # Errors 0, 0.3, 0.4 (in y), 0.5 (3-4-5 in x and y), 0: RMSE sqrt((0.09+0.16+0.25)/5)
    estimate = [
        Pose2D(0.0, 0.0, 0.0, 0.0),
        Pose2D(1.0, 0.3, 0.0, 1.0),
        Pose2D(2.0, -0.4, 0.0, 2.0),
        Pose2D(3.3, 0.4, 0.0, 3.0),
        Pose2D(4.0, 0.0, 0.0, 4.0),
    ]
    result = ate(estimate, truth)
    assert result.rmse_m == pytest.approx(math.sqrt(0.5 / 5))
    assert result.mean_m == pytest.approx(1.2 / 5)
    assert result.max_m == pytest.approx(0.5)
    assert result.count == 5 and not result.aligned


def test_ate_pairs_by_time_with_interpolated_truth() -> None:
    truth = [Pose2D(0.0, 0.0, 0.0, 0.0), Pose2D(2.0, 0.0, 0.0, 2.0)]
    estimate = [Pose2D(1.0, 0.1, 0.0, 1.0), Pose2D(9.0, 0.0, 0.0, 7.0)]  # t=7 has no truth
    result = ate(estimate, truth, max_gap_s=5.0)
    assert result.count == 1 and result.rmse_m == pytest.approx(0.1)
    with pytest.raises(ValueError, match="overlaps"):
        ate([Pose2D(t=50.0)], truth)


def test_se2_alignment_removes_a_rigid_offset() -> None:
    truth = [Pose2D(math.cos(a), math.sin(2 * a), 0.0, a) for a in np.linspace(0, 3, 20)]
    offset = Pose2D(0.5, -0.2, 0.3)
    moved = [offset.compose(p) for p in truth]
    assert ate(moved, truth).rmse_m > 0.3
    assert ate(moved, truth, align=True).rmse_m == pytest.approx(0.0, abs=1e-9)
    transform = align_se2(list(zip(moved, truth, strict=True)))
    assert transform.theta == pytest.approx(-0.3)


def test_relation_metric_on_hand_worked_relations() -> None:
    # Estimate: drives 1 m along x per second, then turns left 90° on the spot.
    estimate = [
        Pose2D(0.0, 0.0, 0.0, 0.0),
        Pose2D(1.0, 0.0, 0.0, 1.0),
        Pose2D(1.0, 0.0, math.pi / 2, 2.0),
    ]
    relations = [
        Relation(0.0, 1.0, 1.1, 0.0, 0.0),  # truth went 1.1 m: error 0.1 m, 0°
        Relation(1.0, 2.0, 0.0, 0.0, math.radians(80)),  # truth turned 80°: error 10°
        Relation(0.0, 2.0, 1.0, 0.3, math.pi / 2),  # truth ended 0.3 m to the left: 0.3 m
    ]
    r = relation_metric(estimate, relations)
    assert r.count == 3
    trans = np.array([0.1, 0.0, 0.3])
    rot = np.array([0.0, 10.0, 0.0])
    assert r.trans_mean_m == pytest.approx(trans.mean())
    assert r.trans_std_m == pytest.approx(trans.std())
    assert r.trans_sq_mean_m2 == pytest.approx((trans**2).mean())
    assert r.rot_mean_deg == pytest.approx(rot.mean())
    assert r.rot_std_deg == pytest.approx(rot.std())
    assert r.rot_sq_mean_deg2 == pytest.approx((rot**2).mean())


def test_relations_made_from_truth_give_zero_error_on_the_truth() -> None:
    truth = [Pose2D(math.sin(0.1 * k), 0.05 * k, 0.02 * k, 0.1 * k) for k in range(101)]
    relations = relations_from_truth(truth, spacing_s=1.0)
    assert len(relations) == 10
    r = relation_metric(truth, relations)
    assert r.trans_mean_m == pytest.approx(0.0, abs=1e-9) and r.rot_mean_deg < 1e-6
    shifted = [Pose2D(p.x + 0.2, p.y, p.theta, p.t) for p in truth]  # a rigid shift: no effect
    assert relation_metric(shifted, relations).trans_mean_m < 1e-6


def test_relations_file_format_round_trips() -> None:
    relations = [Relation(1.0, 2.0, 0.5, -0.25, 0.1), Relation(2.0, 3.5, 0.0, 0.0, -1.0)]
    text = "# t1 t2 x y z roll pitch yaw\n" + format_relations(relations)
    assert parse_relations(text) == relations
    with pytest.raises(ValueError, match="line 1"):
        parse_relations("1 2 3\n")


def test_ate_agrees_with_evo() -> None:
    import evo  # a test dependency (pyproject): missing, the test fails, not skips
    from evo.core import metrics, sync
    from evo.core.trajectory import PoseTrajectory3D

    rng = np.random.default_rng(2)
    truth = [
        Pose2D(math.cos(0.05 * k) * 3, math.sin(0.1 * k), 0.02 * k, 0.1 * k) for k in range(200)
    ]
    offset = Pose2D(0.3, -0.1, 0.2)
    estimate = [
        offset.compose(Pose2D(p.x + rng.normal(0, 0.02), p.y + rng.normal(0, 0.02), p.theta, p.t))
        for p in truth
    ]

    def traj(poses: list[Pose2D]) -> PoseTrajectory3D:
        xyz = np.array([[p.x, p.y, 0.0] for p in poses])
        quat = np.array([[math.cos(p.theta / 2), 0, 0, math.sin(p.theta / 2)] for p in poses])
        return PoseTrajectory3D(xyz, quat, np.array([p.t for p in poses]))

    ref, est = sync.associate_trajectories(traj(truth), traj(estimate), max_diff=0.01)
    est.align(ref, correct_scale=False)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    theirs = ape.get_statistic(metrics.StatisticsType.rmse)
    assert evo is not None and theirs > 0.01
    assert ate(estimate, truth, align=True).rmse_m == pytest.approx(theirs, rel=1e-3)


def test_loop_relations_pair_returns_not_neighbours() -> None:
    # A 10 m square driven twice at 1 m/s: each place is passed again 40 m later.
    def at(t: float) -> Pose2D:
        s = t % 40.0
        side, f = int(s // 10), s % 10
        x, y = [(f, 0.0), (10.0, f), (10.0 - f, 10.0), (0.0, 10.0 - f)][side]
        return Pose2D(x, y, side * math.pi / 2, t)

    truth = [at(0.1 * k) for k in range(800)]
    loops = loop_relations_from_truth(truth)
    assert loops and all(r.t2 - r.t1 > 20.0 for r in loops)
    assert all(math.hypot(r.x, r.y) < 2.0 for r in loops)
    assert relation_metric(truth, loops).trans_mean_m < 1e-6
    drifted = [Pose2D(p.x + 0.01 * p.t, p.y, p.theta, p.t) for p in truth]
    assert relation_metric(drifted, loops).trans_mean_m == pytest.approx(0.4, rel=0.05)


def test_wall_agreement_counts_cells_near_true_walls() -> None:
    solid = np.zeros((40, 40), bool)
    solid[20, :] = True  # a wall along x at y = 1.0 .. 1.05 (5 cm cells)
    cells = np.full((80, 80), -127, np.int8)  # SLAM map at 2.5 cm
    cells[40, :] = 127  # on the wall
    cells[45, :40] = 127  # 12 cm off it over half its length
    share, count = wall_agreement(cells, (0.0, 0.0), 0.025, solid, (0.0, 0.0), 0.05)
    assert count == 120 and share == pytest.approx(80 / 120)
