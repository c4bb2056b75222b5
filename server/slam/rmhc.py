"""Random-mutation hill climbing (RMHC) over the robot pose, as in CoreSLAM / BreezySLAM.

From the odometry-predicted pose, draw Gaussian mutations of the best pose so far; keep one if
it lowers the scan-to-map score. After `halve_after` rejections in a row both sigmas are halved;
the search ends after `max_iter` rejections in all. The random numbers come from a splitmix64
generator whose state the caller owns, so a run is the same for the same seed.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from server.slam.grid import MapArray, scan_score, scan_score_bilinear
from server.slam.jit import kernel

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_MIX1 = np.uint64(0xBF58476D1CE4E5B9)
_MIX2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)


def new_rng_state(seed: int) -> npt.NDArray[np.uint64]:
    """The generator state for a seed: a (1,) uint64 array the kernels advance in place."""
    return np.array([seed & 0xFFFFFFFFFFFFFFFF], dtype=np.uint64)


@kernel()
def _uniform(state: npt.NDArray[np.uint64]) -> float:
    """A uniform number in (0, 1) from splitmix64."""
    state[0] += _GOLDEN
    z = state[0]
    z = (z ^ (z >> _S30)) * _MIX1
    z = (z ^ (z >> _S27)) * _MIX2
    z = z ^ (z >> _S31)
    return (float(z >> _S11) + 0.5) * (1.0 / 9007199254740992.0)


@kernel()
def _normal_pair(state: npt.NDArray[np.uint64]) -> tuple[float, float]:
    """Two independent standard normal numbers (Box–Muller)."""
    radius = np.sqrt(-2.0 * np.log(_uniform(state)))
    angle = 2.0 * np.pi * _uniform(state)
    return radius * np.cos(angle), radius * np.sin(angle)


@kernel()
def _score(
    values: MapArray,
    hit_x_px: npt.NDArray[np.float64],
    hit_y_px: npt.NDArray[np.float64],
    x_px: float,
    y_px: float,
    theta_rad: float,
    bilinear: bool,
) -> float:
    """`scan_score_bilinear` or `scan_score` of one pose."""
    if bilinear:
        return scan_score_bilinear(values, hit_x_px, hit_y_px, x_px, y_px, theta_rad)
    return scan_score(values, hit_x_px, hit_y_px, x_px, y_px, theta_rad)


@kernel(
    "Tuple((f8, f8, f8, f8, i8))(u2[:, ::1], f8[::1], f8[::1], f8, f8, f8, f8, f8, "
    "i8, i8, u8[::1], b1, f8, f8, f8, f8, f8)"
)
def rmhc_search(
    values: MapArray,
    hit_x_px: npt.NDArray[np.float64],
    hit_y_px: npt.NDArray[np.float64],
    start_x_px: float,
    start_y_px: float,
    start_theta_rad: float,
    sigma_xy_px: float,
    sigma_theta_rad: float,
    max_iter: int,
    halve_after: int,
    state: npt.NDArray[np.uint64],
    bilinear: bool,
    prior_per_hit: float,
    prior_inv_sigma_xy_px: float,
    prior_inv_sigma_theta: float,
    max_shift_px: float,
    max_turn_rad: float,
) -> tuple[float, float, float, float, int]:
    """Search the pose whose hits best fit the map.

    Args:
        values: (H, W) uint16 map.
        hit_x_px, hit_y_px: (N,) hits in the robot frame at scan time, pixels.
        start_x_px, start_y_px, start_theta_rad: The predicted pose (pixels, rad).
        sigma_xy_px: Initial std of the position mutations, pixels.
        sigma_theta_rad: Initial std of the heading mutation, rad.
        max_iter: Rejections after which the search stops.
        halve_after: Consecutive rejections after which the sigmas are halved.
        state: (1,) uint64 generator state, advanced in place.
        bilinear: Score with the map interpolated between cells (else the cell under each hit).
        prior_per_hit: Weight of the odometry prior, map value units per hit at one sigma.
        prior_inv_sigma_xy_px: 1 / std of the prior on position, 1/pixels.
        prior_inv_sigma_theta: 1 / std of the prior on heading, 1/rad.
        max_shift_px: Mutations farther than this from the start are rejected, pixels.
        max_turn_rad: Mutations turned more than this from the start are rejected, rad.

    Returns:
        (x_px, y_px, theta_rad, best score, number of poses scored). The score is the map sum
        plus the prior n_hits · prior_per_hit · ((Δxy/σxy)² + (Δθ/σθ)²) / 2 around the start.
    """
    prior = prior_per_hit * hit_x_px.shape[0] * 0.5
    best_x = start_x_px
    best_y = start_y_px
    best_t = start_theta_rad
    best = _score(values, hit_x_px, hit_y_px, best_x, best_y, best_t, bilinear)
    inv_xy2 = prior_inv_sigma_xy_px * prior_inv_sigma_xy_px
    inv_th2 = prior_inv_sigma_theta * prior_inv_sigma_theta
    sxy = sigma_xy_px
    sth = sigma_theta_rad
    rejected = 0
    in_a_row = 0
    evaluated = 1
    while rejected < max_iter:
        n0, n1 = _normal_pair(state)
        n2, _ = _normal_pair(state)
        cx = best_x + sxy * n0
        cy = best_y + sxy * n1
        ct = best_t + sth * n2
        ex = cx - start_x_px
        ey = cy - start_y_px
        et = ct - start_theta_rad
        accepted = False
        # "not outside" rather than "inside": a NaN mutation is scored (and then loses)
        if not (ex * ex + ey * ey > max_shift_px * max_shift_px or abs(et) > max_turn_rad):
            score = _score(values, hit_x_px, hit_y_px, cx, cy, ct, bilinear)
            if prior > 0.0:
                score += prior * ((ex * ex + ey * ey) * inv_xy2 + et * et * inv_th2)
            evaluated += 1
            if score < best:
                best = score
                best_x = cx
                best_y = cy
                best_t = ct
                accepted = True
        if accepted:
            in_a_row = 0
        else:
            rejected += 1
            in_a_row += 1
            if in_a_row >= halve_after:
                sxy *= 0.5
                sth *= 0.5
                in_a_row = 0
    return best_x, best_y, best_t, best, evaluated
