"""The fake bot's battery on MBOT_ANALOG_IN: 10 Hz, sags with motor effort and time, starts at
the configured voltage, seeded noise."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bot.sim.battery import BatteryConfig, BatteryModel
from bot.sim.fakebot import FakeBot, SimConfig
from bot.world import load_world


def test_readings_come_at_10_hz_and_start_at_the_configured_voltage() -> None:
    sim = replace(SimConfig(lidar_enabled=False), battery=BatteryConfig(start_v=10.2))
    bot = FakeBot(load_world("empty"), seed=3, config=sim)
    out = bot.advance(2.0)
    assert len(out.analog) == 20 and len(out.encoders) == 100
    times = np.array([r.t for r in out.analog])
    assert np.allclose(np.diff(times), 0.1)
    volts = np.array([r.battery_v for r in out.analog])
    assert abs(volts.mean() - 10.2) < 0.01 and volts.std() > 0.005  # at rest: start_v + noise
    assert all(max(abs(v) for v in r.volts[:3]) < 0.1 for r in out.analog)  # AIN 0-2 open


def test_the_same_seed_gives_the_same_readings_another_seed_others() -> None:
    def volts(seed: int) -> list[float]:
        bot = FakeBot(load_world("empty"), seed=seed, config=SimConfig(lidar_enabled=False))
        return [r.battery_v for r in bot.advance(1.0).analog]

    assert volts(1) == volts(1) != volts(2)


def test_the_voltage_sags_under_load_and_falls_faster_with_effort() -> None:
    quiet = BatteryConfig(noise_v=0.0)
    idle = BatteryModel(quiet, np.random.default_rng(0))
    busy = BatteryModel(quiet, np.random.default_rng(0))
    for _ in range(60 * 50):  # a minute at 50 Hz
        idle.drain(0.02, (0.0, 0.0))
        busy.drain(0.02, (0.8, -0.8))
    assert quiet.start_v - idle.resting_v == pytest.approx(60 * quiet.idle_drain_v_per_s, rel=1e-6)
    assert quiet.start_v - busy.resting_v > 2 * (quiet.start_v - idle.resting_v)
    assert busy.terminal_v < busy.resting_v - 0.2  # the load sag, while the motors run
    busy.drain(0.02, (0.0, 0.0))
    assert busy.terminal_v == busy.resting_v  # gone when they stop
