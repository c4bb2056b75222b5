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


def chain_chi2(poses: F64, local: F64, sigmas: F64) -> F64:
    """Chi-square of every chain constraint.

    Args:
        poses: (K, 3) optimised keyframe poses (x, y, theta), map frame.
        local: (K, 3) the same keyframes along the front end's chain (its local frame).
        sigmas: (K - 1, 3) std (x m, y m, theta rad) of the constraint from keyframe k to k+1.

    Returns:
        (K - 1,) squared whitened residuals (3 degrees of freedom each).
    """
    if poses.shape[0] < 2:
        return np.zeros(0)
    drawn = se2_compose(se2_inverse(poses[:-1]), poses[1:])
    measured = se2_compose(se2_inverse(local[:-1]), local[1:])
    e = se2_compose(se2_inverse(measured), drawn)
    out: F64 = ((e / sigmas) ** 2).sum(axis=1)
    return out


def stretch_increase(before: F64, after: F64, local: F64, sigmas: F64) -> float:
    """How much the chain's total chi-square rose from `before` to `after` (both (K, 3);
    `before` may be the estimate before the closures went in), in chi-square units."""
    return float(chain_chi2(after, local, sigmas).sum() - chain_chi2(before, local, sigmas).sum())
