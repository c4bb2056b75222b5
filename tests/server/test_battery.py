"""The battery readout: MBOT_ANALOG_IN's `volts[3]` to volts, a charge estimate and a level with
hysteresis (pure), its alerts (the monitor), and the server end to end (bad input dropped and
counted)."""

from __future__ import annotations

import itertools
import math
import struct
from typing import Any

import pytest
from fastapi.testclient import TestClient
from server_helpers import wait_for

import lcmtypes
from botlab import channels as ch
from botlab.codec import channel_codec
from botlab.messages import AnalogReading
from server.model.battery import (
    BatteryConfig,
    BatteryLevel,
    battery_level,
    battery_readout,
    percent_estimate,
    worth_showing,
)
from server.station.monitor import Monitor
from server.station.state import GroundState

CFG = BatteryConfig()


def reading(battery_v: float, t: float = 5.0) -> AnalogReading:
    return AnalogReading(t, (0.5, 1.25, 0.0, battery_v))


# -- the codec ---------------------------------------------------------------------------------


def test_the_analog_codec_round_trips_and_names_the_battery_slot() -> None:
    codec = channel_codec(ch.MBOT_ANALOG_IN)
    assert codec.lcm_type is lcmtypes.mbot_analog_t and codec.py_type is AnalogReading
    sent = reading(11.5, t=1_700_000_000.25)
    data = codec.encode(sent)
    assert len(data) == 8 + 8 + 4 * 4  # fingerprint, utime, float[4]: the MBot's layout
    back = codec.decode(data)
    assert back == sent and back.battery_v == 11.5
    wire = lcmtypes.mbot_analog_t.decode(data)
    assert wire.utime == 1_700_000_000_250_000 and wire.volts[3] == 11.5


def test_a_wrong_fingerprint_is_refused() -> None:
    codec = channel_codec(ch.MBOT_ANALOG_IN)
    pwm = lcmtypes.mbot_motor_pwm_t()  # 8 + 8 + 12 bytes: a message of another type
    with pytest.raises(ValueError):
        codec.decode(pwm.encode())
    data = bytearray(codec.encode(reading(11.0)))
    data[0] ^= 0xFF  # same size, the fingerprint spoilt
    with pytest.raises(ValueError):
        codec.decode(bytes(data))


# -- the pure readout ----------------------------------------------------------------------------


def test_the_charge_estimate_is_linear_from_empty_to_full_and_clamped() -> None:
    assert percent_estimate(9.0, CFG) == 0.0
    assert percent_estimate(12.6, CFG) == 100.0
    assert percent_estimate(10.8, CFG) == pytest.approx(50.0)
    assert percent_estimate(13.4, CFG) == 100.0 and percent_estimate(0.0, CFG) == 0.0


def walk(volts: list[float], config: BatteryConfig = CFG) -> list[BatteryLevel]:
    level: BatteryLevel | None = None
    out: list[BatteryLevel] = []
    for v in volts:
        level = battery_level(v, level, config)
        out.append(level)
    return out


def test_levels_are_entered_at_their_threshold_and_left_only_past_the_hysteresis() -> None:
    # falling: ok until below 10.5, low until below 9.6
    assert walk([12.0, 10.51, 10.49, 9.61, 9.59]) == ["ok", "ok", "low", "low", "critical"]
    # rising from critical: stays critical until 9.6 + 0.2, low until 10.5 + 0.2
    assert walk([9.5, 9.7, 9.79, 9.81, 10.6, 10.69, 10.71]) == [
        "critical",
        "critical",
        "critical",
        "low",
        "low",
        "low",
        "ok",
    ]
    # a first reading between a threshold and its hysteresis is the better level
    assert walk([10.6]) == ["ok"] and walk([9.7]) == ["low"]


def test_noise_about_a_threshold_does_not_flap() -> None:
    noisy = [10.5 + 0.08 * math.sin(k) for k in range(200)]  # ±0.08 V < hysteresis 0.2 V
    levels = walk([12.0, *noisy])
    changes = sum(1 for a, b in itertools.pairwise(levels) if a != b)
    assert changes == 1 and levels[-1] == "low"
    no_hysteresis = walk([12.0, *noisy], BatteryConfig(hysteresis_v=0.0))
    assert sum(1 for a, b in itertools.pairwise(no_hysteresis) if a != b) > 10


