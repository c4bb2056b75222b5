"""The gyro's bias with its uncertainty, and the gyrodometry threshold from driving data.

Bias: the mean of the z rate over a still period. Its uncertainty is not σ/√n: the bias
wanders (a random walk), so neighbouring samples are correlated. The standard error comes from
batch means (the still period cut into `batches` equal parts; the spread of their means, over
√batches), which holds for correlated samples as long as a batch is longer than the correlation.
A line fit gives the drift rate over the period.

Gyrodometry (Borenstein & Feng, "Gyrodometry: a new method for combining data from gyros and
odometry in mobile robots", ICRA 1996; the seed's rule): per odometry update the gyro's heading
change replaces the wheels' when |Δθ_wheel − Δθ_gyro| > threshold. The threshold must sit above
what the two disagree by on a floor without slip (encoder quantisation, gyro noise, timing), or
the gyro's noise and bias replace good wheel data; below the disagreement a slip or bump gives.
The procedure: drive with gyrodometry off (so the odometry's Δθ is the wheels'), pair each
update's Δθ_wheel with the bias-corrected gyro's Δθ over the same interval, and propose
`margin` × the `quantile` of |Δθ_wheel − Δθ_gyro| over the moving updates.

Pure: arrays in, dataclasses out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


class GyroError(ValueError):
    """Too few samples for the estimate."""


@dataclass(frozen=True)
class GyroBias:
    """The z gyro's bias measured over a still period.

    Attributes:
        mean_rad_s: Bias estimate (mean rate while still), rad/s.
        std_rad_s: Standard deviation of the samples (noise), rad/s.
        stderr_rad_s: Standard error of the mean by batch means, rad/s.
        ci95_rad_s: Half-width of the 95 % interval of the mean (Student t over the batches), rad/s.
        drift_rad_s2: Slope of a line fitted to the rate (the bias wandering), rad/s².
        duration_s: Length of the still period, s.
        samples: Samples used.
        onboard_rad_s: The bot's own estimate (ODOMETRY_STATUS) at the end, rad/s, if known.
        onboard_difference_rad_s: onboard − mean, rad/s, if known.
        heading_drift_deg_per_min: What the bias does to an uncorrected heading, ° per minute.
    """

    mean_rad_s: float
    std_rad_s: float
    stderr_rad_s: float
    ci95_rad_s: float
    drift_rad_s2: float
    duration_s: float
    samples: int
    onboard_rad_s: float | None
    onboard_difference_rad_s: float | None
    heading_drift_deg_per_min: float


# Two-sided 95 % Student t quantiles for 1 … 30 degrees of freedom.
_T95 = (12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179,
        2.160, 2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064,
        2.060, 2.056, 2.052, 2.048, 2.045, 2.042)  # fmt: skip


def gyro_bias(
    t_s: npt.ArrayLike,
    gyro_z_rad_s: npt.ArrayLike,
    *,
    onboard_rad_s: float | None = None,
    batches: int = 10,
) -> GyroBias:
    """Bias, noise and drift of the z rate over a still period.

    Args:
        t_s: (N,) sample times, s.
        gyro_z_rad_s: (N,) z rates, rad/s.
        onboard_rad_s: The bot's own estimate, to compare.
        batches: Batches for the standard error (2 … 31).

    Raises:
        GyroError: with fewer than 5 samples per batch.
    """
    t = np.asarray(t_s, dtype=np.float64).ravel()
    w = np.asarray(gyro_z_rad_s, dtype=np.float64).ravel()
    ok = np.isfinite(t) & np.isfinite(w)
    t, w = t[ok], w[ok]
    batches = min(31, max(2, batches))
    if w.size < 5 * batches:
        raise GyroError(f"{w.size} still samples: the estimate needs at least {5 * batches}")
    mean = float(np.mean(w))
    means = np.array([np.mean(part) for part in np.array_split(w, batches)])
    stderr = float(np.std(means, ddof=1) / math.sqrt(batches))
    slope = float(np.polyfit(t - t[0], w, 1)[0]) if np.ptp(t) > 0 else 0.0
    diff = None if onboard_rad_s is None else onboard_rad_s - mean
    return GyroBias(
        mean_rad_s=mean,
        std_rad_s=float(np.std(w, ddof=1)),
        stderr_rad_s=stderr,
        ci95_rad_s=_T95[batches - 2] * stderr,
        drift_rad_s2=slope,
        duration_s=float(t[-1] - t[0]),
        samples=int(w.size),
        onboard_rad_s=onboard_rad_s,
        onboard_difference_rad_s=diff,
        heading_drift_deg_per_min=math.degrees(abs(mean)) * 60.0,
    )


def heading_increments(
    odo_t_s: npt.ArrayLike,
    odo_theta_rad: npt.ArrayLike,
    imu_t_s: npt.ArrayLike,
    gyro_z_rad_s: npt.ArrayLike,
    *,
    bias_rad_s: float = 0.0,
    max_skew_s: float = 0.005,
) -> tuple[FloatArray, FloatArray]:
    """(Δθ_wheel, Δθ_gyro) per odometry update, rad, each (M,).

    Δθ_wheel is the wrapped change of the odometry heading between consecutive updates (the
    wheels' alone while gyrodometry is off); Δθ_gyro is the bias-corrected rate of the IMU sample
    taken with the later update times the interval (as the odometry integrates it). Updates
    without an IMU sample within `max_skew_s` are skipped.
    """
    ot = np.asarray(odo_t_s, dtype=np.float64).ravel()
    oth = np.asarray(odo_theta_rad, dtype=np.float64).ravel()
    it = np.asarray(imu_t_s, dtype=np.float64).ravel()
    iw = np.asarray(gyro_z_rad_s, dtype=np.float64).ravel()
    if ot.size < 2 or it.size < 1:
        return np.zeros(0), np.zeros(0)
    order = np.argsort(it)
    it, iw = it[order], iw[order]
    targets = ot[1:]
    idx = np.searchsorted(it, targets)
    lo, hi = np.clip(idx - 1, 0, it.size - 1), np.clip(idx, 0, it.size - 1)
    j = np.where(np.abs(it[lo] - targets) <= np.abs(it[hi] - targets), lo, hi)
    near = np.abs(it[j] - targets) <= max_skew_s
    dth_wheel = np.angle(np.exp(1j * np.diff(oth)))
    dth_gyro = (iw[j] - bias_rad_s) * np.diff(ot)
    keep = near & np.isfinite(dth_wheel) & np.isfinite(dth_gyro)
    return dth_wheel[keep].astype(np.float64), dth_gyro[keep].astype(np.float64)


@dataclass(frozen=True)
class GyroThresholdReport:
    """Wheel–gyro disagreement per update while driving, and the threshold it suggests.

    Attributes:
        samples: Updates compared.
        moving_samples: Updates in which the robot turned or the gyro saw a turn (used).
        p50_rad: Median |Δθ_wheel − Δθ_gyro| over the moving updates, rad.
        p95_rad: 95th percentile, rad.
        p99_rad: 99th percentile, rad.
        p999_rad: 99.9th percentile, rad.
        max_rad: Largest, rad.
        quantile: Quantile the proposal is built on.
        margin: Factor above that quantile.
        proposed_threshold_rad: margin × the quantile, rad.
        current_threshold_rad: Threshold in force, rad.
        switch_share_current: Share of moving updates in which the gyro would take over now.
        switch_share_proposed: The same with the proposed threshold.
    """

    samples: int
    moving_samples: int
    p50_rad: float
    p95_rad: float
    p99_rad: float
    p999_rad: float
    max_rad: float
    quantile: float
    margin: float
    proposed_threshold_rad: float
    current_threshold_rad: float
    switch_share_current: float
    switch_share_proposed: float


def gyro_threshold(
    dtheta_wheel_rad: npt.ArrayLike,
    dtheta_gyro_rad: npt.ArrayLike,
    *,
    current_threshold_rad: float,
    quantile: float = 0.999,
    margin: float = 1.5,
    moving_rad: float = 1e-4,
) -> GyroThresholdReport:
    """Disagreement statistics and a proposed gyrodometry threshold.

    Args:
        dtheta_wheel_rad: (M,) wheel heading changes per update, rad.
        dtheta_gyro_rad: (M,) gyro heading changes over the same updates, rad.
        current_threshold_rad: Threshold in force, rad.
        quantile: Quantile of the disagreement the threshold must clear (0.5 … 1).
        margin: Factor above that quantile (≥ 1).
        moving_rad: Updates where both changes are below this are standing still (left out), rad.

    Raises:
        GyroError: with fewer than 50 moving updates.
    """
    wheel = np.asarray(dtheta_wheel_rad, dtype=np.float64).ravel()
    gyro = np.asarray(dtheta_gyro_rad, dtype=np.float64).ravel()
    if wheel.shape != gyro.shape:
        raise GyroError("wheel and gyro increments differ in number")
    if not (0.5 <= quantile <= 1.0 and margin >= 1.0):
        raise GyroError("quantile must be in [0.5, 1] and margin >= 1")
    moving = (np.abs(wheel) > moving_rad) | (np.abs(gyro) > moving_rad)
    diff = np.abs(wheel - gyro)[moving]
    if diff.size < 50:
        raise GyroError(f"{diff.size} moving updates: drive more (at least 50)")
    q = np.quantile(diff, [0.5, 0.95, 0.99, 0.999, quantile])
    proposed = margin * float(q[4])
    return GyroThresholdReport(
        samples=int(wheel.size),
        moving_samples=int(diff.size),
        p50_rad=float(q[0]),
        p95_rad=float(q[1]),
        p99_rad=float(q[2]),
        p999_rad=float(q[3]),
        max_rad=float(diff.max()),
        quantile=quantile,
        margin=margin,
        proposed_threshold_rad=proposed,
        current_threshold_rad=current_threshold_rad,
        switch_share_current=float(np.mean(diff > current_threshold_rad)),
        switch_share_proposed=float(np.mean(diff > proposed)),
    )
