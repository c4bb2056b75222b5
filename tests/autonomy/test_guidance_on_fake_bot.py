"""The guidance node driving the fake bot's real physics (motor lag, deadband, slip), with the
true pose standing in for SLAM and a path planned on the true map: this isolates the tracker
from SLAM and from planning on a partial map. In lockstep on sim time (`server.lockstep`)."""

from __future__ import annotations

import math

import pytest

from bot.node import SimNodeConfig
from bot.sim.fakebot import SimConfig
from bot.world import load_world
from botlab import codec
from botlab.channels import CONTROLLER_PATH, GUIDANCE_STATUS, SLAM_POSE, TRUE_POSE
from botlab.codec import pose_from_lcm
from botlab.messages import Path2D
from botlab.types import Pose2D, wrap_angle
from lcmtypes import guidance_status_t, pose2D_t
from server.guidance.config import GuidanceConfig
from server.lockstep import Lockstep
from server.planning import astar
from server.planning.config import PlannerConfig
from server.planning.cspace import compute_cspace


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_guidance_follows_a_maze_path_on_the_fake_bot() -> None:
    world = load_world("maze")
    goal = Pose2D(2.225, 2.225, math.pi)
    cfg = PlannerConfig(inflation_radius_m=0.12)
    plan = astar.plan(
        compute_cspace(world.to_occupancy_grid(), cfg),
        (world.start.x, world.start.y),
        (goal.x, goal.y),
        cfg,
    )
    path = [Pose2D(float(x), float(y)) for x, y in plan.waypoints_xy_m]
    path[-1] = Pose2D(path[-1].x, path[-1].y, goal.theta)
    assert len(path) >= 4, "a path with corners"

    # in lockstep (server.lockstep): the node and the sim stepped together on sim time, so
    # the drive is the same whatever the machine's load
    stack = Lockstep(SimNodeConfig(world="maze", sim=SimConfig(lidar_enabled=False)), ("guidance",))
    bus = stack.bus
    truth: list[Pose2D] = []
    statuses: list[guidance_status_t] = []

    def on_truth(msg: pose2D_t) -> None:
        truth.append(pose_from_lcm(msg))
        if len(truth) % 5 == 0:  # 10 Hz, like a SLAM pose
            bus.publish(SLAM_POSE, msg)

    bus.subscribe(TRUE_POSE, pose2D_t, on_truth)
    bus.subscribe(GUIDANCE_STATUS, guidance_status_t, statuses.append)
    try:
        stack.run_for(2.0)
        assert truth, "the sim does not run"
        assert statuses, "the guidance node did not start"
        bus.publish(CONTROLLER_PATH, codec.PATH.to_lcm(Path2D(tuple(path), truth[-1].t)))
        t0 = truth[-1].t
        stack.run_for(120.0, lambda: statuses[-1].state == guidance_status_t.REACHED)
        assert statuses[-1].state == guidance_status_t.REACHED
        elapsed = truth[-1].t - t0
        collisions = stack.sim.bot.collisions
    finally:
        stack.close()
    end = truth[-1]
    tol = GuidanceConfig()
    assert math.hypot(end.x - goal.x, end.y - goal.y) <= tol.goal_tolerance_m + 0.01
    assert abs(wrap_angle(end.theta - goal.theta)) <= 2 * tol.goal_heading_tolerance_rad
    assert collisions == 0
    print(f"{plan.length_m:.2f} m path with {len(path)} waypoints in {elapsed:.1f} s sim")
