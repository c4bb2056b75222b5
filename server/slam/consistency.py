"""Pairwise consistency of loop closures (PCM, Mangelson, Dominguez, Eustice and Everett,
"Pairwise Consistent Measurement Set Maximization for Robust Multi-robot Map Merging",
ICRA 2018), incremental and greedy.

Two closures a (old node i_a, new node j_a, measured z_a: j_a in i_a's frame) and b are
consistent when the loop of transforms they close with the odometry chain is near the
identity:

    e = (z_a ⊕ o(j_a, j_b))⁻¹ ⊕ (o(i_a, i_b) ⊕ z_b)

where o(p, q) is q's pose in p's frame along the front end's own chain (its local poses).
Its squared Mahalanobis distance, with the closures' noise and the chain's drift (growing
with the path between the two nodes), is compared with a chi-square bound on 3 degrees of
freedom. Of all closures offered, the largest set whose members are consistent with each
other (a clique of the consistency graph, found greedily) is what the graph holds: a closure
that disagrees with the others never bends the map, and one accepted early is withdrawn when
a larger set agrees against it.

Pure: numpy and dataclasses in and out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

F64 = npt.NDArray[np.float64]
BOOL = npt.NDArray[np.bool_]

CHI2_3DOF_99 = 11.345
"""The chi-square distribution's 99 % quantile on 3 degrees of freedom."""


@dataclass(frozen=True)
class ConsistencyModel:
    """Noise of closures and of the odometry chain for the consistency test.

    Attributes:
        closure_sigma_m: Std of a closure's translation, m.
        closure_sigma_rad: Std of a closure's heading, rad.
        chain_sigma_m: Std of the chain's translation between two nodes, m ...
        chain_sigma_per_m: ... plus this per metre of path between them.
        chain_sigma_rad: Std of the chain's heading between two nodes, rad ...
        chain_sigma_rad_per_m: ... plus this per metre of path between them (rad/m).
        chi2: Bound on the squared Mahalanobis distance of the loop (3 degrees of freedom).
    """

    closure_sigma_m: float = 0.05
    closure_sigma_rad: float = 0.02
    chain_sigma_m: float = 0.08
    chain_sigma_per_m: float = 0.02
    chain_sigma_rad: float = 0.03
    chain_sigma_rad_per_m: float = 0.001
    chi2: float = CHI2_3DOF_99


