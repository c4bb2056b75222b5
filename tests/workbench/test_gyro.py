"""Gyro bias with its uncertainty; wheel/gyro increments and the gyrodometry threshold."""

from __future__ import annotations

import math

import numpy as np
import pytest

from server.workbench.gyro import GyroError, gyro_bias, gyro_threshold, heading_increments


def correlated_noise(rng: np.random.Generator, n: int, phi: float = 0.9) -> np.ndarray:
    """AR(1) noise of std 0.004 rad/s (a filtered gyro: neighbouring samples alike)."""
    e = rng.normal(0.0, 0.004 * math.sqrt(1 - phi**2), n)
    out = np.empty(n)
    out[0] = rng.normal(0.0, 0.004)
    for k in range(1, n):
        out[k] = phi * out[k - 1] + e[k]
    return out


def test_bias_interval_covers_the_truth_with_correlated_noise() -> None:
    rng = np.random.default_rng(0)
    t = np.arange(500) * 0.02
    trials, covered, naive = 300, 0, 0
    for _ in range(trials):
        est = gyro_bias(t, 0.012 + correlated_noise(rng, t.size))
        error = abs(est.mean_rad_s - 0.012)
        covered += error <= est.ci95_rad_s
        naive += error <= 1.96 * est.std_rad_s / math.sqrt(t.size)
    # batch means hold their 95 % (within sampling error); σ/√n, blind to correlation, does not
    assert covered / trials >= 0.9
    assert naive / trials < 0.6


def test_bias_reports_noise_drift_and_the_onboard_difference() -> None:
    rng = np.random.default_rng(1)
    t = np.arange(1000) * 0.02
    w = 0.01 + 1e-4 * t + rng.normal(0, 0.004, t.size)
    est = gyro_bias(t, w, onboard_rad_s=0.0105)
    assert est.mean_rad_s == pytest.approx(0.01 + 1e-4 * t.mean(), abs=5e-4)
    assert est.std_rad_s == pytest.approx(
        math.sqrt(0.004**2 + (1e-4 * np.ptp(t)) ** 2 / 12), rel=0.1
    )
    assert est.drift_rad_s2 == pytest.approx(1e-4, rel=0.2)
    assert est.onboard_difference_rad_s == pytest.approx(0.0105 - est.mean_rad_s)
    assert est.heading_drift_deg_per_min == pytest.approx(math.degrees(est.mean_rad_s) * 60)
    assert est.duration_s == pytest.approx(19.98)
    with pytest.raises(GyroError):
        gyro_bias(t[:30], w[:30])


def test_increments_pair_each_update_with_its_gyro_sample() -> None:
    t = np.arange(0, 2, 0.02)
    rate = 1.5  # rad/s, CCW, through ±π
    theta = np.array([math.remainder(3.0 + rate * x, math.tau) for x in t])
    imu_t = t[::-1] + 1e-4  # any order, a little skew
    gyro = np.full(t.size, rate + 0.01)
    dw, dg = heading_increments(t, theta, imu_t, gyro, bias_rad_s=0.01)
    assert dw.size == t.size - 1
    np.testing.assert_allclose(dw, rate * 0.02, atol=1e-12)
    np.testing.assert_allclose(dg, rate * 0.02, atol=1e-12)
    # an update without an IMU sample near it is skipped
    dw2, _ = heading_increments(t, theta, imu_t[5:], gyro[5:], max_skew_s=0.005)
    assert dw2.size == t.size - 1 - 5


def test_threshold_clears_the_no_slip_disagreement_and_counts_switches() -> None:
    rng = np.random.default_rng(2)
    gyro = rng.uniform(-0.04, 0.04, 4000)
    wheel = gyro + rng.normal(0, 0.001, gyro.size)  # quantisation and noise, no slip
    wheel[::500] += 0.05  # eight slips
    still = np.zeros(500)
    rep = gyro_threshold(np.r_[wheel, still], np.r_[gyro, still], current_threshold_rad=0.01)
    assert rep.samples == 4500 and rep.moving_samples == 4000
    assert rep.p50_rad == pytest.approx(0.001 * 0.6745, rel=0.1)
    assert rep.proposed_threshold_rad == pytest.approx(1.5 * rep.p999_rad)
    assert rep.switch_share_current == pytest.approx(8 / 4000)  # only the slips
    assert rep.switch_share_proposed <= 0.002
    with pytest.raises(GyroError, match="drive more"):
        gyro_threshold(still, still, current_threshold_rad=0.01)
    with pytest.raises(GyroError):
        gyro_threshold(wheel, gyro, current_threshold_rad=0.01, margin=0.5)
