"""Closures that disagree with the others never bend the map: pairwise consistency (PCM,
Mangelson et al. 2018) over the closures and the odometry chain, on a corridor ring whose
doors repeat every 4 m (perceptual aliasing: a stretch of the second lap matches the first lap
one door further on)."""

from __future__ import annotations

import math

import numpy as np
from slam_synthetic import corridor_ring, xyt
from slam_synthetic import drifted as drifted_by

from botlab.types import Pose2D
from server.slam.config import GraphConfig
from server.slam.consistency import (
    ConsistencyModel,
    ConsistentClosures,
    greedy_clique,
    pairwise_distance2,
    se2_compose,
    se2_inverse,
)
from server.slam.graphslam import Closure, ClosureBook, ClosureGate
from server.slam.posegraph import PoseGraph, Sigmas

PERIOD_M = 4.0
"""The doors' pitch along the corridor: a scan there fits the map as well one period on."""


def ring() -> list[Pose2D]:
    """True keyframe poses around a 20 m x 4 m corridor ring, twice."""
    return corridor_ring(20.0, 4.0)


def drifted(truth: list[Pose2D]) -> list[Pose2D]:
    """The front end's chain: 1 % scale error and 0.004 rad/m heading drift."""
    return drifted_by(truth, 1.01, 0.004)


def closures_of(truth: list[Pose2D]) -> tuple[list[tuple[int, int, Pose2D]], set[int]]:
    """Closures from the second lap to the first, every 4th keyframe; along the south
    corridor's doors (x in 8..14 m) the match lands one door further on (wrong)."""
    lap = len(truth) // 2
    out: list[tuple[int, int, Pose2D]] = []
    wrong: set[int] = set()
    for new in range(lap + 8, 2 * lap, 4):
        old = new - lap
        here = truth[new]
        if here.y == 0.0 and 8.0 <= here.x <= 14.0:
            # The same doors one period on: the scan fits node `shifted` as it fits `old`.
            shifted = old + round(PERIOD_M / 0.25)
            wrong.add(len(out))
            out.append((shifted, new, here.relative_to(truth[old])))
        else:
            out.append((old, new, here.relative_to(truth[old])))
    return out, wrong


