"""End to end, a scripted drive of the maze: the SLAM node on sim time in lockstep with the fake
bot (`server.lockstep`), every scan handled, whatever the machine's load; and, in `make bench`
(`-m long`), live: `botlab sim --speed 4` on LCM and the node keeping up on the wall clock."""

from __future__ import annotations

import argparse
import subprocess
from pathlib import Path

import pytest

from bot.cli import sim_command
from bot.world import load_world
from botlab import channels
from botlab.bus import Bus
from botlab.codec import pose_from_lcm, twist_to_lcm
from botlab.types import Pose2D, Twist2D
from lcmtypes import occupancy_grid_t, pose2D_t
from server.eval.metrics import ate
from server.eval.route import RouteFollower, plan_route, steer_for
from server.slam import node as slam_node

ROOT = Path(__file__).resolve().parents[2]
WALL_S = 15.0
SIM_S = 60.0
"""The lockstep drive, s of sim time (what the live test's 15 s at 4× give)."""


@pytest.mark.slow
def test_the_node_on_sim_time_handles_every_scan_of_a_drive_in_lockstep() -> None:
    from bot.node import SimNodeConfig
    from server.lockstep import Lockstep

    world = load_world("maze")
    start = world.start
    origin = [str(v) for v in (start.x, start.y, start.theta)]
    stack = Lockstep(
        SimNodeConfig(world="maze", seed=1),
        nodes=("slam",),
        node_args={"slam": ["--odom-origin", *origin]},
    )
    follower = RouteFollower(plan_route(world, start, length_m=40.0, seed=1))
    truth: list[Pose2D] = []
    estimate: list[Pose2D] = []
    maps: list[int] = []
    bus = stack.bus
    bus.subscribe(channels.TRUE_POSE, pose2D_t, lambda m: truth.append(pose_from_lcm(m)))
    bus.subscribe(channels.SLAM_POSE, pose2D_t, lambda m: estimate.append(pose_from_lcm(m)))
    bus.subscribe(channels.SLAM_MAP, occupancy_grid_t, lambda m: maps.append(m.width))

    def drive() -> bool:
        if truth:
            vx, wz = follower.command(truth[-1])
            bus.publish(channels.MBOT_VEL_CMD, twist_to_lcm(Twist2D(vx, wz, truth[-1].t)))
        return False

    try:
        stack.run_for(SIM_S, drive)
        node = stack.node("slam")
        assert isinstance(node, slam_node.SlamNode)
    finally:
        stack.close()
    counters = node.service.counters
    stats = node.service.slam.stats
    assert truth[-1].t - truth[0].t >= SIM_S - 0.05
    assert counters.scans_in >= 0.95 * SIM_S * 8  # the LIDAR's 8 Hz
    # in lockstep nothing falls behind: every scan but the newest processed, none dropped
    assert counters.stale_dropped == counters.without_odometry == 0
    assert stats.processed >= counters.scans_in - 1
    assert len(maps) >= SIM_S / 2
    assert ate(estimate, truth).rmse_m < 0.05


@pytest.mark.long  # live, on the wall clock: `make bench` (`pytest -m long`)
def test_node_keeps_up_with_the_fake_bot_at_speed_4(lcm_url: str) -> None:
    world = load_world("maze")
    start = world.start
    command = sim_command(
        world="maze", speed=4.0, seed=1, lcm_url=lcm_url, extra_args=["--duration", "120"]
    )
    sim = subprocess.Popen(
        command,
        cwd=ROOT,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        parser = argparse.ArgumentParser()
        slam_node.configure(parser)
        origin = [str(v) for v in (start.x, start.y, start.theta)]
        args = parser.parse_args(["--lcm-url", lcm_url, "--odom-origin", *origin])
        node = slam_node.SlamNode(Bus(lcm_url), slam_node.build_service(args))
        driver = Bus(lcm_url)
        follower = RouteFollower(plan_route(world, start, length_m=40.0, seed=1))
        truth: list[Pose2D] = []
        estimate: list[Pose2D] = []
        maps: list[int] = []
        driver.subscribe(channels.TRUE_POSE, pose2D_t, lambda m: truth.append(pose_from_lcm(m)))
        driver.subscribe(channels.SLAM_POSE, pose2D_t, lambda m: estimate.append(pose_from_lcm(m)))
        driver.subscribe(channels.SLAM_MAP, occupancy_grid_t, lambda m: maps.append(m.width))
        driver.start()

        def send(vx: float, wz: float, t: float) -> None:
            driver.publish(channels.MBOT_VEL_CMD, twist_to_lcm(Twist2D(vx, wz, t)))

        steer_for(WALL_S, follower, truth, send, lambda: node.spin_once(0.005))
        driver.stop()
        node.bus.stop()
    finally:
        sim.terminate()
        sim.wait(timeout=10)
    counters = node.service.counters
    stats = node.service.slam.stats
    assert truth and truth[-1].t - truth[0].t > 2.0 * WALL_S  # the sim did run faster
    handled = stats.scans + counters.stale_dropped + counters.without_odometry
    assert counters.scans_in - handled <= 1  # no backlog: every scan processed or dropped
    assert stats.processed >= 0.5 * counters.scans_in
    assert len(maps) >= WALL_S / 2
    assert ate(estimate, truth).rmse_m < 0.05
