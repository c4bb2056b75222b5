"""UMBmark odometry calibration (Borenstein & Feng 1996), in REP-103 (x forward, y left, CCW +).

Reference: J. Borenstein and L. Feng, "Measurement and correction of systematic odometry errors
in mobile robots", IEEE Transactions on Robotics and Automation 12(6), 869–880, 1996.

Procedure: from a start mark, facing +x of the start frame, the robot drives an L × L square by
its own odometry, n times counter-clockwise (forward L, turn +90°, four times) and n times
clockwise (forward L, turn −90°). After each run the true end position is measured in the start
frame and compared with where the odometry believes the robot is: the return error of a run is
ε = p_true − p_odometry (m). The errors of each direction cluster around a centre of gravity
(x_cw, y_cw), (x_ccw, y_ccw); their distances from the origin r_cw, r_ccw give the benchmark
E_max,syst = max(r_cw, r_ccw).

Two systematic errors explain the clusters (to first order in the small angles):
- Type A, the wheelbase: every odometry turn of 90° is truly 90° − α (α > 0: the robot
  under-turns, so the true track is wider than the one in use);
- Type B, the wheel-diameter ratio: on a leg the odometry believes straight, the robot truly turns
  by β (CCW positive: the right wheel is effectively the larger).

Summing the heading errors along both paths gives x_cw = −2L(α + β), y_cw = −2L(α + β),
x_ccw = 2L(β − α), y_ccw = −2L(β − α), hence
    α = (x_cw + x_ccw)/(−4L) = (y_cw − y_ccw)/(−4L),
    β = (x_cw − x_ccw)/(−4L) = (y_cw + y_ccw)/(−4L)          (rad).
This module averages the x and the y estimate of each angle (their second-order errors largely
cancel). Then, with the leg an arc of chord L and angle β,
    R = (L/2)/sin(β/2),   E_d = D_R/D_L = (R + b/2)/(R − b/2) = (L + b·s)/(L − b·s), s = sin(β/2),
    E_b = b_actual/b_used = (π/2)/(π/2 − α),
and the corrections keep the mean wheel diameter (UMBmark cannot see a common scale error):
    c_L ← c_L · 2/(E_d + 1),   c_R ← c_R · 2/(1/E_d + 1),   b ← b · E_b.
E_d and E_b are relative to the factors in force during the runs, so calibrating an already
calibrated bot refines its factors (iterate to remove the small second-order residue).
The odometry multiplies the left/right distances by c_L/c_R and divides their difference by b
(`bot.odometry`), so these factors go straight into `OdometryConfig` (ODOMETRY_CONFIG).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from botlab.types import Pose2D

Direction = Literal["cw", "ccw"]


def square_starts(start: Pose2D, side_m: float) -> dict[Direction, Pose2D]:
    """Start poses of the CCW and CW squares so both cover the same patch (world frame)."""
    c, s = math.cos(start.theta), math.sin(start.theta)
    cw = Pose2D(start.x - s * side_m, start.y + c * side_m, start.theta, start.t)
    return {"ccw": start, "cw": cw}


class CalibrationError(ValueError):
    """The runs cannot give a calibration (missing direction, bad numbers, impossible geometry)."""


@dataclass(frozen=True)
class SquareRun:
    """One UMBmark run, positions in the start frame (x forward, y left), m.

    Attributes:
        direction: "cw" (turns −90°) or "ccw" (turns +90°).
        true_x_m: Measured true end position x, m.
        true_y_m: Measured true end position y, m.
        odometry_x_m: End position x the odometry computed, m (0 if it returned exactly).
        odometry_y_m: End position y the odometry computed, m.
        true_theta_rad: Measured true heading change over the run, rad (None: not measured).
        odometry_theta_rad: Heading change the odometry computed over the run, rad.
    """

    direction: Direction
    true_x_m: float
    true_y_m: float
    odometry_x_m: float = 0.0
    odometry_y_m: float = 0.0
    true_theta_rad: float | None = None
    odometry_theta_rad: float = 0.0

    @property
    def error_m(self) -> tuple[float, float]:
        """Return error ε = p_true − p_odometry, (x, y) m."""
        return self.true_x_m - self.odometry_x_m, self.true_y_m - self.odometry_y_m

    @property
    def error_theta_rad(self) -> float | None:
        """Heading error ε_θ = Δθ_true − Δθ_odometry, wrapped to (−π, π], rad (None: unknown)."""
        if self.true_theta_rad is None:
            return None
        return math.remainder(self.true_theta_rad - self.odometry_theta_rad, math.tau)


@dataclass(frozen=True)
class UmbmarkErrors:
    """Return-error statistics of a set of runs (Borenstein & Feng's benchmark).

    Attributes:
        cw_m: Centre of gravity (x, y) of the clockwise errors, m.
        ccw_m: Centre of gravity (x, y) of the counter-clockwise errors, m.
        r_cw_m: Distance of the CW centre from the origin, m.
        r_ccw_m: Distance of the CCW centre from the origin, m.
        spread_m: RMS distance of the runs from their own centre (repeatability), m.
        runs: Runs per direction (cw, ccw).
    """

    cw_m: tuple[float, float]
    ccw_m: tuple[float, float]
    r_cw_m: float
    r_ccw_m: float
    spread_m: float
    runs: tuple[int, int]

    @property
    def e_max_syst_m(self) -> float:
        """E_max,syst = max(r_cw, r_ccw), m: the UMBmark measure of systematic odometry error."""
        return max(self.r_cw_m, self.r_ccw_m)


@dataclass(frozen=True)
class CalibrationResult:
    """What UMBmark found and the factors it gives.

    Attributes:
        errors: The benchmark of the runs the calibration came from.
        side_m: Side L of the square, m.
        alpha_rad: Type A error, the under-turn of each 90° turn, rad (x/y estimates averaged).
        beta_rad: Type B error, the true CCW heading change on a 'straight' leg, rad.
        e_d: Diameter ratio D_R/D_L relative to the factors in force.
        e_b: Track ratio b_actual/b_used.
        c_left: New left factor (the old one times 2/(E_d + 1)).
        c_right: New right factor (the old one times 2/(1/E_d + 1)).
        track_m: New track, m (the old one times E_b).
        previous: (c_left, c_right, track_m) in force during the runs.
    """

    errors: UmbmarkErrors
    side_m: float
    alpha_rad: float
    beta_rad: float
    e_d: float
    e_b: float
    c_left: float
    c_right: float
    track_m: float
    previous: tuple[float, float, float]


def umbmark_errors(runs: Sequence[SquareRun]) -> UmbmarkErrors:
    """Centres of gravity and E_max,syst of `runs`.

    Raises:
        CalibrationError: when a direction has no run or an error is not finite.
    """
    cw = [r.error_m for r in runs if r.direction == "cw"]
    ccw = [r.error_m for r in runs if r.direction == "ccw"]
    if not cw or not ccw:
        raise CalibrationError(
            f"UMBmark needs runs in both directions (cw {len(cw)}, ccw {len(ccw)})"
        )
    if not all(math.isfinite(v) for e in cw + ccw for v in e):
        raise CalibrationError("a run's position is not finite")
    c_cw, c_ccw = _centre(cw), _centre(ccw)
    squares = [_dist2(e, c_cw) for e in cw] + [_dist2(e, c_ccw) for e in ccw]
    return UmbmarkErrors(
        cw_m=c_cw,
        ccw_m=c_ccw,
        r_cw_m=math.hypot(*c_cw),
        r_ccw_m=math.hypot(*c_ccw),
        spread_m=math.sqrt(sum(squares) / len(squares)),
        runs=(len(cw), len(ccw)),
    )


def error_angles(errors: UmbmarkErrors, side_m: float) -> tuple[float, float]:
    """(α, β), rad, from the centres of gravity (the x and the y estimate averaged)."""
    if not side_m > 0:
        raise CalibrationError(f"side_m must be > 0, got {side_m}")
    (x_cw, y_cw), (x_ccw, y_ccw) = errors.cw_m, errors.ccw_m
    k = -4.0 * side_m
    alpha = 0.5 * ((x_cw + x_ccw) / k + (y_cw - y_ccw) / k)
    beta = 0.5 * ((x_cw - x_ccw) / k + (y_cw + y_ccw) / k)
    return alpha, beta


def diameter_ratio(beta_rad: float, side_m: float, track_m: float) -> float:
    """E_d = D_R/D_L = (R + b/2)/(R − b/2) with R = (L/2)/sin(β/2) (finite also for β = 0)."""
    bs = track_m * math.sin(0.5 * beta_rad)
    if not side_m - abs(bs) > 0:
        raise CalibrationError(f"β = {beta_rad} rad is impossible for L = {side_m} m")
    return (side_m + bs) / (side_m - bs)


def track_ratio(alpha_rad: float) -> float:
    """E_b = b_actual/b_used = 90°/(90° − α)."""
    if not abs(alpha_rad) < 0.5 * math.pi:
        raise CalibrationError(f"α = {alpha_rad} rad is beyond a 90° turn")
    return (0.5 * math.pi) / (0.5 * math.pi - alpha_rad)


def calibrate(
    runs: Sequence[SquareRun],
    *,
    side_m: float = 1.0,
    c_left: float = 1.0,
    c_right: float = 1.0,
    track_m: float = 0.080,
) -> CalibrationResult:
    """New odometry factors from UMBmark runs made with `c_left`, `c_right`, `track_m` in force.

    Args:
        runs: At least one run per direction.
        side_m: Side L of the square, m.
        c_left: Left factor in force during the runs.
        c_right: Right factor in force during the runs.
        track_m: Track in force during the runs, m.

    Raises:
        CalibrationError: on missing runs, non-finite positions or impossible errors.
    """
    if not (c_left > 0 and c_right > 0 and track_m > 0):
        raise CalibrationError(f"factors must be > 0: {c_left}, {c_right}, {track_m}")
    errors = umbmark_errors(runs)
    alpha, beta = error_angles(errors, side_m)
    e_b = track_ratio(alpha)
    new_track = track_m * e_b
    e_d = diameter_ratio(beta, side_m, new_track)
    return CalibrationResult(
        errors=errors,
        side_m=side_m,
        alpha_rad=alpha,
        beta_rad=beta,
        e_d=e_d,
        e_b=e_b,
        c_left=c_left * 2.0 / (e_d + 1.0),
        c_right=c_right * 2.0 / (1.0 / e_d + 1.0),
        track_m=new_track,
        previous=(c_left, c_right, track_m),
    )


def _centre(points: Sequence[tuple[float, float]]) -> tuple[float, float]:
    n = len(points)
    return sum(p[0] for p in points) / n, sum(p[1] for p in points) / n


def _dist2(p: tuple[float, float], q: tuple[float, float]) -> float:
    return (p[0] - q[0]) ** 2 + (p[1] - q[1]) ** 2
