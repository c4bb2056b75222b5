"""The fake bot on real LCM: another process receives it, commands reach it, junk is dropped."""

from __future__ import annotations

import collections
import math
import subprocess
import time
from collections.abc import Iterator

import numpy as np
import pytest

from bot.cli import start_sim_process
from bot.node import (
    SIM_EPOCH_S,
    SUBSCRIBED_CHANNELS,
    SimNode,
    SimNodeConfig,
    checked_gains,
    motor_pwm,
    motor_velocities,
)
from botlab import channels as ch
from botlab import codec
from botlab.bus import Bus
from botlab.messages import EncoderReading, PidGains, WheelGains, WheelTelemetry
from lcmtypes import (
    lidar_t,
    mbot_encoders_t,
    mbot_motor_vel_t,
    motion_cmd_t,
    odometry_config_t,
    pose2D_t,
    sim_status_t,
    timestamp_t,
    twist2D_t,
)

PUBLISHED = (
    ch.MBOT_ENCODERS,
    ch.MBOT_IMU,
    ch.MBOT_ODOMETRY,
    ch.MBOT_VEL,
    ch.MBOT_MOTOR_VEL,
    ch.MBOT_MOTOR_PWM,
    ch.WHEEL_TELEMETRY,
    ch.LIDAR,
    ch.TRUE_POSE,
    ch.PID_GAINS,
    ch.MOTION_STATUS,
    ch.ODOMETRY_STATUS,
    ch.MBOT_TIMESYNC,
    ch.SIM_STATUS,
)


def vel_cmd(vx: float, wz: float) -> twist2D_t:
    msg = twist2D_t()
    msg.vx, msg.vy, msg.wz = vx, 0.0, wz
    return msg


