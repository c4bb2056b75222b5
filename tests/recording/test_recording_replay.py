"""Replay: original timing (on a fake clock), start, loop, and never a command to the bot."""

from __future__ import annotations

import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import pytest
from recording_helpers import T0_US, drive_log

from botlab.bus import Bus
from botlab.channels import DEFAULT_LCM_URL
from botlab.cli import command
from botlab.recording.pacing import COMMAND_CHANNELS, ReplayConfig, is_robot_bus
from botlab.recording.player import Player


class FakeClock:
    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s

    def sleep(self, dt_s: float) -> None:
        self.now_s += dt_s


def play(path: Path, config: ReplayConfig) -> tuple[list[tuple[float, str]], Player]:
    clock = FakeClock()
    sent: list[tuple[float, str]] = []
    player = Player(
        path,
        lambda channel, _data: sent.append((clock(), channel)),
        config,
        clock_s=clock,
        sleep_s=clock.sleep,
    )
    player.run()
    return sent, player


def test_command_channels_are_the_to_bot_rows_of_the_table() -> None:
    assert {"MBOT_VEL_CMD", "MOTION_CMD", "MBOT_MOTOR_VEL_CMD", "PID_GAINS_SET"} <= (
        COMMAND_CHANNELS
    )
    assert "PATH_REQUEST" not in COMMAND_CHANNELS and "LIDAR" not in COMMAND_CHANNELS


def test_plays_with_the_original_timing_scaled_and_drops_commands(tmp_path: Path) -> None:
    events = drive_log(tmp_path / "drive.lcm", seconds=2.0)
    sent, player = play(tmp_path / "drive.lcm", ReplayConfig(speed=2.0))
    expected = [(t, c) for t, c, _d in events if c not in COMMAND_CHANNELS]
    assert [c for _t, c in sent] == [c for _t, c in expected]
    start = sent[0][0]
    for (wall_s, _c), (t_us, _c2) in zip(sent, expected, strict=True):
        assert wall_s - start == pytest.approx((t_us - T0_US) / 1e6 / 2.0, abs=1e-9)
    commands = Counter(c for _t, c, _d in events if c in COMMAND_CHANNELS)
    assert player.stats.dropped_commands == dict(commands) and sum(commands.values()) == 8
    assert player.stats.passes == 1 and max(player.stats.lateness_s) == pytest.approx(0.0)


def test_start_seeks_and_primes_with_the_latest_of_each_channel(tmp_path: Path) -> None:
    events = drive_log(tmp_path / "drive.lcm", seconds=3.0)
    sent, _player = play(tmp_path / "drive.lcm", ReplayConfig(start_s=1.7))
    start_us = T0_US + 1_700_000
    primed = {c for t, c, _d in events if t < start_us and c not in COMMAND_CHANNELS}
    after = [c for t, c, _d in events if t >= start_us and c not in COMMAND_CHANNELS]
    assert sorted(c for _t, c in sent[: len(primed)]) == sorted(primed)
    assert [c for _t, c in sent[len(primed) :]] == after
    assert all(t == sent[0][0] for t, _c in sent[: len(primed) + 1])
    with pytest.raises(ValueError, match="past the end"):
        play(tmp_path / "drive.lcm", ReplayConfig(start_s=3.5))


def test_loop_plays_again_until_stopped(tmp_path: Path) -> None:
    events = drive_log(tmp_path / "drive.lcm", seconds=1.0)
    per_pass = sum(1 for _t, c, _d in events if c not in COMMAND_CHANNELS)
    clock = FakeClock()
    count = 0

    def publish(_channel: str, _data: bytes) -> None:
        nonlocal count
        count += 1
        if count == 2 * per_pass + 5:
            player.stop()

    player = Player(
        tmp_path / "drive.lcm",
        publish,
        ReplayConfig(loop=True),
        clock_s=clock,
        sleep_s=clock.sleep,
    )
    player.run()
    assert player.stats.passes == 3 and count == 2 * per_pass + 5


def test_the_robot_bus_is_recognised() -> None:
    robot = [DEFAULT_LCM_URL, "udpm://239.255.76.67:7700?ttl=1"]
    assert is_robot_bus("udpm://239.255.76.67:7667?ttl=1", robot)
    assert is_robot_bus("udpm://239.255.76.67:7700", robot)
    assert not is_robot_bus("udpm://239.255.76.67:7668?ttl=0", robot)


def botlab_replay(log: Path, *args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    argv = command("replay", str(log), *args)
    return subprocess.run(argv, capture_output=True, text=True, check=check)


def test_botlab_replay_refuses_the_robot_bus(tmp_path: Path) -> None:
    drive_log(tmp_path / "drive.lcm", seconds=0.5)
    out = botlab_replay(tmp_path / "drive.lcm", "--lcm-url", DEFAULT_LCM_URL, check=False)
    assert out.returncode == 2 and "robot's bus" in out.stderr


def test_botlab_replay_and_lcm_logplayer_put_the_same_messages_on_the_bus(
    tmp_path: Path, lcm_url: str
) -> None:
    """The LCM side, and LCM's own player reading the same BotLab-written log."""
    events = drive_log(tmp_path / "drive.lcm", seconds=1.0)
    expected = Counter(c for _t, c, _d in events if c not in COMMAND_CHANNELS)
    bus = Bus(lcm_url)
    received: list[str] = []
    bus.subscribe_raw(".*", lambda channel, _data: received.append(channel))
    bus.start()
    try:
        out = botlab_replay(tmp_path / "drive.lcm", "--lcm-url", lcm_url, "--speed", "4")
        assert "dropped commands to the bot: MBOT_VEL_CMD 2, MOTION_CMD 2" in out.stdout
        time.sleep(0.3)
        assert Counter(received) == expected
        received.clear()
        logplayer = Path(sys.executable).with_name("lcm-logplayer")
        subprocess.run(
            [str(logplayer), "--speed=4", f"--lcm-url={lcm_url}", str(tmp_path / "drive.lcm")],
            check=True,
            capture_output=True,
            timeout=30,
        )
        time.sleep(0.3)
        assert Counter(received) == expected + Counter(
            c for _t, c, _d in events if c in COMMAND_CHANNELS
        )
    finally:
        bus.stop()
