"""The bot's clock seen through message stamps, on a stepped wall clock."""

from __future__ import annotations

import itertools
import math

import pytest

from botlab.clock import BotClock

DT_S = 0.02  # 50 Hz odometry


def feed(clock: BotClock, bot_s: float, wall_s: float, n: int) -> list[float | None]:
    """n stamps DT_S apart from bot_s, arriving in real time from wall_s."""
    return [clock.observe(bot_s + i * DT_S, wall_s + i * DT_S) for i in range(n)]


def test_follows_stamps_and_runs_on_at_wall_rate_when_they_stop() -> None:
    clock = BotClock()
    assert clock.now(0.0) is None
    assert feed(clock, 100.0, 0.0, 3) == pytest.approx([100.0, 100.02, 100.04])
    assert clock.now(0.04) == pytest.approx(100.04)
    assert clock.now(0.04 + clock.hold_s) == pytest.approx(100.04), "held a moment"
    assert clock.now(1.04 + clock.hold_s) == pytest.approx(101.04), "then at wall rate"
    # a SLAM pose from an older scan is used as it is and does not move the clock back
    assert clock.observe(99.9, 0.05) == pytest.approx(99.9)
    assert clock.now(0.05) == pytest.approx(100.04)
    assert clock.dropped == 0


def test_a_stamp_in_the_year_2100_is_dropped_and_counted() -> None:
    clock = BotClock()
    feed(clock, 100.0, 0.0, 10)
    assert clock.observe(4.1e9, 0.2) is None
    assert clock.observe(100.2, 0.2) == pytest.approx(100.2), "the next stamp is fine"
    assert clock.now(0.2) == pytest.approx(100.2)
    assert clock.dropped == 1
    assert clock.observe(math.nan, 0.2) is None
    assert clock.dropped == 2


def test_a_bot_restart_is_followed_and_local_time_runs_on() -> None:
    clock = BotClock()
    feed(clock, 3600.0, 0.0, 10)  # up for an hour
    before = clock.now(0.18)
    assert before is not None
    # restarted: 5 s of silence, then its clock counts from zero again
    out = feed(clock, 0.0, 5.2, 10)
    n = clock.confirm_count
    assert out[: n - 1] == [None] * (n - 1), "held until a few stamps agree"
    assert clock.restarts == 1 and clock.dropped == n - 1
    local = [t for t in out if t is not None]
    wall_s = 5.2 + (n - 1) * DT_S  # when the restart is confirmed
    assert local[0] == pytest.approx(before + wall_s - 0.18 - clock.hold_s)
    assert all(b - a == pytest.approx(DT_S) for a, b in itertools.pairwise(local))
    assert clock.to_bot(local[-1]) == pytest.approx(9 * DT_S), "stamps out are on its new clock"


def test_a_clock_that_starts_in_the_far_future_gives_way_to_the_real_one() -> None:
    clock = BotClock()
    assert clock.observe(4.1e9, 0.0) is not None  # the very first stamp cannot be judged
    out = feed(clock, 50.0, 0.02, 5)
    assert out[clock.confirm_count - 1] is not None
    assert clock.restarts == 1
    now = clock.now(0.1)
    assert now is not None
    assert clock.to_bot(now) == pytest.approx(50.08)


def test_a_lagging_source_between_fresh_stamps_is_no_restart() -> None:
    # SLAM poses 3 s behind (a swamped SLAM node) interleaved with odometry
    clock = BotClock()
    for i in range(50):
        clock.observe(100.0 + i * DT_S, i * DT_S)
        clock.observe(97.0 + i * DT_S, i * DT_S)
    assert clock.restarts == 0
    assert clock.now(49 * DT_S) == pytest.approx(100.0 + 49 * DT_S)


def test_stamps_after_a_long_silence_are_taken_at_once() -> None:
    clock = BotClock()
    feed(clock, 100.0, 0.0, 5)
    # the link was down for 30 s; the bot's clock ran on
    assert clock.observe(130.1, 30.1) == pytest.approx(130.1)
    assert clock.jumps == 0 and clock.dropped == 0


def test_wall_when_says_when_the_clock_gets_to_a_time_without_stamps() -> None:
    clock = BotClock(hold_s=0.1)
    assert clock.wall_when(5.0, 0.0) is None
    clock.observe(10.0, 100.0)
    # stamps stand still for hold_s, then the clock runs at wall rate
    assert clock.wall_when(10.05, 100.02) == pytest.approx(100.15)
    later = clock.wall_when(10.05, 100.02)
    assert later is not None and clock.now(later) == pytest.approx(10.05)
    assert clock.now(later - 1e-3) < 10.05
    assert clock.wall_when(9.0, 100.02) == 100.02  # there already
    assert clock.wall_when(10.05, 101.0) == 101.0  # past it already
