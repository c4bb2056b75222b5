"""Closures that agree with each other and with everything pairwise consistency can check
still bend the map: a long corridor ring whose south side repeats every 2 m, driven twice with
drift; on the second lap true closures along the first 10 m, then 30 m without any, then a
group of closures one period off (the scan fits the map as well one period on). PCM accepts
them all (far along the path its chain noise is large); after the optimisation the front
end's chain is stretched far beyond its noise, and the check withdraws them."""

from __future__ import annotations

import math

import numpy as np
from slam_synthetic import corridor_ring, xyt
from slam_synthetic import drifted as drifted_by

from botlab.types import Pose2D
from server.slam.config import GraphConfig
from server.slam.consistency import ConsistencyModel, ConsistentClosures
from server.slam.graphslam import Closure, ClosureBook, ClosureGate
from server.slam.posegraph import PoseGraph, Sigmas
from server.slam.stretch import chain_chi2, stretch_increase

STEP_M = 0.25
PERIOD_M = 2.0
"""The repeated structure's pitch along the south corridor."""


def ring() -> list[Pose2D]:
    """True keyframe poses around a 60 m x 4 m corridor ring, twice."""
    return corridor_ring(60.0, 4.0, STEP_M)


def drifted(truth: list[Pose2D]) -> list[Pose2D]:
    """The front end's chain: 0.5 % scale error and 0.001 rad/m heading drift."""
    return drifted_by(truth, 1.005, 0.001)


def closures_of(truth: list[Pose2D], *, wrong: bool = True) -> list[tuple[int, int, Pose2D]]:
    """Closures from the second lap to the first, every 4th keyframe: true ones while x <= 10 m
    on the south side, none for 30 m, then (`wrong`) one period off while 40 <= x <= 50 m."""
    lap = len(truth) // 2
    out: list[tuple[int, int, Pose2D]] = []
    for new in range(lap + 8, len(truth), 4):
        old = new - lap
        here = truth[new]
        if here.y == 0.0 and here.x <= 10.0:
            out.append((old, new, here.relative_to(truth[old])))
        elif wrong and here.y == 0.0 and 40.0 <= here.x <= 50.0:
            out.append((old + round(PERIOD_M / STEP_M), new, here.relative_to(truth[old])))
    return out


def solve(
    truth: list[Pose2D], *, stretch_check: bool, wrong: bool = True
) -> tuple[float, int, int]:
    """The closures through `ClosureGate` and `ConsistentClosures` (as the graph SLAM offers
    them) into a `PoseGraph`, with or without the check after optimisation. Returns how far
    the second pass is drawn from the first at worst over the stretch of the wrong closures
    (m), and how many wrong and true closures the graph holds."""
    local = drifted(truth)
    config = GraphConfig()
    graph = PoseGraph(robust_k=config.robust_k)
    chain_sigmas = []
    for node, pose in enumerate(local):
        graph.add_node(node, pose)
        if node:
            dist = math.hypot(pose.x - local[node - 1].x, pose.y - local[node - 1].y)
            s = config.odom_sigma_m + config.odom_sigma_per_m * dist
            sigma = Sigmas(s, s, config.odom_sigma_rad + 0.01 * dist)
            chain_sigmas.append([sigma.x_m, sigma.y_m, sigma.theta_rad])
            graph.add_constraint(node - 1, node, pose.relative_to(local[node - 1]), sigma)
    sigmas_xyt = np.array(chain_sigmas)
    local_xyt = xyt(local)
    estimate = graph.optimize()
    gate = ClosureGate(config)
    pcm = ConsistentClosures(ConsistencyModel())
    path = np.arange(len(local), dtype=np.float64) * STEP_M
    loop_sigmas = Sigmas(0.035, 0.035, config.loop_sigma_rad)
    book = ClosureBook(graph, pcm)  # as the graph SLAM holds them
    for old, new, relative in closures_of(truth, wrong=wrong):
        corrected = estimate[old].compose(relative)
        closure = Closure(old, new, relative, corrected.compose(estimate[new].inverse()))
        gate.expire(new)
        passed, _ = gate.offer(closure)
        book.add(passed, local_xyt, path, loop_sigmas)
        if not passed:
            continue
        before = xyt([estimate[k] for k in range(len(local))])
        estimate = graph.optimize(extra_iterations=4)
        after = xyt([estimate[k] for k in range(len(local))])
        rise = stretch_increase(before, after, local_xyt, sigmas_xyt)
        if stretch_check and rise > config.stretch_chi2:
            book.withdraw_batch(loop_sigmas)
            estimate = graph.optimize(extra_iterations=4)
    lap = len(truth) // 2
    worst = 0.0
    for new in range(lap, len(truth)):
        if truth[new].y == 0.0 and 40.0 <= truth[new].x <= 50.0:
            drawn = estimate[new].relative_to(estimate[new - lap])
            true = truth[new].relative_to(truth[new - lap])
            worst = max(worst, math.hypot(drawn.x - true.x, drawn.y - true.y))
    off = {i for i, c in enumerate(book.offered) if (c.old_node - c.new_node) % lap}
    return worst, len(book.held & off), len(book.held - off)


