"""Loops found after metres of drift, and no wrong ones: the loop search grows with the path
since the last closure, and a closure that asks for a large correction moves the graph only
once a later closure agrees with it (`ClosureGate`)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from slam_worlds import loop_world
from test_slam_graph import hits_of, render, twin_corridors

from botlab.types import Pose2D
from server.slam.config import GraphConfig
from server.slam.graphslam import (
    Closure,
    ClosureGate,
    RejectedSearches,
    loop_search,
    verify_loop,
)
from server.slam.grid import OCCUPIED_BELIEF
from server.slam.matcher import Match, Window, search

CONFIG = GraphConfig()


def correction(match: Match, estimate: Pose2D) -> Pose2D:
    """How the match would move the estimate (map frame)."""
    return Pose2D(match.x_m, match.y_m, match.theta_rad).compose(estimate.inverse())


def test_the_loop_search_grows_with_the_path_since_the_last_closure() -> None:
    near_radius, near = loop_search(CONFIG, 0.0)
    far_radius, far = loop_search(CONFIG, 200.0)
    assert near_radius == CONFIG.loop_radius_m and near.xy_m == CONFIG.loop_window_m
    assert far.xy_m > 5.0 and far_radius >= far.xy_m and far.theta_rad > near.theta_rad
    # Bounded: the search stays affordable live.
    assert loop_search(CONFIG, 1e6)[1].xy_m == CONFIG.loop_max_window_m


def test_a_loop_is_found_after_5_m_of_drift() -> None:
    world = loop_world() + 0.011  # walls off the cell boundaries, as real walls are
    # The first lap along the south corridor of the ring, mapped right.
    first_lap = render([Pose2D(x, -0.2) for x in np.arange(0.0, 12.5, 0.5)], world, 0.025)
    here = Pose2D(6.0, -0.2, 0.0)  # back there on a later lap ...
    estimate = Pose2D(9.0, 3.8, 0.03)  # ... with 5 m of drift in the estimate
    hits = hits_of(world, here)
    radius, window = loop_search(CONFIG, 180.0)  # 180 m since the last closure
    assert radius >= 5.0
    match, verdict = verify_loop(
        first_lap, hits, (estimate.x, estimate.y, estimate.theta), window, CONFIG
    )
    assert verdict == "accepted" and match is not None
    assert abs(match.x_m - here.x) < 0.03 and abs(match.y_m - here.y) < 0.03
    # The score bound of the search prunes, never changes, what it finds.
    unbounded = dataclasses.replace(CONFIG, loop_max_grid_score=math.inf)
    same, verdict = verify_loop(
        first_lap, hits, (estimate.x, estimate.y, estimate.theta), window, unbounded
    )
    assert verdict == "accepted" and same == match
    # The fixed 2.5 m reach the search had before does not get there.
    fixed = Window(2.5, window.theta_rad)
    old, _ = verify_loop(first_lap, hits, (estimate.x, estimate.y, estimate.theta), fixed, CONFIG)
    assert old is None or abs(old.y_m - here.y) > 1.0


def test_a_planted_wrong_closure_is_rejected() -> None:
    world = twin_corridors()
    # An old pass through the south corridor only; the robot is in the north one, its
    # estimate right, the loop window wide (long since the last closure).
    south = render([Pose2D(x, 0.0) for x in np.arange(1.0, 11.0, 0.5)], world, 0.025)
    north = render([Pose2D(x, 3.0) for x in np.arange(1.0, 11.0, 0.5)], world, 0.025)
    gate = ClosureGate(CONFIG)
    # A window that reaches the other corridor, 3 m away, but not the door pattern's period
    # along it (4 m: a shift by it is ambiguous and rejected before the gate).
    window = Window(3.2, 0.1)
    wrong_pose = Pose2D(6.1, 3.0, 0.0)
    hits = hits_of(world, wrong_pose)
    # Looking twice as far as the window (`loop_ambiguity_reach`) finds the door pattern's
    # period along the south corridor: the place is ambiguous, rejected before the gate.
    none, verdict = verify_loop(south, hits, (6.1, 3.0, 0.0), window, CONFIG)
    assert none is None and verdict == "ambiguous"
    # Without that look beyond the window the scan fits the south corridor as well as its
    # own: verification alone takes it, and the gate is what stops it.
    within = dataclasses.replace(CONFIG, loop_ambiguity_reach=1.0)
    wrong, verdict = verify_loop(south, hits, (6.1, 3.0, 0.0), window, within)
    assert verdict == "accepted" and wrong is not None and abs(wrong.y_m) < 0.05
    planted = Closure(0, 10, Pose2D(), correction(wrong, wrong_pose))
    assert gate.offer(planted) == ([], 0)  # a 3 m correction waits for another closure
    # The next keyframe closes against the north corridor (the right place, no correction).
    right_pose = Pose2D(6.6, 3.0, 0.0)
    right, verdict = verify_loop(
        north, hits_of(world, right_pose), (6.6, 3.0, 0.0), Window(0.3, 0.1), CONFIG
    )
    assert verdict == "accepted" and right is not None
    good = Closure(1, 11, Pose2D(), correction(right, right_pose))
    accepted, rejected = gate.offer(good)
    assert accepted == [good] and rejected == 1  # the planted one never moves the graph
    assert gate.pending is None


def test_a_large_correction_passes_when_a_second_closure_agrees() -> None:
    gate = ClosureGate(CONFIG)
    first = Closure(0, 10, Pose2D(), Pose2D(4.0, -3.0, 0.1))
    second = Closure(1, 11, Pose2D(), Pose2D(4.1, -2.95, 0.11))
    assert gate.offer(first) == ([], 0)
    assert gate.offer(second) == ([first, second], 0)
    # Unconfirmed, it expires.
    lone = Closure(2, 20, Pose2D(), Pose2D(-3.0, 0.0, 0.0))
    assert gate.offer(lone) == ([], 0)
    assert gate.expire(20 + CONFIG.loop_confirm_keyframes) == 0
    assert gate.expire(21 + CONFIG.loop_confirm_keyframes) == 1 and gate.pending is None


def test_a_rejected_loop_search_is_not_asked_again_until_the_place_or_the_drift_changes() -> None:
    config = dataclasses.replace(CONFIG, loop_retry_m=1.0, loop_retry_rad=0.5)  # off by default
    memory = RejectedSearches(config)
    candidate = Pose2D(10.0, 5.0, 1.0)
    asked = Pose2D(1.0, 0.5, 0.1)  # the keyframe, seen from the candidate
    here = candidate.compose(asked)
    assert not memory.repeats((3, 0), candidate, here, 4.0)  # never asked
    memory.note((3, 0), 120, asked, 4.0)
    assert memory.node((3, 0)) == 120
    # The next keyframe, a little farther along, over a slightly wider window: the same search.
    step = here.compose(Pose2D(0.3, 0.0, 0.05))
    assert memory.repeats((3, 0), candidate, step, 4.01)
    # Another chain, another place, another heading, or a drift grown by more than the
    # retry distance: searched again.
    assert not memory.repeats((4, 0), candidate, step, 4.0)
    far = here.compose(Pose2D(config.loop_retry_m + 0.1, 0.0, 0.0))
    assert not memory.repeats((3, 0), candidate, far, 4.0)
    turned = here.compose(Pose2D(0.0, 0.0, config.loop_retry_rad + 0.1))
    assert not memory.repeats((3, 0), candidate, turned, 4.0)
    assert not memory.repeats((3, 0), candidate, step, 4.0 + config.loop_retry_m + 0.1)
    # Seen from the candidate: the graph moving both rigidly changes nothing.
    moved = Pose2D(-3.0, 2.0, 0.7)
    assert memory.repeats((3, 0), moved.compose(candidate), moved.compose(step), 4.0)
    memory.clear()  # a closure moved the graph
    assert not memory.repeats((3, 0), candidate, step, 4.0)
    # Off: every search is made.
    off = RejectedSearches(dataclasses.replace(config, loop_retry_m=0.0))
    off.note((3, 0), 120, asked, 4.0)
    assert not off.repeats((3, 0), candidate, here, 4.0)


def test_the_score_bound_prunes_the_loop_search_and_rejects_what_cannot_pass() -> None:
    world = loop_world() + 0.011
    first_lap = render([Pose2D(x, -0.2) for x in np.arange(0.0, 12.5, 0.5)], world, 0.025)
    here = Pose2D(6.0, -0.2, 0.0)
    hits = hits_of(world, here)
    window = Window(3.0, 0.2)
    start = (here.x + 1.0, here.y + 0.5, 0.05)
    kwargs = {"ambiguity_m": 0.15, "refine": False, "occupied_threshold": OCCUPIED_BELIEF}
    free = search(first_lap, *hits, start, window, **kwargs)
    assert free.grid_score is not None and free.grid_score < 0.5
    bounded = search(first_lap, *hits, start, window, max_grid_score=0.7, **kwargs)
    assert bounded == free  # the best and the ambiguity are exact under the bound
    # A bound below the best: no pose of the window is looked at further.
    none = search(first_lap, *hits, start, window, max_grid_score=free.grid_score * 0.9, **kwargs)
    assert none.grid_score == math.inf
    # A scan from a place the old map never saw cannot pass: rejected before the fit.
    elsewhere = hits_of(world, Pose2D(1.0, 6.0, 1.2))
    wide = Window(6.0, 0.35)
    match, verdict = verify_loop(first_lap, elsewhere, (6.0, -0.2, 0.0), wide, CONFIG)
    assert match is None and verdict == "poor"
