"""A recorded fake-bot session: replays to the same SLAM result as live, and seeks right."""

from __future__ import annotations

import math
import threading
import time
from pathlib import Path

import lcm
import numpy as np
import pytest

from bot.node import SimNodeConfig, start_sim_thread
from bot.world import load_world
from botlab import channels as ch
from botlab.bus import Bus
from botlab.codec import pose_from_lcm, twist_to_lcm
from botlab.recording.pacing import ReplayConfig
from botlab.recording.player import Player
from botlab.recording.recorder import Recorder
from botlab.recording.timeline import Timeline
from botlab.types import Pose2D, Twist2D
from lcmtypes import pose2D_t
from server.eval.route import RouteFollower, plan_route
from server.slam.config import MAEBOT_NODE
from server.slam.logs import read_lcm_log
from server.slam.slam import CoreSlam

SPEED = 4.0
DRIVE_WALL_S = 2.5
SCAN_PERIOD_S = 1 / 8


class Tap:
    """A live subscriber that keeps what it receives, written by LCM's own EventLog."""

    def __init__(self, url: str, path: Path) -> None:
        self.log = lcm.EventLog(str(path), "w")
        self.bus = Bus(url)
        self.lock = threading.Lock()
        self.bus.subscribe_raw(".*", self.on_message, queue_capacity=20_000)
        self.bus.start()

    def on_message(self, channel: str, data: bytes) -> None:
        with self.lock:
            self.log.write_event(round(time.time() * 1e6), channel, data)

    def close(self) -> None:
        self.bus.stop()
        with self.lock:
            self.log.close()


def slam_on(path: Path) -> tuple[list[Pose2D], bytes]:
    log = read_lcm_log(path)
    slam = CoreSlam(MAEBOT_NODE)
    poses = [slam.update(r.scan, r.odom) for r in log]
    return poses, slam.occupancy_grid().cells.tobytes()


def drive(url: str, seconds: float) -> None:
    """Drive the fake bot along a route through the maze for `seconds` of wall time."""
    world = load_world("maze")
    follower = RouteFollower(plan_route(world, world.start, length_m=20.0, seed=1))
    driver = Bus(url)
    truth: list[Pose2D] = []
    driver.subscribe(ch.TRUE_POSE, pose2D_t, lambda m: truth.append(pose_from_lcm(m)))
    driver.start()
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if truth:
            vx, wz = follower.command(truth[-1])
            driver.publish(ch.MBOT_VEL_CMD, twist_to_lcm(Twist2D(vx, wz, truth[-1].t)))
        time.sleep(0.01)
    driver.stop()


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory, module_lcm_url: str) -> tuple[Path, Path]:
    """(recorded log, live tap log) of one drive at speed 4."""
    folder = tmp_path_factory.mktemp("session")
    url = module_lcm_url
    recorder = Recorder(folder / "recorded.lcm", lcm_url=url)
    recorder.start()
    tap = Tap(url, folder / "live.lcm")
    _node, thread, stop = start_sim_thread(SimNodeConfig(lcm_url=url, speed=SPEED, seed=1))
    try:
        drive(url, DRIVE_WALL_S)
    finally:
        stop.set()
        thread.join(timeout=10)
    time.sleep(0.3)
    tap.close()
    info = recorder.stop()
    assert info.dropped == 0 and info.messages_per_channel()[ch.LIDAR] >= 40
    return folder / "recorded.lcm", folder / "live.lcm"


@pytest.mark.slow
def test_the_recording_gives_the_same_slam_as_the_live_messages(session: tuple[Path, Path]) -> None:
    recorded, live = session
    live_poses, live_map = slam_on(live)
    recorded_poses, recorded_map = slam_on(recorded)
    assert len(recorded_poses) == len(live_poses) >= 40
    assert recorded_poses == live_poses  # identical poses, bit for bit
    assert recorded_map == live_map
    moved = math.hypot(live_poses[-1].x - live_poses[0].x, live_poses[-1].y - live_poses[0].y)
    assert moved > 0.5


@pytest.mark.slow
def test_replayed_over_the_bus_slam_is_within_a_centimetre(
    session: tuple[Path, Path], tmp_path: Path, lcm_url: str
) -> None:
    recorded, live = session
    tap = Tap(lcm_url, tmp_path / "replayed.lcm")
    sender = Bus(lcm_url)
    player = Player(recorded, sender.publish_bytes, ReplayConfig(speed=SPEED))
    stats = player.run()
    player.close()
    time.sleep(0.3)
    tap.close()
    assert stats.dropped_commands[ch.MBOT_VEL_CMD] > 50
    with Timeline(tmp_path / "replayed.lcm") as replayed:
        assert ch.MBOT_VEL_CMD not in replayed.channels
    live_poses, _ = slam_on(live)
    replayed_poses, _ = slam_on(tmp_path / "replayed.lcm")
    live_t = [p.t for p in live_poses]
    replayed_t = [p.t for p in replayed_poses]
    assert len(set(replayed_t)) == len(replayed_t), "a scan replayed twice"
    missing = sorted(set(live_t) - set(replayed_t))
    foreign = sorted(set(replayed_t) - set(live_t))
    assert len(missing) <= 1 and not foreign, (missing, foreign, len(live_t), len(replayed_t))
    by_time = {p.t: p for p in replayed_poses}
    paired = [(p, by_time[p.t]) for p in live_poses if p.t in by_time]
    errors = [math.hypot(a.x - b.x, a.y - b.y) for a, b in paired]
    assert max(errors) < 0.01


@pytest.mark.slow
def test_a_seek_shows_the_recorded_state_at_that_time(session: tuple[Path, Path]) -> None:
    recorded, _live = session
    with Timeline(recorded) as timeline:
        scans = [h for h in timeline.headers if h.channel == ch.LIDAR]
        first_s = (scans[0].timestamp_us - timeline.start_us) / 1e6  # the sim starts late
        rng = np.random.default_rng(3)
        for t_s in sorted(rng.uniform(first_s, timeline.duration_s, 12), reverse=True):
            state = timeline.state_at(float(t_s))
            stamp = timeline.timestamp_us(float(t_s))
            shown = state.messages[ch.LIDAR]
            later = [h for h in scans if h.timestamp_us > stamp]
            assert shown.timestamp_us <= stamp and (not later or later[0].timestamp_us > stamp)
            assert state.scan is not None
            truth = state.trajectories[ch.TRUE_POSE]
            # sim time of the scan shown and of the last true pose: within one scan
            assert abs(truth[-1, 0] - state.scan.t) <= SCAN_PERIOD_S + 0.02
