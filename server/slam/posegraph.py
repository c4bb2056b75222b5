"""The pose graph: keyframe poses, relative-pose constraints, optimised with GTSAM's iSAM2.

Nodes are planar poses (gtsam.Pose2). Constraints between two nodes are `BetweenFactorPose2`s
with diagonal noise; loop closures get a robust Huber kernel, so that a wrong closure that
slipped through verification pulls with a bounded force (a Cauchy kernel would also bound it,
but its weight vanishes for the large residual of a true closure after a long drift, so the
graph would not move). The first node is held by a tight prior
(the map frame is fixed by it). iSAM2 (Kaess et al. 2012) re-linearises only what a new
factor touches, so adding a keyframe costs little and a loop closure costs one update.

Pure: gtsam and dataclasses; no I/O.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import gtsam
import numpy as np

from botlab.types import Pose2D, wrap_angle

PRIOR_SIGMA = (1e-4, 1e-4, 1e-5)
"""Std of the prior holding the first node (x m, y m, theta rad)."""


@dataclass(frozen=True)
class Sigmas:
    """Standard deviations of a constraint: x, y m (in the first node's frame), theta rad."""

    x_m: float
    y_m: float
    theta_rad: float


def _to_gtsam(pose: Pose2D) -> gtsam.Pose2:
    return gtsam.Pose2(pose.x, pose.y, pose.theta)


def _from_gtsam(pose: gtsam.Pose2, t_s: float) -> Pose2D:
    return Pose2D(float(pose.x()), float(pose.y()), wrap_angle(float(pose.theta())), t_s)


class PoseGraph:
    """Keyframe poses and constraints.

    Args:
        robust_k: Scale of the Huber kernel of robust constraints (whitened units).
        relinearize_threshold: iSAM2's relinearisation threshold.
    """

    def __init__(self, *, robust_k: float = 3.0, relinearize_threshold: float = 0.01) -> None:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(relinearize_threshold)
        params.relinearizeSkip = 1
        self._isam = gtsam.ISAM2(params)
        self._pending = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        self._robust_k = robust_k
        self._times: dict[int, float] = {}
        self._estimate: dict[int, Pose2D] = {}
        self.constraints = 0
        self.loop_constraints = 0
        self._pending_keys: list[object | None] = []  # per pending factor: its key, if any
        self._factor_of: dict[object, int] = {}  # a keyed factor's index in iSAM2
        self._remove: list[int] = []
        self._robust_keys: set[object] = set()

    def __len__(self) -> int:
        return len(self._times)

    def __contains__(self, node: int) -> bool:
        return node in self._times

    def add_node(self, node: int, initial: Pose2D) -> None:
        """A new node with its initial estimate; the first one is fixed at it by a prior."""
        if node in self._times:
            raise ValueError(f"node {node} exists")
        self._pending_values.insert(node, _to_gtsam(initial))
        if not self._times:
            noise = gtsam.noiseModel.Diagonal.Sigmas(np.array(PRIOR_SIGMA))
            self._pending.add(gtsam.PriorFactorPose2(node, _to_gtsam(initial), noise))
            self._pending_keys.append(None)
        self._times[node] = initial.t
        self._estimate[node] = initial

    def add_constraint(
        self,
        first: int,
        second: int,
        relative: Pose2D,
        sigmas: Sigmas,
        *,
        robust: bool = False,
        key: object | None = None,
    ) -> None:
        """Constrain `second` to sit at `relative` in `first`'s frame; a constraint with a
        `key` can be taken out again (`remove_constraint`).

        Raises:
            ValueError: for an unknown node, a non-finite value or a key in use.
        """
        if key is not None and (key in self._factor_of or key in self._pending_keys):
            raise ValueError(f"constraint key {key!r} in use")
        if first not in self._times or second not in self._times:
            raise ValueError(f"constraint between unknown nodes {first}, {second}")
        values = (relative.x, relative.y, relative.theta, sigmas.x_m, sigmas.y_m, sigmas.theta_rad)
        if not all(math.isfinite(v) for v in values):
            raise ValueError("non-finite constraint")
        base = gtsam.noiseModel.Diagonal.Sigmas(
            np.array([sigmas.x_m, sigmas.y_m, sigmas.theta_rad])
        )
        noise: gtsam.noiseModel.Base = base
        if robust:
            kernel = gtsam.noiseModel.mEstimator.Huber.Create(self._robust_k)
            noise = gtsam.noiseModel.Robust.Create(kernel, base)
        self._pending.add(gtsam.BetweenFactorPose2(first, second, _to_gtsam(relative), noise))
        self._pending_keys.append(key)
        self.constraints += 1
        if robust:
            self.loop_constraints += 1
            if key is not None:
                self._robust_keys.add(key)

    def remove_constraint(self, key: object) -> None:
        """Take the constraint added with `key` out of the graph (at the next optimisation).

        Raises:
            KeyError: for a key not in the graph.
        """
        if key in self._pending_keys:
            index = self._pending_keys.index(key)
            kept = gtsam.NonlinearFactorGraph()
            for i in range(self._pending.size()):
                if i != index:
                    kept.add(self._pending.at(i))
            self._pending = kept
            self._pending_keys.pop(index)
        else:
            self._remove.append(self._factor_of.pop(key))
        self.constraints -= 1
        if key in self._robust_keys:
            self._robust_keys.discard(key)
            self.loop_constraints -= 1

    def _flush(self) -> None:
        if not (self._pending.size() or self._pending_values.size() or self._remove):
            return
        result = self._isam.update(self._pending, self._pending_values, self._remove)
        for key, index in zip(self._pending_keys, result.getNewFactorsIndices(), strict=True):
            if key is not None:
                self._factor_of[key] = int(index)
        self._pending = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        self._pending_keys = []
        self._remove = []

    def optimize(self, extra_iterations: int = 0) -> dict[int, Pose2D]:
        """Add what is pending to iSAM2 and return every node's estimate (map frame)."""
        self._flush()
        for _ in range(extra_iterations):
            self._isam.update()
        result = self._isam.calculateEstimate()
        self._estimate = {
            node: _from_gtsam(result.atPose2(node), t) for node, t in self._times.items()
        }
        return dict(self._estimate)

    def optimize_latest(self, node: int) -> Pose2D:
        """Add what is pending to iSAM2 and return the estimate of `node` alone (cheaper)."""
        self._flush()
        pose = _from_gtsam(self._isam.calculateEstimatePose2(node), self._times[node])
        self._estimate[node] = pose
        return pose

    def estimate(self, node: int) -> Pose2D:
        """The last optimised (or initial) estimate of a node."""
        return self._estimate[node]
