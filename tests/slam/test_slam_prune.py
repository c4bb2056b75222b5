"""Keyframes in an area already mapped are not added to the graph: a robot circling a known
room, or standing in it, does not grow the graph without bound (`GraphConfig.prune_keyframes`),
and the map and trajectory stay as good as with every keyframe kept."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
from slam_synthetic import ROOM_SEGMENTS, SyntheticRun
from slam_worlds import drive, scan_at

from botlab.types import Pose2D
from server.slam import persist
from server.slam.config import MAEBOT_NODE
from server.slam.graphslam import GraphSlam

CONFIG = MAEBOT_NODE.with_overrides({"map_size_pixels": "800", "map_size_meters": "20"})
"""The node's sensor settings at 2.5 cm cells (quicker)."""
LAP = [(-2.2, -1.5), (2.3, -1.5), (2.3, 1.5), (-2.2, 1.5)]
"""A 15 m lap around the 6 m x 4 m room's boxes and pillar."""
LAPS = 4


@pytest.fixture(scope="module")
def circling() -> SyntheticRun:
    return drive(ROOM_SEGMENTS, [*LAP * LAPS, LAP[0]], speed_m_s=0.8)


@dataclass
class PrunedRun:
    """Graph SLAM with pruning over the circling drive, checkpointed on its last lap."""

    slam: GraphSlam
    nodes: list[int]
    cut: int
    """Scans before the checkpoint (the front end then follows an old keyframe)."""
    checkpoint: persist.SlamSnapshot
    merged_at_cut: int
    anchor_at_cut: int | None
    keyframes_at_cut: int
    poses_after_cut: list[Pose2D]


@pytest.fixture(scope="module")
def pruned(circling: SyntheticRun, tmp_path_factory: pytest.TempPathFactory) -> PrunedRun:
    cut = len(circling.scans) - 20
    path = tmp_path_factory.mktemp("prune") / "slam.ckpt"
    state: dict[str, int | None] = {}

    def at_cut(slam: GraphSlam) -> None:
        # Written to a file and read back, as the live node's checkpoint is.
        persist.write(persist.snapshot(slam, mode="full_slam", map_path="", now_s=0.0), path)
        state.update(merged=slam.stats.keyframes_merged, anchor=slam.anchor_node)
        state.update(keyframes=len(slam.keyframes))

    slam, nodes, poses = run(True, circling, checkpoint_at=(cut, at_cut))
    merged, keyframes = state["merged"], state["keyframes"]
    assert merged is not None and keyframes is not None
    return PrunedRun(
        slam, nodes, cut, persist.read(path), merged, state["anchor"], keyframes, poses[cut:]
    )


def run(
    config_prune: bool,
    data: SyntheticRun,
    checkpoint_at: tuple[int, Callable[[GraphSlam], None]] | None = None,
) -> tuple[GraphSlam, list[int], list[Pose2D]]:
    """Graph SLAM over `data`; the node count and the pose after every scan
    (`checkpoint_at`: (k, f) calls f(slam) after the first k scans)."""
    config = CONFIG.with_overrides({"graph.prune_keyframes": str(config_prune).lower()})
    slam = GraphSlam(config, initial_pose=data.truth[0])
    nodes, poses = [], []
    for k, (scan, odom) in enumerate(zip(data.scans, data.odometry, strict=True)):
        if checkpoint_at is not None and k == checkpoint_at[0]:
            checkpoint_at[1](slam)
        poses.append(slam.update(scan, odom))
        nodes.append(len(slam.keyframes))
    return slam, nodes, poses


def distance_to_walls(xy: np.ndarray) -> np.ndarray:
    """(N,) distance of each point to the room's nearest wall segment, m."""
    a, b = ROOM_SEGMENTS[None, :, :2], ROOM_SEGMENTS[None, :, 2:]
    p = xy[:, None, :]
    ab = b - a
    s = np.clip(((p - a) * ab).sum(axis=2) / np.maximum((ab * ab).sum(axis=2), 1e-12), 0.0, 1.0)
    return np.sqrt(((p - (a + s[:, :, None] * ab)) ** 2).sum(axis=2)).min(axis=1)