def test_the_readout_and_the_config_checks() -> None:
    r = battery_readout(10.0, 3.5, None, CFG)
    assert (r.volts, r.level, r.t) == (10.0, "low", 3.5)
    assert r.percent_estimate == pytest.approx(100 / 3.6)
    with pytest.raises(ValueError):
        BatteryConfig(warn_below_v=9.0, error_below_v=9.6)
    with pytest.raises(ValueError):
        BatteryConfig(empty_v=12.6, full_v=9.0)
    with pytest.raises(ValueError):
        BatteryConfig(hysteresis_v=-0.1)


# -- the monitor's alert ---------------------------------------------------------------------


def test_the_alert_follows_the_level_a_warning_an_error_then_cleared() -> None:
    state = GroundState()
    monitor = Monitor(state, {})
    level: BatteryLevel | None = None

    def feed(volts: float) -> Any:
        nonlocal level
        readout = battery_readout(volts, 0.0, level, CFG)
        level = readout.level
        monitor.on_battery(readout, CFG)
        return {a.key: a for a in state.alerts()}.get("bot:battery")

    assert feed(12.0) is None
    low = feed(10.3)
    assert low.level.name == "WARNING" and low.active and "10.30 V" in low.message
    assert "below 10.5 V" in low.message
    assert feed(10.4).message == low.message  # the same level: not raised again
    critical = feed(9.5)
    assert critical.level.name == "ERROR" and critical.count == 2 and "9.50 V" in critical.message
    assert feed(9.7).level.name == "ERROR"  # hysteresis
    assert feed(12.1).active is False


# -- the server, end to end ------------------------------------------------------------------


def test_the_server_shows_the_battery_and_drops_bad_readings(
    client: TestClient, publisher: Any
) -> None:
    codec = channel_codec(ch.MBOT_ANALOG_IN)

    def battery() -> Any:
        return client.get("/api/state").json()["battery"]

    publisher.publish_bytes(ch.MBOT_ANALOG_IN, codec.encode(reading(11.7, t=2.0)))
    shown = wait_for(battery)
    assert shown["level"] == "ok" and shown["t"] == 2.0
    assert shown["volts"] == pytest.approx(11.7, abs=1e-5)
    assert shown["percent_estimate"] == pytest.approx(75.0, abs=1e-3)
    nan = bytearray(codec.encode(reading(11.0)))
    nan[-4:] = struct.pack(">f", float("nan"))
    publisher.publish_bytes(ch.MBOT_ANALOG_IN, bytes(nan))
    publisher.publish_bytes(ch.MBOT_ANALOG_IN, lcmtypes.mbot_motor_pwm_t().encode())
    wait_for(lambda: client.get("/api/state").json()["dropped"].get(ch.MBOT_ANALOG_IN) == 2)
    assert battery() == shown
    publisher.publish_bytes(ch.MBOT_ANALOG_IN, codec.encode(reading(9.4, t=3.0)))
    alerts = wait_for(
        lambda: [a for a in client.get("/api/state").json()["alerts"] if a["key"] == "bot:battery"]
    )
    assert alerts[0]["level"] == "error" and battery()["level"] == "critical"


def test_the_board_takes_a_reading_a_period_apart_or_on_a_new_level() -> None:
    shown = battery_readout(11.0, 10.0, None, CFG)
    assert worth_showing(shown, None, CFG)
    assert not worth_showing(battery_readout(11.01, 10.5, "ok", CFG), shown, CFG)
    assert worth_showing(battery_readout(11.01, 11.0, "ok", CFG), shown, CFG)  # a period on
    assert worth_showing(battery_readout(10.4, 10.1, "ok", CFG), shown, CFG)  # low: at once
    assert worth_showing(battery_readout(11.0, 2.0, "ok", CFG), shown, CFG)  # clock went back
