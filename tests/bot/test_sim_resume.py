"""Issue 19.4: a resumed demo's fake bot starts where it was, not at the world's start (SLAM
resumed its old pose at 3.75, 1.00 while the bot was back at 0.23, 0.23, and the next mission
failed)."""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import pytest

from bot import cli as sim_cli
from bot.node import SIM_EPOCH_S, SimNode, SimNodeConfig
from bot.sim import saved_pose
from bot.world import load_world
from server.app import node_specs, pick_run
from server.cli_demo import SIM_POSE_NAME, demo_settings
from server.cli_demo import configure as configure_demo
from server.core.datadir import CHECKPOINT_NAME, DataDir


def drive(node: SimNode, seconds: float, vx_m_s: float = 0.3, wz_rad_s: float = 0.2) -> None:
    """Command the bot every step (its watchdog stops it otherwise) for `seconds` of sim time."""
    end = node.bot.t + seconds
    while node.bot.t < end:
        node.bot.command_velocity(vx_m_s, wz_rad_s)
        node.step()


def sim_config(args: argparse.Namespace) -> SimNodeConfig:
    """What `botlab sim ARGS` runs (bot.cli.run's config, without starting it)."""
    return SimNodeConfig(
        world=args.world, speed=0.0, seed=args.seed, lcm_url=args.lcm_url,
        pose_file=args.pose_file,
    )  # fmt: skip


def test_a_killed_sim_resumes_its_last_saved_pose(lcm_url: str, tmp_path: Path) -> None:
    pose_file = tmp_path / SIM_POSE_NAME
    config = SimNodeConfig(world="maze", speed=0.0, lcm_url=lcm_url, pose_file=str(pose_file))
    first = SimNode(config)
    start = first.bot.true_pose
    assert first.resumed is None and first.bot.t == SIM_EPOCH_S
    drive(first, 6.0)
    saved = json.loads(pose_file.read_text("utf-8"))  # what a kill -9 leaves: the last save
    moved = math.hypot(first.bot.true_pose.x - start.x, first.bot.true_pose.y - start.y)
    assert moved > 0.5
    first.bus.stop()  # killed: no close(), no last save

    second = SimNode(config)
    truth, odometry = second.bot.true_pose, second.bot.odometry_pose
    assert (truth.x, truth.y, truth.theta) == pytest.approx(
        (saved["truth"]["x"], saved["truth"]["y"], saved["truth"]["theta"])
    )
    assert (odometry.x, odometry.y, odometry.theta) == pytest.approx(
        (saved["odometry"]["x"], saved["odometry"]["y"], saved["odometry"]["theta"])
    )
    assert second.bot.t == pytest.approx(saved["t_s"])  # the clock goes on, never back
    # the last save is at most SAVE_PERIOD_S (+ one step) behind the killed bot
    behind = math.hypot(first.bot.true_pose.x - truth.x, first.bot.true_pose.y - truth.y)
    assert behind <= 0.3 * (saved_pose.SAVE_PERIOD_S + config.chunk_s) + 1e-6
    drive(second, 1.0)
    second.close()  # a clean stop saves the pose it stopped at
    last = saved_pose.read(pose_file, second.world)
    assert (last.truth.x, last.truth.y) == pytest.approx(
        (second.bot.true_pose.x, second.bot.true_pose.y)
    )
    second.bus.stop()


@pytest.mark.parametrize(
    "text",
    [
        "{not json",
        json.dumps({"format": saved_pose.FORMAT, "world": "yard", "t_s": 5.0}),
        json.dumps(
            {
                "format": saved_pose.FORMAT,
                "world": "maze",
                "t_s": 5.0,
                "truth": {"x": 1e4, "y": 0.0, "theta": 0.0},
                "odometry": {"x": 0.0, "y": 0.0, "theta": 0.0},
            }
        ),
        json.dumps(
            {
                "format": saved_pose.FORMAT,
                "world": "maze",
                "t_s": 5.0,
                "truth": {"x": "nan", "y": 0.0, "theta": 0.0},
                "odometry": {"x": 0.0, "y": 0.0, "theta": 0.0},
            }
        ),
    ],
    ids=["torn", "other-world", "off-the-map", "nan"],
)
def test_a_bad_pose_file_starts_the_bot_at_the_world_start(
    lcm_url: str, tmp_path: Path, text: str
) -> None:
    pose_file = tmp_path / SIM_POSE_NAME
    pose_file.write_text(text, "utf-8")
    node = SimNode(SimNodeConfig(world="maze", lcm_url=lcm_url, pose_file=str(pose_file)))
    start = load_world("maze").start
    assert node.resumed is None
    assert (node.bot.true_pose.x, node.bot.true_pose.y) == (start.x, start.y)
    node.bus.stop()


def test_a_resumed_demo_starts_its_sim_at_the_saved_pose(lcm_url: str, tmp_path: Path) -> None:
    """`botlab demo --resume`: the bot node's argv keeps its pose in the resumed run's folder,
    and the sim it starts is where the killed one last saved itself."""
    data_dir = tmp_path / "data"
    parser = argparse.ArgumentParser()
    configure_demo(parser)
    demo = ["--data-dir", str(data_dir), "--lcm-url", lcm_url, "--no-nodes"]

    first_settings = demo_settings(parser.parse_args(demo))
    data = DataDir(first_settings.data_dir)
    run_dir = pick_run(first_settings, data)
    (bot,) = node_specs(first_settings, data, run_dir)
    argv = bot.argv(first_settings.lcm_url)
    assert argv[argv.index("--pose-file") + 1] == str(run_dir / SIM_POSE_NAME)
    sim_parser = argparse.ArgumentParser()
    sim_cli.configure(sim_parser)
    first = SimNode(sim_config(sim_parser.parse_args(argv[argv.index("sim") + 1 :])))
    drive(first, 6.0)
    (run_dir / CHECKPOINT_NAME).write_bytes(b"SLAM's checkpoint")  # what --resume looks for
    last = saved_pose.read(run_dir / SIM_POSE_NAME, first.world)
    first.bus.stop()  # kill -9

    resumed_settings = demo_settings(parser.parse_args([*demo, "--resume"]))
    assert pick_run(resumed_settings, data) == run_dir
    (bot,) = node_specs(resumed_settings, data, run_dir)
    argv = bot.argv(resumed_settings.lcm_url)
    second = SimNode(sim_config(sim_parser.parse_args(argv[argv.index("sim") + 1 :])))
    start = second.world.start
    assert second.resumed is not None
    assert (second.bot.true_pose.x, second.bot.true_pose.y) == pytest.approx(
        (last.truth.x, last.truth.y)
    )
    assert math.hypot(second.bot.true_pose.x - start.x, second.bot.true_pose.y - start.y) > 0.5
    second.bus.stop()