def wall_share(slam: GraphSlam) -> float:
    """Share of the map's occupied cells within two cells of a true wall."""
    grid = slam.occupancy_grid()
    rows, cols = np.nonzero(grid.cells > 50)
    cell = grid.cell_size_m
    xy = np.column_stack(
        (grid.origin_x_m + (cols + 0.5) * cell, grid.origin_y_m + (rows + 0.5) * cell)
    )
    return float((distance_to_walls(xy) <= 2 * cell).mean())


def errors_m(slam: GraphSlam, data: SyntheticRun) -> np.ndarray:
    poses = slam.trajectory()
    return np.array(
        [math.hypot(p.x - t.x, p.y - t.y) for p, t in zip(poses, data.truth, strict=True)]
    )


def test_circling_a_known_room_adds_no_keyframes(circling: SyntheticRun, pruned: PrunedRun) -> None:
    slam, nodes = pruned.slam, pruned.nodes
    kept, kept_nodes, _ = run(False, circling)
    per_lap = len(circling.scans) // LAPS
    first_lap = nodes[per_lap]
    # Without pruning every lap adds about as many nodes as the first ...
    assert kept_nodes[-1] >= (LAPS - 0.5) * kept_nodes[per_lap]
    # ... with it a second pass is kept (its loop closures carry what the graph learns from
    # a return), and the later laps add (next to) none: their scans are merged into the
    # keyframes of the first two.
    assert nodes[-1] <= nodes[2 * per_lap] + 5 <= 2 * first_lap + 10
    assert slam.stats.keyframes_merged >= (LAPS - 2.5) * first_lap
    # The map and the trajectory as good as with every keyframe kept.
    err, err_kept = errors_m(slam, circling), errors_m(kept, circling)
    assert float(np.sqrt((err**2).mean())) <= 1.25 * float(np.sqrt((err_kept**2).mean())) + 0.005
    assert err[-per_lap:].max() <= 0.05
    assert wall_share(slam) >= wall_share(kept) - 0.02 and wall_share(slam) >= 0.9


def test_standing_in_a_known_room_adds_no_keyframes() -> None:
    # A short drive to map the room, then two minutes standing still (the scans go on).
    data = drive(ROOM_SEGMENTS, [(-2.2, -1.5), (2.3, -1.5), (2.3, 1.5)], speed_m_s=0.8)
    end = data.truth[-1]
    rng = np.random.default_rng(2)
    stand_t = [end.t + 0.125 * (k + 1) for k in range(960)]
    scans = data.scans + [
        scan_at(ROOM_SEGMENTS, Pose2D(end.x, end.y, end.theta, t), noise_m=0.005, rng=rng)
        for t in stand_t
    ]
    odom_end = data.odometry[-1]
    odometry = data.odometry + [Pose2D(odom_end.x, odom_end.y, odom_end.theta, t) for t in stand_t]
    truth = data.truth + [Pose2D(end.x, end.y, end.theta, t) for t in stand_t]
    standing = SyntheticRun(scans, odometry, truth)
    slam, nodes, _ = run(True, standing)
    _, kept_nodes, _ = run(False, standing)
    driven = len(data.scans)
    assert kept_nodes[-1] >= kept_nodes[driven - 1] + 10  # a keyframe every 10 s before
    assert nodes[-1] == nodes[driven - 1]
    assert slam.stats.keyframes_pruned >= 10
    final = slam.trajectory()[-1]
    assert math.hypot(final.x - end.x, final.y - end.y) <= 0.03


def test_a_checkpoint_taken_while_merged_resumes_on_the_old_keyframe(
    circling: SyntheticRun, pruned: PrunedRun
) -> None:
    assert pruned.merged_at_cut > 0
    assert pruned.anchor_at_cut is not None and pruned.anchor_at_cut < pruned.keyframes_at_cut - 1
    persist.check(pruned.checkpoint)
    fresh = GraphSlam(pruned.slam.config)
    persist.restore(fresh, pruned.checkpoint)
    assert fresh.anchor_node == pruned.anchor_at_cut
    tail = zip(circling.scans[pruned.cut :], circling.odometry[pruned.cut :], strict=True)
    for (scan, odom), going_on in zip(tail, pruned.poses_after_cut, strict=True):
        resumed = fresh.update(scan, odom)
        assert math.hypot(going_on.x - resumed.x, going_on.y - resumed.y) < 0.01
