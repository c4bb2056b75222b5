"""The guidance node driving the fake bot's real physics (motor lag, deadband, slip), with the
true pose standing in for SLAM and a path planned on the true map: this isolates the tracker
from SLAM and from planning on a partial map."""

from __future__ import annotations

import math
import re
import signal
import subprocess
import time
from pathlib import Path

import pytest

from bot.world import load_world
from botlab import codec
from botlab.bus import Bus
from botlab.channels import CONTROLLER_PATH, GUIDANCE_STATUS, SLAM_POSE, TRUE_POSE
from botlab.cli import command
from botlab.codec import pose_from_lcm
from botlab.messages import Path2D
from botlab.types import Pose2D, wrap_angle
from lcmtypes import guidance_status_t, pose2D_t
from server.guidance.config import GuidanceConfig
from server.planning import astar
from server.planning.config import PlannerConfig
from server.planning.cspace import compute_cspace

ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_guidance_follows_a_maze_path_on_the_fake_bot(lcm_url: str, artifacts_dir: Path) -> None:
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

    log_dir = artifacts_dir / "guidance-on-fake-bot"
    log_dir.mkdir(exist_ok=True)
    procs = []
    for name, argv in (
        ("sim", command("sim", "--world", "maze", "--speed", "2", "--no-lidar")),
        ("guidance", command("node", "guidance")),
    ):
        log = open(log_dir / f"{name}.log", "wb")  # noqa: SIM115 - lives as long as the process
        procs.append(
            subprocess.Popen(
                [*argv, "--lcm-url", lcm_url], stdout=log, stderr=subprocess.STDOUT, cwd=ROOT
            )
        )
    bus = Bus(lcm_url)
    truth: list[Pose2D] = []
    statuses: list[guidance_status_t] = []

    def on_truth(msg: pose2D_t) -> None:
        truth.append(pose_from_lcm(msg))
        if len(truth) % 5 == 0:  # 10 Hz, like a SLAM pose
            bus.publish(SLAM_POSE, msg)

    bus.subscribe(TRUE_POSE, pose2D_t, on_truth)
    bus.subscribe(GUIDANCE_STATUS, guidance_status_t, statuses.append)
    try:
        # a path published before the guidance node subscribed is lost (LCM keeps nothing):
        # wait until the node is up, as its status says, and the sim has run a while
        deadline = time.monotonic() + 60.0
        while (len(truth) < 100 or not statuses) and time.monotonic() < deadline:
            bus.handle(0.05)
        assert truth, "the sim does not run"
        assert statuses, "the guidance node did not start"
        bus.publish(CONTROLLER_PATH, codec.PATH.to_lcm(Path2D(tuple(path), truth[-1].t)))
        t0 = truth[-1].t
        while time.monotonic() < deadline + 60.0 and truth[-1].t - t0 < 120.0:
            bus.handle(0.05)
            if statuses and statuses[-1].state == guidance_status_t.REACHED:
                break
        assert statuses and statuses[-1].state == guidance_status_t.REACHED
        elapsed = truth[-1].t - t0
    finally:
        bus.stop()
        for p in procs:
            p.send_signal(signal.SIGINT)
        for p in procs:
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
    end = truth[-1]
    tol = GuidanceConfig()
    assert math.hypot(end.x - goal.x, end.y - goal.y) <= tol.goal_tolerance_m + 0.01
    assert abs(wrap_angle(end.theta - goal.theta)) <= 2 * tol.goal_heading_tolerance_rad
    found = re.findall(r"(\d+) collisions", (log_dir / "sim.log").read_text("utf-8"))
    assert found and int(found[-1]) == 0
    print(f"{plan.length_m:.2f} m path with {len(path)} waypoints in {elapsed:.1f} s sim")