def test_closures_that_agree_but_stretch_the_chain_are_withdrawn() -> None:
    truth = ring()
    # The hard case is hard: PCM holds every wrong closure, and the map is bent by about
    # the period there.
    worst_without, wrong_without, true_without = solve(truth, stretch_check=False)
    assert wrong_without >= 5 and worst_without > 0.75 * PERIOD_M
    worst, wrong_kept, true_kept = solve(truth, stretch_check=True)
    assert wrong_kept == 0
    assert true_kept == true_without  # the true closures stay
    # The map is drawn as if those closures had never been found: with the chain's drift over
    # the 30-40 m since the last true closure, not bent by a period.
    worst_true_only, _, _ = solve(truth, stretch_check=False, wrong=False)
    assert worst < 0.5 * worst_without
    assert abs(worst - worst_true_only) < 0.05


def test_chain_chi2_is_zero_on_the_chain_and_grows_with_a_stretch() -> None:
    local = np.array([[x, 0.0, 0.0] for x in np.arange(0.0, 5.0, 1.0)])
    sigmas = np.full((4, 3), 0.1)
    assert np.allclose(chain_chi2(local, local, sigmas), 0.0)
    # A rigid move of the whole chain stretches nothing.
    moved = local + np.array([3.0, -1.0, 0.0])
    assert np.allclose(chain_chi2(moved, local, sigmas), 0.0, atol=1e-18)
    stretched = local.copy()
    stretched[2:, 0] += 0.2  # the edge from node 1 to 2 is 0.2 m long: 2 sigmas, chi2 4
    chi2 = chain_chi2(stretched, local, sigmas)
    assert np.allclose(chi2, [0.0, 4.0, 0.0, 0.0])
    assert math.isclose(stretch_increase(local, stretched, local, sigmas), 4.0)


def test_withdraw_restores_the_set_and_vetoes_the_closure() -> None:
    local = np.array([[x, 0.0, 0.0] for x in np.arange(0.0, 20.0, 1.0)])
    path = np.arange(20.0)
    pcm = ConsistentClosures()
    first = pcm.offer(0, 12, np.array([12.0, 0.0, 0.0]), local, path)
    assert first.added == [0]
    second = pcm.offer(1, 13, np.array([12.0, 0.0, 0.0]), local, path)
    assert second.added == [1] and pcm.accepted == {0, 1}
    pcm.withdraw(second, [1])
    assert pcm.accepted == {0}
    # The vetoed closure is consistent with nothing now: one that agrees with it and not
    # with the held one does not bring it back.
    third = pcm.offer(2, 14, np.array([12.0, 0.0, 0.0]), local, path)
    assert third.added == [2] and pcm.accepted == {0, 2}
