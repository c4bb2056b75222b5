"""The chain's stretch after loop closures: a check after optimisation.

Pairwise consistency (`consistency.py`) tests closures against each other with a generous,
linear model of the front end's drift; closures that agree with each other (one period off
along a corridor with repeated structure) and meet no true closure nearby pass it. They show
after optimisation: the graph can hold them only by stretching the front end's own chain of
keyframe constraints far beyond its noise. This module measures that stretch, the chi-square
of every chain constraint (the front end's relative motion between consecutive keyframes
against the optimised poses, whitened by the constraint's sigmas), and tells whether a batch
of closures raised it by more than a bound: then the batch is withdrawn.

Pure: numpy in and out.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from server.slam.consistency import se2_compose, se2_inverse

F64 = npt.NDArray[np.float64]


def edge_chi2(
    poses: F64,
    first: npt.NDArray[np.int64],
    second: npt.NDArray[np.int64],
    measured: F64,
    sigmas: F64,
) -> F64:
    """Chi-square of front-end constraints between keyframes.

    Args:
        poses: (K, 3) optimised keyframe poses (x, y, theta), map frame.
        first, second: (E,) the nodes each constraint joins.
        measured: (E, 3) the constraint: `second`'s pose in `first`'s frame.
        sigmas: (E, 3) its std (x m, y m, theta rad).

    Returns:
        (E,) squared whitened residuals (3 degrees of freedom each).
    """
    if first.size == 0:
        return np.zeros(0)
    drawn = se2_compose(se2_inverse(poses[first]), poses[second])
    e = se2_compose(se2_inverse(measured), drawn)
    out: F64 = ((e / sigmas) ** 2).sum(axis=1)
    return out


def chain_chi2(poses: F64, local: F64, sigmas: F64) -> F64:
    """Chi-square of every chain constraint (keyframe k to k+1, measured along the front
    end's local poses `local`, (K, 3); `sigmas` (K - 1, 3)): `edge_chi2` of a plain chain."""
    if poses.shape[0] < 2:
        return np.zeros(0)
    first = np.arange(poses.shape[0] - 1)
    measured = se2_compose(se2_inverse(local[:-1]), local[1:])
    return edge_chi2(poses, first, first + 1, measured, sigmas)


def stretch_increase(before: F64, after: F64, local: F64, sigmas: F64) -> float:
    """How much the chain's total chi-square rose from `before` to `after` (both (K, 3);
    `before` may be the estimate before the closures went in), in chi-square units."""
    return float(chain_chi2(after, local, sigmas).sum() - chain_chi2(before, local, sigmas).sum())


def edges_increase(
    before: F64,
    after: F64,
    first: npt.NDArray[np.int64],
    second: npt.NDArray[np.int64],
    measured: F64,
    sigmas: F64,
) -> float:
    """`stretch_increase` over the constraints `edge_chi2` takes (a chain with merged
    keyframes is no longer consecutive nodes)."""
    rise = edge_chi2(after, first, second, measured, sigmas).sum()
    return float(rise - edge_chi2(before, first, second, measured, sigmas).sum())
