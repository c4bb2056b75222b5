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
from server.guidance.follow import Mode
from server.guidance.node import GuidanceNode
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


@pytest.mark.timeout(120)
def test_guidance_drives_through_a_2_s_slam_pause_on_odometry() -> None:
    world = load_world("square")
    start = world.start
    goal = Pose2D(start.x + 1.0 * math.cos(start.theta), start.y + 1.0 * math.sin(start.theta))
    sim = SimNodeConfig(world="square", sim=SimConfig(lidar_enabled=False))
    stack = Lockstep(sim, ("guidance",))
    node = stack.node("guidance")
    assert isinstance(node, GuidanceNode)
    bus = stack.bus
    truth: list[Pose2D] = []
    pause_s = (math.inf, math.inf)  # sim time span in which no SLAM pose is published

    def on_truth(msg: pose2D_t) -> None:
        pose = pose_from_lcm(msg)
        truth.append(pose)
        if len(truth) % 5 == 0 and not pause_s[0] <= pose.t < pause_s[1]:
            bus.publish(SLAM_POSE, msg)  # 10 Hz, the true pose standing in for SLAM

    during: list[tuple[Mode, str]] = []

    def record() -> bool:
        during.append((node.state.mode, node.state.message))
        return False

    bus.subscribe(TRUE_POSE, pose2D_t, on_truth)
    try:
        stack.run_for(1.0)
        path = (Pose2D(start.x, start.y), goal)
        bus.publish(CONTROLLER_PATH, codec.PATH.to_lcm(Path2D(path, truth[-1].t)))
        stack.run_for(1.0)  # under way
        assert node.state.mode is Mode.FOLLOWING
        pause_s = (truth[-1].t, truth[-1].t + 2.0)
        at_pause = truth[-1]
        stack.run_for(2.0, record)
        at_resume = truth[-1]
        stack.run_for(30.0, lambda: node.state.mode is Mode.REACHED)
        collisions = stack.sim.bot.collisions
    finally:
        stack.close()
    assert during and all(mode is not Mode.WAITING_POSE for mode, _ in during), (
        "it kept driving through the pause"
    )
    assert any("on odometry" in message for _, message in during), "on the carried pose"
    moved_m = math.hypot(at_resume.x - at_pause.x, at_resume.y - at_pause.y)
    cfg = GuidanceConfig()
    assert moved_m > cfg.carry_speed_m_s * 1.0, "it moved during the pause"
    assert node.state.mode is Mode.REACHED
    end = truth[-1]
    assert math.hypot(end.x - goal.x, end.y - goal.y) <= cfg.goal_tolerance_m + 0.01
    assert collisions == 0