def se2_compose(a: F64, b: F64) -> F64:
    """a ⊕ b for poses (..., 3) as (x, y, theta)."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    th = np.remainder(a[..., 2] + b[..., 2] + np.pi, 2 * np.pi) - np.pi
    return np.stack([x, y, th], axis=-1)


def se2_inverse(a: F64) -> F64:
    """a⁻¹ for poses (..., 3)."""
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = -(c * a[..., 0] + s * a[..., 1])
    y = -(-s * a[..., 0] + c * a[..., 1])
    return np.stack([x, y, -a[..., 2]], axis=-1)


def pairwise_distance2(
    a: tuple[int, int, F64],
    old: npt.NDArray[np.int64],
    new: npt.NDArray[np.int64],
    z: F64,
    local: F64,
    path_m: F64,
    model: ConsistencyModel,
) -> F64:
    """Squared Mahalanobis distance of the loop closure `a` closes with each of `n` others.

    Args:
        a: (old node, new node, measured pose (3,) of new in old's frame).
        old, new: (n,) the others' nodes.
        z: (n, 3) the others' measured poses.
        local: (K, 3) every node's pose along the odometry chain (the front end's frame).
        path_m: (K,) path length from the start to every node, m.
        model: The noise model.

    Returns:
        (n,) squared distances (compare with `model.chi2`).
    """
    ia, ja, za = a
    o_i = se2_compose(se2_inverse(local[ia]), local[old])
    o_j = se2_compose(se2_inverse(local[ja]), local[new])
    via_a = se2_compose(np.broadcast_to(za, o_j.shape), o_j)
    via_b = se2_compose(o_i, z)
    e = se2_compose(se2_inverse(via_a), via_b)
    d_i = np.abs(path_m[old] - path_m[ia])
    d_j = np.abs(path_m[new] - path_m[ja])
    m = model
    s_i = m.chain_sigma_m + m.chain_sigma_per_m * d_i
    s_j = m.chain_sigma_m + m.chain_sigma_per_m * d_j
    r_i = m.chain_sigma_rad + m.chain_sigma_rad_per_m * d_i
    r_j = m.chain_sigma_rad + m.chain_sigma_rad_per_m * d_j
    lever_b = np.hypot(z[:, 0], z[:, 1])
    lever_j = np.hypot(o_j[:, 0], o_j[:, 1])
    var_xy = (
        2 * m.closure_sigma_m**2
        + s_i**2
        + s_j**2
        + (r_i * lever_b) ** 2
        + (m.closure_sigma_rad * lever_j) ** 2
    )
    var_th = 2 * m.closure_sigma_rad**2 + r_i**2 + r_j**2
    out: F64 = (e[:, 0] ** 2 + e[:, 1] ** 2) / var_xy + e[:, 2] ** 2 / var_th
    return out


def greedy_clique(adjacency: BOOL, seed: list[int], order: npt.NDArray[np.int64]) -> list[int]:
    """A clique of `adjacency` (n, n; symmetric, True on the diagonal) holding `seed` (a
    clique itself), grown greedily through `order`: each vertex consistent with all members
    so far joins."""
    members = list(seed)
    ok = np.ones(adjacency.shape[0], bool)
    for v in seed:
        ok &= adjacency[v]
    for v in order:
        v = int(v)
        if ok[v] and v not in members:
            members.append(v)
            ok &= adjacency[v]
    return members


@dataclass(frozen=True)
class Decision:
    """What to change in the graph after a closure was offered.

    Attributes:
        added: Closure ids to add to the graph (the offered one, and any earlier ones a
            larger consistent set now holds).
        removed: Closure ids to take out of the graph (no longer in the consistent set).
        rejected: True if the offered closure is not in the graph.
    """

    added: list[int]
    removed: list[int]
    rejected: bool


@dataclass
class ConsistentClosures:
    """The closures offered so far, their pairwise consistency and the set the graph holds.

    Args:
        model: The noise model of the consistency test.
    """

    model: ConsistencyModel = field(default_factory=ConsistencyModel)
    accepted: set[int] = field(default_factory=set)

    def __post_init__(self) -> None:
        self._old = np.zeros(0, np.int64)
        self._new = np.zeros(0, np.int64)
        self._z = np.zeros((0, 3))
        self._adj = np.zeros((0, 0), bool)

    def __len__(self) -> int:
        return int(self._old.size)

    def offer(self, old: int, new: int, z: F64, local: F64, path_m: F64) -> Decision:
        """Offer a verified closure (new node's pose `z` (3,) in old node's frame) given the
        odometry chain (`local` (K, 3), `path_m` (K,), K > both nodes); its id is `len(self)`
        before the call."""
        c = len(self)
        z = np.asarray(z, np.float64).reshape(3)
        if c:
            d2 = pairwise_distance2(
                (old, new, z), self._old, self._new, self._z, local, path_m, self.model
            )
            row = d2 <= self.model.chi2
        else:
            row = np.zeros(0, bool)
        if c + 1 > self._adj.shape[0]:  # room doubled: adding a closure is amortised O(n)
            grown = np.zeros((2 * (c + 1), 2 * (c + 1)), bool)
            grown[:c, :c] = self._adj[:c, :c]
            self._adj = grown
        self._adj[c, :c] = row
        self._adj[:c, c] = row
        self._adj[c, c] = True
        adj = self._adj[: c + 1, : c + 1]
        self._old = np.append(self._old, old)
        self._new = np.append(self._new, new)
        self._z = np.vstack([self._z, z])
        held = sorted(self.accepted)
        if not held or row[held].all():
            self.accepted.add(c)
            return Decision([c], [], False)
        # Grow a clique from the new closure, the most consistent closures first (those the
        # graph holds before others of the same degree); switch only to a larger set.
        degree = adj.sum(axis=1)
        in_graph = np.zeros(c + 1, np.int64)
        in_graph[held] = 1
        order = np.lexsort((-in_graph, -degree)).astype(np.int64)
        clique = greedy_clique(adj, [c], order)
        if len(clique) <= len(held):
            return Decision([], [], True)
        chosen = set(clique)
        removed = sorted(self.accepted - chosen)
        added = sorted(chosen - self.accepted)
        self.accepted = chosen
        return Decision(added, removed, False)

    def withdraw(self, decision: Decision, vetoed: list[int]) -> None:
        """Undo `decision` (the set held goes back to what it was before it) and take the
        closures `vetoed` out of every consistent set for good (consistent with none other):
        a check after optimisation found that they bend the odometry chain."""
        self.accepted -= set(decision.added)
        self.accepted |= set(decision.removed)
        for v in vetoed:
            self._adj[v, : len(self)] = False
            self._adj[: len(self), v] = False
            self._adj[v, v] = True
            self.accepted.discard(v)
