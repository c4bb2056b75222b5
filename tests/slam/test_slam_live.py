"""End to end: `botlab sim --speed 4` on LCM, the SLAM node keeping up, a scripted drive."""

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


@pytest.mark.slow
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