@pytest.fixture
def sim_process(lcm_url: str) -> Iterator[subprocess.Popen[bytes]]:
    proc = start_sim_process(
        world="square",
        speed=4.0,
        seed=1,
        lcm_url=lcm_url,
        extra_args=["--duration", "300"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    yield proc
    proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


@pytest.mark.slow
def test_messages_cross_real_lcm_between_processes(
    sim_process: subprocess.Popen[bytes], lcm_url: str
) -> None:
    bus = Bus(lcm_url)
    raw: dict[str, list[bytes]] = collections.defaultdict(list)
    for name in PUBLISHED:
        bus.subscribe_raw(name, lambda channel, data: raw[channel].append(data))
    deadline = time.monotonic() + 30.0
    while not raw[ch.LIDAR] and time.monotonic() < deadline:  # the child starts up
        bus.handle(0.1)
        assert sim_process.poll() is None, sim_process.stderr.read() if sim_process.stderr else ""
    assert raw[ch.LIDAR], "no LIDAR from botlab sim"
    # Drive forward until the true pose has moved 0.3 m (commands every ~0.1 s of sim time).
    first_truth = pose2D_t.decode(raw[ch.TRUE_POSE][-1])
    moved = 0.0
    deadline = time.monotonic() + 30.0
    while moved < 0.3 and time.monotonic() < deadline:
        bus.publish(ch.MBOT_VEL_CMD, vel_cmd(0.2, 0.0))
        pause = time.monotonic() + 0.025
        while time.monotonic() < pause:
            bus.handle(0.005)
        moved = pose2D_t.decode(raw[ch.TRUE_POSE][-1]).x - first_truth.x
    bus.publish(ch.MBOT_VEL_CMD, vel_cmd(0.0, 0.0))
    # The bot obeyed: the true pose moved forward (+x in the square world).
    assert moved >= 0.3
    # Keep listening until two more timesyncs (2 s of sim time) have come.
    n_sync = len(raw[ch.MBOT_TIMESYNC])
    while len(raw[ch.MBOT_TIMESYNC]) < n_sync + 2 and time.monotonic() < deadline:
        bus.handle(0.05)
    for name in PUBLISHED:
        assert raw[name], f"nothing on {name}"
    # Rates on the sim clock: 50 Hz control channels, 8 Hz LIDAR, 1 Hz timesync.
    enc_utimes = np.array([mbot_encoders_t.decode(d).utime for d in raw[ch.MBOT_ENCODERS]])
    assert np.median(np.diff(enc_utimes)) == 20_000
    assert enc_utimes[0] >= SIM_EPOCH_S * 1e6
    scans = [lidar_t.decode(d) for d in raw[ch.LIDAR]]
    assert np.median(np.diff([s.utime for s in scans])) == 125_000
    assert all(s.num_ranges == 360 for s in scans)
    sync = [timestamp_t.decode(d).utime for d in raw[ch.MBOT_TIMESYNC]]
    assert len(sync) >= 2 and np.all(np.diff(sync) == 1_000_000)
    status = sim_status_t.decode(raw[ch.SIM_STATUS][-1])
    assert status.world == "square" and status.collisions == 0
    assert (status.start.x, status.start.y) == pytest.approx((1.0, 1.0))
    bus.stop()


@pytest.fixture
def node(lcm_url: str) -> Iterator[SimNode]:
    sim_node = SimNode(SimNodeConfig(world="square", speed=0.0, seed=2, lcm_url=lcm_url))
    yield sim_node
    sim_node.bus.stop()


def step_until(node: SimNode, done: collections.abc.Callable[[], bool], steps: int = 200) -> None:
    for _ in range(steps):
        node.bus.handle_pending(0.01)
        node.step()
        if done():
            return


def test_malformed_bytes_on_every_subscribed_channel_are_dropped(
    node: SimNode, lcm_url: str
) -> None:
    sender = Bus(lcm_url)
    for name in SUBSCRIBED_CHANNELS:
        sender.publish_bytes(name, b"\x00\x01 not an LCM message")
        sender.publish_bytes(name, b"")
    nan = vel_cmd(math.nan, 0.0)
    sender.publish(ch.MBOT_VEL_CMD, nan)
    bad_motion = motion_cmd_t()
    bad_motion.kind = 42
    sender.publish(ch.MOTION_CMD, bad_motion)

    def all_counted() -> bool:
        stats = node.bus.stats
        # an unknown motion kind does not decode (the codec refuses codes it has no name for)
        return all(stats[name].decode_errors >= 2 for name in SUBSCRIBED_CHANNELS) and (
            stats[ch.MBOT_VEL_CMD].handler_errors >= 1 and stats[ch.MOTION_CMD].decode_errors >= 3
        )

    t0 = node.bot.t
    step_until(node, all_counted)
    assert all_counted(), {
        k: (v.decode_errors, v.handler_errors) for k, v in node.bus.stats.items()
    }
    assert node.dropped_counts()[ch.ODOMETRY_CONFIG] >= 2
    # The bot runs on and still obeys good commands.
    assert node.bot.t > t0
    x0 = node.bot.true_pose.x
    for _ in range(20):
        sender.publish(ch.MBOT_VEL_CMD, vel_cmd(0.2, 0.0))
        step_until(node, lambda: False, steps=5)
    assert node.bot.true_pose.x - x0 > 0.1
    sender.stop()


def test_commands_over_lcm_reach_the_bot(node: SimNode, lcm_url: str) -> None:
    sender = Bus(lcm_url)
    sender.send(ch.PID_GAINS_SET, codec.PID_GAINS, PidGains(WheelGains(kp=1.5), WheelGains(kp=2.5)))
    config = odometry_config_t()
    config.c_left, config.c_right, config.track_m = 1.01, 0.0, 0.0825
    config.gyrodometry_enabled, config.gyro_threshold_rad = False, 0.0
    sender.publish(ch.ODOMETRY_CONFIG, config)
    reset = pose2D_t()
    reset.x, reset.y, reset.theta = 1.0, 2.0, 0.5
    sender.publish(ch.MBOT_ODOMETRY_RESET, reset)
    motion = motion_cmd_t()
    motion.id, motion.kind, motion.angle_rad = 7, motion_cmd_t.TURN, math.pi / 2
    sender.publish(ch.MOTION_CMD, motion)

    def applied() -> bool:
        return node.bot.gains.right.kp == 2.5 and node.bot.motion_status.id == 7

    step_until(node, applied)
    assert node.bot.gains.left.kp == 1.5
    status = node.bot.odometry_status
    assert (status.c_left, status.c_right) == pytest.approx((1.01, 1.0))  # 0 keeps the old value
    assert status.track_m == pytest.approx(0.0825)
    assert not status.gyrodometry_enabled
    step_until(node, lambda: node.bot.motion_status.state == 2, steps=300)
    assert node.bot.motion_status.state == 2  # DONE
    assert node.bot.odometry_pose.theta == pytest.approx(0.5 + math.pi / 2, abs=math.radians(1.0))
    # Wheel-speed mode: MBot signs (forward = left +, right −), wheel rad/s.
    wheels = mbot_motor_vel_t()
    wheels.velocity = [10.0, -10.0, 0.0]
    x0 = node.bot.odometry_pose
    for _ in range(10):
        sender.publish(ch.MBOT_MOTOR_VEL_CMD, wheels)
        step_until(node, lambda: False, steps=5)
    moved = math.hypot(node.bot.odometry_pose.x - x0.x, node.bot.odometry_pose.y - x0.y)
    assert moved > 0.1
    assert node.bot.onboard.mode.value == "wheels"
    sender.stop()


def test_wire_signs_follow_the_mbot_convention() -> None:
    enc = codec.ENCODERS.to_lcm(EncoderReading(1.5, 100, -98, 5, -5, 0.02))
    assert list(enc.ticks) == [100, -98, 0] and list(enc.delta_ticks) == [5, -5, 0]
    assert enc.delta_time == 20_000 and enc.utime == 1_500_000
    tel = WheelTelemetry(1.0, (0.2, 0.2), (0.16, 0.16), (0.4, 0.45), (0.0, 0.0))
    vel = codec.MOTOR_VELOCITIES.to_lcm(motor_velocities(tel, wheel_radius_m=0.016))
    assert list(vel.velocity) == pytest.approx([10.0, -10.0, 0.0])  # forward: left +, right −
    assert list(codec.MOTOR_PWM.to_lcm(motor_pwm(tel)).pwm) == pytest.approx([0.4, -0.45, 0.0])


def test_bad_gains_are_refused() -> None:
    gains = PidGains(WheelGains(kp=1.0, ki=2.0, trim=1.5), WheelGains(integral_limit=-0.3))
    assert checked_gains(gains).right.integral_limit == 0.3
    with pytest.raises(ValueError, match="non-finite"):
        checked_gains(PidGains(WheelGains(kp=math.inf), WheelGains()))


def test_cli_refuses_an_unknown_world(lcm_url: str) -> None:
    import argparse

    from bot import cli

    parser = argparse.ArgumentParser()
    cli.configure(parser)
    args = parser.parse_args(["--world", "no-such-world", "--lcm-url", lcm_url])
    assert cli.run(args) == 2


def test_sim_runs_in_process_on_a_thread(lcm_url: str) -> None:
    from bot.node import start_sim_thread

    node, thread, stop = start_sim_thread(
        SimNodeConfig(world="empty", speed=0.0, lcm_url=lcm_url, duration_s=2.0)
    )
    thread.join(timeout=60)
    stop.set()
    assert not thread.is_alive()
    assert node.bot.t == pytest.approx(SIM_EPOCH_S + 2.0)
    assert node.published > 8 * 100  # 2 s of 50 Hz channels
    node.bus.stop()