def solve(truth: list[Pose2D], *, pcm: bool) -> tuple[float, set[int]]:
    """The closures through `ClosureGate` (as the graph SLAM offers them) and, with `pcm`,
    `ConsistentClosures`, into a `PoseGraph`. Returns how far apart the two passes are drawn
    at worst (each second-lap keyframe against the first-lap one at the same place, m) and
    the wrong closures the graph holds."""
    local = drifted(truth)
    config = GraphConfig()
    graph = PoseGraph(robust_k=config.robust_k)
    for node, pose in enumerate(local):
        graph.add_node(node, pose)
        if node:
            dist = math.hypot(*(pose.x - local[node - 1].x, pose.y - local[node - 1].y))
            s = config.odom_sigma_m + config.odom_sigma_per_m * dist
            graph.add_constraint(
                node - 1, node, pose.relative_to(local[node - 1]), Sigmas(s, s, 0.003 + 0.01 * dist)
            )
    estimate = graph.optimize()
    gate = ClosureGate(config)
    pcm_set = ConsistentClosures(ConsistencyModel())
    path = np.arange(len(local), dtype=np.float64) * 0.25
    sigmas = Sigmas(0.035, 0.035, config.loop_sigma_rad)
    book = ClosureBook(graph, pcm_set if pcm else None)  # as the graph SLAM holds them
    for old, new, relative in closures_of(truth)[0]:
        corrected = estimate[old].compose(relative)
        closure = Closure(old, new, relative, corrected.compose(estimate[new].inverse()))
        gate.expire(new)
        passed, _ = gate.offer(closure)
        book.add(passed, xyt(local), path, sigmas)
        if passed:
            estimate = graph.optimize(extra_iterations=4)
    lap = len(truth) // 2
    worst = 0.0
    for new in range(lap, 2 * lap):  # the second pass drawn where the first one is
        drawn = estimate[new].relative_to(estimate[new - lap])
        true = truth[new].relative_to(truth[new - lap])
        worst = max(worst, math.hypot(drawn.x - true.x, drawn.y - true.y))
    wrong_ids = {
        i for i, c in enumerate(book.offered) if (c.old_node - c.new_node) % (len(truth) // 2)
    }
    return worst, book.held & wrong_ids


def test_wrong_closures_from_repeated_doors_do_not_bend_the_map() -> None:
    truth = ring()
    # The hard case is hard: the wrong closures agree with each other, so `ClosureGate` lets
    # them through, and the Huber kernel alone lets them bend the map.
    worst_without, wrong_without = solve(truth, pcm=False)
    assert wrong_without and worst_without > 0.5
    worst, wrong_kept = solve(truth, pcm=True)
    assert not wrong_kept
    assert worst < 0.1


def test_pairwise_distance_tells_a_closure_one_period_off() -> None:
    truth = ring()
    local = xyt(drifted(truth))
    path = np.arange(len(truth), dtype=np.float64) * 0.25
    (closures, wrong) = closures_of(truth)
    old = np.array([c[0] for c in closures])
    new = np.array([c[1] for c in closures])
    z = np.array([[c[2].x, c[2].y, c[2].theta] for c in closures])
    first_wrong = min(wrong)
    d2 = pairwise_distance2(
        (int(old[first_wrong]), int(new[first_wrong]), z[first_wrong]),
        old,
        new,
        z,
        local,
        path,
        ConsistencyModel(),
    )
    chi2 = ConsistencyModel().chi2
    # The true closures just before it (a few metres of chain) disagree with it, the other
    # wrong ones agree (the same shift).
    assert (d2[first_wrong - 3 : first_wrong] > chi2).all()
    assert all(d2[w] <= chi2 for w in wrong)
    # True closures agree with each other along the whole ring.
    right = [i for i in range(len(closures)) if i not in wrong]
    r = right[0]
    d2r = pairwise_distance2(
        (int(old[r]), int(new[r]), z[r]), old, new, z, local, path, ConsistencyModel()
    )
    assert (d2r[right] <= chi2).all()


def test_se2_helpers_invert_and_compose() -> None:
    rng = np.random.default_rng(3)
    a = rng.normal(size=(5, 3))
    ident = se2_compose(a, se2_inverse(a))
    assert np.allclose(ident, 0.0, atol=1e-12)
    p, q = Pose2D(*a[0]), Pose2D(*a[1])
    assert np.allclose(se2_compose(a[0], a[1])[:2], [p.compose(q).x, p.compose(q).y])


def test_a_larger_consistent_set_withdraws_an_early_closure() -> None:
    # Five nodes on a straight chain; the first closure offered is wrong (2 m off), the next
    # two agree with each other and not with it: they replace it.
    local = np.array([[x, 0.0, 0.0] for x in np.arange(0.0, 20.0, 1.0)])
    path = np.arange(20.0)
    pcm = ConsistentClosures()

    def right(i: int, j: int) -> np.ndarray:
        return np.array([j - i, 0.0, 0.0])

    first = pcm.offer(0, 12, right(0, 12) + np.array([2.0, 0.0, 0.0]), local, path)
    assert first.added == [0] and not first.rejected
    second = pcm.offer(1, 13, right(1, 13), local, path)
    assert second.rejected and second.added == []
    third = pcm.offer(2, 14, right(2, 14), local, path)
    assert third.added == [1, 2] and third.removed == [0]
    assert pcm.accepted == {1, 2}


def test_greedy_clique_holds_its_seed() -> None:
    adj = np.eye(4, dtype=bool)
    for a, b in ((0, 1), (1, 2), (0, 2), (2, 3)):
        adj[a, b] = adj[b, a] = True
    assert sorted(greedy_clique(adj, [3], np.arange(4))) == [2, 3]
    assert sorted(greedy_clique(adj, [0], np.arange(4))) == [0, 1, 2]
