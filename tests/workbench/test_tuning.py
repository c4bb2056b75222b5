"""Tuning assistant: the model's two simulations agree, the fit recovers known plants (synthetic
and the fake bot's motors), the rules give their formulas, the prediction is the closed loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bot.sim import FakeBot
from bot.sim.fakebot import SimConfig
from bot.world import load_world
from botlab.messages import PidGains, WheelGains
from server.workbench.runs import wheel_traces
from server.workbench.tuning import (
    IdentificationError,
    ModelSim,
    TuningProposal,
    WheelModel,
    identify_wheel,
    predict_step,
    propose_gains,
    simulate_open_loop,
    tuning_proposal,
)

DT = 0.02


def model(**kw: float) -> WheelModel:
    base = {"gain_m_s": 0.68, "tau_s": 0.08, "dead_time_s": 0.015, "deadband": 0.06}
    base.update(kw)
    return WheelModel("left", dt_s=DT, rmse_m_s=0.0, r2=1.0, samples=0, **base)  # type: ignore[arg-type]


def staircase_duty(rng: np.random.Generator, n: int = 300) -> np.ndarray:
    levels = rng.uniform(-0.2, 0.9, n // 25)
    return np.repeat(levels, 25)[:n]


def test_stepwise_and_vectorised_simulations_agree() -> None:
    m = model(dead_time_s=0.047)  # two whole periods and a fraction
    duty = staircase_duty(np.random.default_rng(1))
    duty[0] = 0.0
    vec = simulate_open_loop(m.gain_m_s, m.tau_s, m.dead_time_s, m.deadband, duty, DT)
    sim = ModelSim(m, DT)
    step = [0.0] + [sim.step(float(u)) for u in duty[:-1]]
    np.testing.assert_allclose(vec, step, atol=1e-12)


def test_open_loop_matches_the_continuous_two_lag_response() -> None:
    gain, tau, tau2, dead = 0.5, 0.1, 0.03, 0.03
    duty = np.r_[np.zeros(5), np.full(100, 0.8)]
    v = simulate_open_loop(gain, tau, dead, 0.1, duty, DT, tau2_s=tau2)
    t = np.arange(duty.size) * DT - 5 * DT - dead
    shape = 1 - (tau * np.exp(-t / tau) - tau2 * np.exp(-t / tau2)) / (tau - tau2)
    np.testing.assert_allclose(v, np.where(t > 0, gain * 0.7 * shape, 0.0), atol=1e-12)
    sim = ModelSim(model(gain_m_s=gain, tau_s=tau, tau2_s=tau2, dead_time_s=dead, deadband=0.1), DT)
    np.testing.assert_allclose([0.0] + [sim.step(float(u)) for u in duty[:-1]], v, atol=1e-12)


def test_open_loop_matches_the_continuous_first_order_response() -> None:
    gain, tau, dead = 0.5, 0.1, 0.03
    duty = np.r_[np.zeros(5), np.full(100, 0.8)]
    v = simulate_open_loop(gain, tau, dead, 0.1, duty, DT)
    t_since = np.arange(duty.size) * DT - 5 * DT - dead
    expected = np.where(t_since > 0, gain * 0.7 * (1 - np.exp(-t_since / tau)), 0.0)
    np.testing.assert_allclose(v, expected, atol=1e-12)


@pytest.mark.parametrize(("dead_s", "tau2_s"), [(0.0, 0.0), (0.013, 0.0), (0.041, 0.0),
                                                 (0.0, 0.02), (0.02, 0.04)])  # fmt: skip
def test_fit_recovers_a_synthetic_plant_with_noise(dead_s: float, tau2_s: float) -> None:
    rng = np.random.default_rng(7)
    duty = staircase_duty(rng, 400)
    v = simulate_open_loop(0.62, 0.11, dead_s, 0.09, duty, DT, tau2_s=tau2_s)
    t = np.arange(duty.size) * DT
    fit = identify_wheel("right", t, duty, v + rng.normal(0.0, 0.003, v.size))
    assert fit.gain_m_s == pytest.approx(0.62, rel=0.02)
    assert fit.tau_s == pytest.approx(0.11, rel=0.05)
    assert fit.deadband == pytest.approx(0.09, abs=0.01)
    # a small lag and a dead time look alike in noisy data: their sum is what is pinned down
    assert fit.dead_time_s + fit.tau2_s == pytest.approx(dead_s + tau2_s, abs=0.006)
    assert fit.r2 > 0.99 and not fit.warnings


def test_fit_refuses_runs_that_cannot_identify() -> None:
    t = np.arange(100) * DT
    with pytest.raises(IdentificationError, match="hardly moved"):
        identify_wheel("left", t, np.full(100, 0.03), np.zeros(100))
    with pytest.raises(IdentificationError, match="at least 20"):
        identify_wheel("left", t[:10], np.linspace(0, 1, 10), np.linspace(0, 0.5, 10))


def _staircase_on_fake_bot() -> tuple[FakeBot, object]:
    bot = FakeBot(load_world("empty"), seed=2, config=SimConfig(lidar_enabled=False))
    samples = []
    for level, dwell_s in ((0.0, 0.2), (0.12, 0.8), (0.3, 0.8), (0.2, 0.8), (0.0, 0.6)):
        for _ in range(round(dwell_s / DT)):
            bot.command_wheel_speeds(level, level)
            samples += bot.advance(DT).telemetry
    return bot, samples


def test_fit_finds_the_fake_bots_motors_from_a_closed_loop_staircase() -> None:
    bot, samples = _staircase_on_fake_bot()
    t, left, right = wheel_traces(samples, 0.0)  # type: ignore[arg-type]
    plant = bot.config.plant
    for trace, gain_rad_s, tau, band in (
        (left, plant.motor_gain_left_rad_s, plant.motor_tau_left_s, plant.deadband_left),
        (right, plant.motor_gain_right_rad_s, plant.motor_tau_right_s, plant.deadband_right),
    ):
        fit = identify_wheel("left", t, trace.duty, trace.measured_m_s)
        # the bot counts with the nominal 32 mm wheel: its m/s are true rad/s · 16 mm
        k_true = gain_rad_s * 0.016 / (1 - band)
        assert fit.gain_m_s == pytest.approx(k_true, rel=0.02)
        assert fit.deadband == pytest.approx(band, abs=0.01)
        assert fit.tau_s == pytest.approx(tau, rel=0.03)
        # the second lag is the bot's speed filter (0.6 per 20 ms tick: −20 ms / ln 0.4 = 22 ms)
        assert fit.tau2_s == pytest.approx(-DT / math.log(0.4), abs=0.004)
        assert fit.dead_time_s < DT
        assert fit.r2 > 0.999


def test_simc_and_lambda_formulas() -> None:
    m = model(gain_m_s=0.5, tau_s=0.1, dead_time_s=0.03)
    current = WheelGains(integral_limit=0.4)
    simc = propose_gains(m, current, rule="simc")  # τc = θ
    assert simc.closed_loop_tau_s == pytest.approx(0.03)
    assert simc.gains.kp == pytest.approx(0.1 / (0.5 * 0.06))
    assert simc.gains.ki == pytest.approx(simc.gains.kp / min(0.1, 4 * 0.06))
    assert simc.gains.trim == 0.0 and simc.gains.kd == 0.0
    assert simc.gains.integral_limit == 1.0  # no feed-forward: the integral carries all
    slow_plant = model(gain_m_s=0.5, tau_s=0.5, dead_time_s=0.03)
    fast = propose_gains(slow_plant, current, rule="simc", closed_loop_tau_s=0.005)
    assert fast.gains.ki == pytest.approx(fast.gains.kp / (4 * 0.035))  # τI = 4(τc + θ) < τ
    lam = propose_gains(m, current, rule="lambda", feedforward="model")
    assert lam.closed_loop_tau_s == pytest.approx(0.1)
    assert lam.gains.kp == pytest.approx(0.1 / (0.5 * 0.13))
    assert lam.gains.ki == pytest.approx(lam.gains.kp / 0.1)
    assert lam.gains.trim == pytest.approx(2.0)
    assert lam.gains.integral_limit == 0.4
    assert propose_gains(m, WheelGains(trim=1.3), feedforward="keep").gains.trim == 1.3
    with pytest.raises(ValueError):
        propose_gains(m, current, rule="ziegler")  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        propose_gains(m, current, closed_loop_tau_s=0.0)


def test_lambda_tuning_without_dead_time_gives_a_first_order_closed_loop() -> None:
    # PI with τI = τ cancels the plant's pole: the loop is 1/(λ s), the closed loop 1/(λ s + 1).
    m = model(dead_time_s=0.0, deadband=0.0, tau_s=0.1)
    lam = 0.25
    gains = propose_gains(m, WheelGains(), rule="lambda", closed_loop_tau_s=lam).gains
    pred = predict_step(m, gains, setpoint_m_s=0.3, hold_s=2.0, dt_s=0.001)
    assert pred.metrics is not None
    assert pred.metrics.rise_time_s == pytest.approx(lam * math.log(9), rel=0.02)
    assert pred.metrics.overshoot_pct < 0.5
    t = pred.t_s[pred.t_s >= 0]
    expected = 0.3 * (1 - np.exp(-t / lam))
    np.testing.assert_allclose(pred.measured_m_s[pred.t_s >= 0], expected, atol=0.003)


def test_prediction_runs_the_bots_pid_on_the_fake_bots_motor() -> None:
    # With a model equal to the motor (no encoder, no filter), the prediction and the fake bot's
    # own loop differ only by the measurement chain: both settle at the setpoint.
    pred = predict_step(model(), WheelGains(), setpoint_m_s=0.25, hold_s=1.5)
    assert pred.metrics is not None
    assert pred.metrics.final == pytest.approx(0.25, abs=1e-3)
    assert pred.duty[pred.t_s < 0].tolist() == [0.0] * int(np.count_nonzero(pred.t_s < 0))
    assert pred.duty[pred.t_s >= 0][0] == pytest.approx(1.6 * 0.25 + 0.8 * 0.25 + 12 * 0.25 * DT)


def test_proposal_predicts_both_gain_sets_for_both_wheels() -> None:
    models = (model(), model(gain_m_s=0.63, tau_s=0.11, deadband=0.09))
    prop = tuning_proposal(models, PidGains(), setpoint_m_s=0.3)
    assert prop.gains.left == prop.proposals[0].gains
    for cur, new in zip(prop.predicted_current, prop.predicted_proposed, strict=True):
        assert cur.metrics is not None and new.metrics is not None
        assert new.metrics.settling_time_s is not None and cur.metrics.settling_time_s is not None
        # the fake bot's defaults overshoot by about 20 %; SIMC settles faster with less
        assert new.metrics.overshoot_pct < cur.metrics.overshoot_pct
        assert new.metrics.settling_time_s < cur.metrics.settling_time_s


def test_fit_survives_time_stamps_that_jitter_and_refuses_a_run_with_gaps() -> None:
    # Bot times around 1.7e9 s carry float rounding of ~0.2 µs; samples must not slip a period.
    rng = np.random.default_rng(3)
    duty = staircase_duty(rng)
    v = simulate_open_loop(0.68, 0.08, 0.015, 0.06, duty, DT)
    t = np.arange(duty.size) * DT + rng.uniform(-3e-7, 3e-7, duty.size)
    t[1:] -= 1e-8 * np.arange(1, duty.size)  # a median period a little under 20 ms
    fit = identify_wheel("left", t, duty, v)
    assert fit.dead_time_s == pytest.approx(0.015, abs=0.002)
    assert fit.r2 > 0.999
    keep = np.ones(duty.size, dtype=bool)
    keep[100:120] = False  # 20 of 300 samples lost
    with pytest.raises(IdentificationError, match="missing"):
        identify_wheel("left", t[keep], duty[keep], v[keep])


def test_a_proposal_serves_as_json_valid_against_its_schema() -> None:
    import jsonschema  # a test dependency (pyproject): missing, the test fails, not skips

    from botlab.jsonable import json_schema, to_jsonable

    models = (model(), model(tau2_s=0.02))
    prop = tuning_proposal(models, PidGains(), setpoint_m_s=0.3)
    data = to_jsonable(prop)
    jsonschema.validate(data, json_schema(TuningProposal))
    assert data["gains"]["left"]["kp"] == pytest.approx(prop.gains.left.kp, rel=1e-6)
    assert len(data["predicted_proposed"][1]["measured_m_s"]) == prop.predicted_proposed[1].t_s.size
