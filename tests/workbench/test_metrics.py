"""Step metrics against responses with analytic answers; drift and turn error on known paths."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.optimize import brentq

from server.workbench.metrics import (
    MetricsError,
    forward_drift,
    step_metrics,
    tracking_metrics,
    turn_error,
)
from server.workbench.runs import PoseTrace


def first_order(t: np.ndarray, tau_s: float, dead_s: float = 0.0) -> np.ndarray:
    return np.where(t > dead_s, 1.0 - np.exp(-(t - dead_s) / tau_s), 0.0)


def second_order(t: np.ndarray, zeta: float, wn: float) -> np.ndarray:
    wd = wn * math.sqrt(1 - zeta**2)
    tt = np.maximum(t, 0.0)
    y = 1 - np.exp(-zeta * wn * tt) * (
        np.cos(wd * tt) + zeta / math.sqrt(1 - zeta**2) * np.sin(wd * tt)
    )
    return np.where(t >= 0, y, 0.0)


def sampled(rate_hz: float, end_s: float, pre_s: float = 0.1) -> np.ndarray:
    return np.arange(-pre_s, end_s + 1e-9, 1.0 / rate_hz)


@pytest.mark.parametrize(("rate_hz", "tol_s"), [(1000.0, 2e-4), (50.0, 3e-3)])
def test_first_order_rise_and_settling_are_tau_ln9_and_tau_ln50(
    rate_hz: float, tol_s: float
) -> None:
    tau, amp = 0.1, 0.3
    t = sampled(rate_hz, 12 * tau)
    m = step_metrics(t, amp * first_order(t, tau), target=amp)
    assert m.rise_time_s == pytest.approx(tau * math.log(9.0), abs=tol_s)
    assert m.delay_time_s == pytest.approx(tau * math.log(2.0), abs=tol_s)
    assert m.settling_time_s == pytest.approx(tau * math.log(50.0), abs=tol_s)
    assert m.overshoot_pct == pytest.approx(0.0, abs=0.01)  # y_f is a mean just below y(end)
    assert m.initial == 0.0
    assert m.final == pytest.approx(amp, rel=1e-3)
    assert m.steady_state_error == pytest.approx(0.0, abs=1e-3 * amp)


def test_first_order_with_dead_time_shifts_settling_not_rise() -> None:
    tau, dead = 0.08, 0.04
    t = sampled(1000.0, 1.0)
    m = step_metrics(t, first_order(t, tau, dead), target=1.0)
    assert m.rise_time_s == pytest.approx(tau * math.log(9.0), abs=2e-4)
    assert m.settling_time_s == pytest.approx(dead + tau * math.log(50.0), abs=2e-4)


def _second_order_truth(zeta: float, wn: float) -> tuple[float, float, float]:
    """(rise 10-90 %, overshoot %, 2 % settling) of the unit step response, by root finding."""

    def y(x: float) -> float:
        return float(second_order(np.array([x]), zeta, wn)[0])

    wd = wn * math.sqrt(1 - zeta**2)
    t_peak = math.pi / wd
    rise = brentq(lambda x: y(x) - 0.9, 0, t_peak) - brentq(lambda x: y(x) - 0.1, 0, t_peak)
    overshoot = 100 * math.exp(-math.pi * zeta / math.sqrt(1 - zeta**2))
    grid = np.linspace(1e-6, 20 / (zeta * wn), 400_001)
    err = np.abs(second_order(grid, zeta, wn) - 1.0)
    i = int(np.nonzero(err > 0.02)[0][-1])
    settle = brentq(lambda x: abs(y(x) - 1.0) - 0.02, grid[i], grid[i + 1])
    return rise, overshoot, settle


@pytest.mark.parametrize("zeta", [0.3, 0.6])
def test_second_order_matches_analytic_overshoot_rise_settling(zeta: float) -> None:
    wn = 25.0
    rise, overshoot, settle = _second_order_truth(zeta, wn)
    t = sampled(2000.0, 20 / (zeta * wn))
    m = step_metrics(t, 2.0 * second_order(t, zeta, wn), target=2.0)
    assert m.overshoot_pct == pytest.approx(overshoot, abs=0.05)
    assert m.rise_time_s == pytest.approx(rise, abs=1e-4)
    assert m.settling_time_s == pytest.approx(settle, abs=1e-4)
    assert m.peak_time_s == pytest.approx(math.pi / (wn * math.sqrt(1 - zeta**2)), abs=1e-3)


def test_second_order_at_the_control_rate_is_within_a_sample() -> None:
    zeta, wn = 0.4, 15.0
    rise, overshoot, settle = _second_order_truth(zeta, wn)
    t = sampled(50.0, 3.0)
    m = step_metrics(t, second_order(t, zeta, wn), target=1.0)
    assert m.rise_time_s == pytest.approx(rise, abs=0.02)
    assert m.settling_time_s == pytest.approx(settle, abs=0.02)
    assert m.overshoot_pct == pytest.approx(overshoot, abs=1.5)


def test_step_down_from_a_nonzero_level_and_steady_state_error() -> None:
    tau = 0.05
    t = sampled(1000.0, 1.0)
    y = 0.3 - 0.25 * first_order(t, tau)  # 0.3 → 0.05 while the target is 0
    m = step_metrics(t, y, target=0.0)
    assert m.initial == pytest.approx(0.3)
    assert m.final == pytest.approx(0.05, abs=1e-6)
    assert m.rise_time_s == pytest.approx(tau * math.log(9.0), abs=2e-4)
    assert m.steady_state_error == pytest.approx(-0.05, abs=1e-6)
    assert m.steady_state_error_pct == pytest.approx(100 * 0.05 / 0.3, rel=1e-4)


def test_an_oscillation_that_never_settles_and_a_response_that_never_moves() -> None:
    t = sampled(200.0, 2.0)
    ringing = np.where(t >= 0, 1.0 + 0.1 * np.sin(2 * math.pi * 3 * t), 0.0)
    m = step_metrics(t, ringing, target=1.0)
    assert m.settling_time_s is None
    assert m.overshoot_pct > 5.0
    stuck = step_metrics(t, np.zeros_like(t), target=1.0)
    assert stuck.rise_time_s is None and stuck.settling_time_s is None
    assert stuck.steady_state_error_pct == pytest.approx(100.0)


def test_band_floor_widens_the_settling_band_for_a_noisy_signal() -> None:
    rng = np.random.default_rng(0)
    t = sampled(50.0, 2.0)
    y = 0.3 * first_order(t, 0.08) + rng.uniform(-0.008, 0.008, t.size)
    strict = step_metrics(t, y, target=0.3)
    floored = step_metrics(t, y, target=0.3, band_floor=0.012)
    assert floored.band == pytest.approx(0.012)
    assert floored.settling_time_s is not None
    assert floored.settling_time_s < 0.5
    assert strict.settling_time_s is None or strict.settling_time_s > floored.settling_time_s


def test_bad_input_is_dropped_or_refused() -> None:
    t = sampled(1000.0, 1.0)
    y = first_order(t, 0.1)
    y[::7] = np.nan
    m = step_metrics(t, y, target=1.0)
    assert m.rise_time_s == pytest.approx(0.1 * math.log(9.0), abs=1e-3)
    with pytest.raises(MetricsError):
        step_metrics(t[:103], y[:103], target=1.0)  # 3 samples after the step
    with pytest.raises(MetricsError):
        step_metrics(t, y, target=0.0)
    with pytest.raises(MetricsError):
        step_metrics(t, y[:-1], target=1.0)


def test_tracking_finds_the_lag_of_a_delayed_ramp() -> None:
    t = np.arange(0, 3, 0.02)
    sp = np.clip(t, 0, 1.0) * 0.25
    me = np.clip(t - 0.1, 0, 1.0) * 0.25
    m = tracking_metrics(t, sp, me)
    assert m.lag_s == pytest.approx(0.1, abs=1e-9)
    assert m.max_abs_error == pytest.approx(0.025, abs=1e-9)


def _trace(points: list[tuple[float, float, float]], source: str = "truth") -> PoseTrace:
    arr = np.array(points, dtype=np.float64)
    t = np.arange(len(points)) * 0.02
    return PoseTrace(source, t, arr[:, 0], arr[:, 1], arr[:, 2])  # type: ignore[arg-type]


def test_forward_drift_in_the_start_frame() -> None:
    th0 = 2.5  # any start heading: the figures are in the start pose's frame
    c, s = math.cos(th0), math.sin(th0)
    path = []
    for k in range(101):
        along, lateral = k / 100, -0.08 * (k / 100) ** 2  # curves right, 8 cm at 1 m
        path.append(
            (3 + c * along - s * lateral, -1 + s * along + c * lateral, th0 - 0.16 * k / 100)
        )
    d = forward_drift(_trace(path), 1.0)
    assert d.distance_m == pytest.approx(1.0, abs=1e-9)
    assert d.lateral_end_m == pytest.approx(-0.08, abs=1e-9)
    assert d.lateral_max_m == pytest.approx(0.08, abs=1e-9)
    assert d.heading_change_rad == pytest.approx(-0.16, abs=1e-9)
    assert not d.within_tolerance  # the seed's 6 cm


def test_turn_error_unwraps_through_pi() -> None:
    thetas = np.linspace(3.0, 3.0 + 1.55, 50)
    path = [(1.0 + 0.001 * k, 2.0, math.remainder(th, math.tau)) for k, th in enumerate(thetas)]
    e = turn_error(_trace(path), math.pi / 2)
    assert e.turned_rad == pytest.approx(1.55, abs=1e-9)
    assert e.error_rad == pytest.approx(1.55 - math.pi / 2, abs=1e-9)
    assert e.displacement_m == pytest.approx(0.049, abs=1e-9)
