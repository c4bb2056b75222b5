"""SLAM keeps its map: checkpoints round-trip exactly, a damaged one is refused, Set pose keeps
the map, and a SLAM node killed with SIGKILL during a drive comes back (restarted by the
supervisor) with its map and its pose."""

from __future__ import annotations

import asyncio
import math
import os
import signal
import threading
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from bot.cli import sim_command
from botlab import channels as ch
from botlab import codec
from botlab.bus import Bus
from botlab.codes import DiagnosticLevel
from botlab.maptiles import POSE_LIMIT_M
from botlab.messages import Diagnostic
from botlab.types import LidarScan, OccupancyGrid, Pose2D, Twist2D
from server.core.config import NodeSpec
from server.slam import persist
from server.slam.config import MAEBOT_NODE
from server.slam.node import CRASH_LOOP_STARTS, SlamNode, StartGuard, resume
from server.slam.service import SlamService
from server.supervision.supervisor import Supervisor, SupervisorPolicy


def ring_scan(t: float, x_m: float = 0.0, half_side_m: float = 1.5, n: int = 360) -> LidarScan:
    """A scan of a square room (centred on the origin) seen from (`x_m`, 0), heading 0."""
    th = np.linspace(-math.pi, math.pi, n, endpoint=False)
    c, s = np.cos(th), np.sin(th)
    with np.errstate(divide="ignore"):
        to_x_wall = np.where(c > 0, (half_side_m - x_m) / c, (-half_side_m - x_m) / c)
        to_y_wall = half_side_m / np.abs(s)
    ranges = np.minimum(np.where(c != 0, to_x_wall, np.inf), to_y_wall)
    return LidarScan(t, ranges, th, np.full(n, t), np.zeros(n))


METHODS = pytest.mark.parametrize("method", ["graph", "rmhc"])
"""Both back ends checkpoint: the pose graph (the default) and the seed's CoreSLAM."""


def map_cells(service: SlamService) -> np.ndarray:
    """The map SLAM would publish now (whatever the back end keeps inside)."""
    return service.slam.occupancy_grid().cells


def mapped_service(method: str = "graph") -> SlamService:
    service = SlamService(replace(MAEBOT_NODE, method=method))
    for k in range(6):
        t = 1.0 + 0.125 * k
        service.on_odometry(Pose2D(0.01 * k, 0.0, 0.0, t))
        service.on_scan(ring_scan(t, 0.01 * k), 0.0)
        service.step(10.0 + k)
    return service


@METHODS
def test_a_checkpoint_round_trips_the_map_pose_and_anchor_exactly(
    tmp_path: Path, method: str
) -> None:
    service = mapped_service(method)
    snap = persist.snapshot(service.slam, mode="full_slam", map_path="", now_s=5.0)
    path = tmp_path / "run" / "slam.ckpt.npz"
    persist.write(snap, path)
    assert [p.name for p in path.parent.iterdir()] == ["slam.ckpt.npz"]  # no temporary left
    back = persist.read(path)
    fresh = SlamService(replace(MAEBOT_NODE, method=method))
    persist.restore(fresh.slam, back)
    assert np.array_equal(map_cells(fresh), map_cells(service))
    assert fresh.slam.pose == service.slam.pose and back.odom == snap.odom
    assert back.known_cells() == snap.known_cells() > 1000
    # the resumed SLAM predicts from the anchor: odometry moved 0.2 m on
    t = 3.0
    fresh.on_odometry(Pose2D(0.25, 0.0, 0.0, t))
    fresh.on_scan(ring_scan(t, 0.25), 0.0)
    out = fresh.step(20.0)
    assert out.pose is not None and out.pose.x == pytest.approx(0.25, abs=0.03)


@METHODS
def test_a_resumed_slam_waits_for_odometry_before_matching_its_first_scan(method: str) -> None:
    service = mapped_service(method)
    snap = persist.snapshot(service.slam, mode="full_slam", map_path="", now_s=5.0)
    fresh = SlamService(replace(MAEBOT_NODE, method=method))
    persist.restore(fresh.slam, snap)
    # the restarted node hears a scan first: the robot went on 0.3 m while SLAM was down
    fresh.on_scan(ring_scan(3.0, 0.3), now_s=20.0)
    assert fresh.step(20.01).pose is None  # waits for the odometry of its time
    fresh.on_scan(ring_scan(3.125, 0.3), now_s=20.1)  # replaces it; the wait goes on
    assert fresh.step(20.11).pose is None
    fresh.on_odometry(Pose2D(0.3, 0.0, 0.0, 3.13))
    out = fresh.step(20.12)
    assert out.pose is not None and out.pose.x == pytest.approx(0.3, abs=0.03)
    assert fresh.counters.without_odometry == 0


def test_a_scan_waiting_for_odometry_that_never_comes_is_not_starved() -> None:
    service = mapped_service()
    service.on_odometry(Pose2D(0.05, 0.0, 0.0, 2.0))
    for k in range(4):  # scans every 0.125 s; odometry stopped: each replaces the last
        service.on_scan(ring_scan(2.5 + 0.125 * k, 0.05), now_s=30.0 + 0.125 * k)
        service.step(30.0 + 0.125 * k + 0.01)
    # once the first had waited odometry_wait_s the newest was dealt with: dropped and counted
    assert service.counters.without_odometry == 1 and service.counters.stale_dropped == 2


def test_a_damaged_checkpoint_is_refused(tmp_path: Path) -> None:
    path = tmp_path / "slam.ckpt.npz"
    persist.write(
        persist.snapshot(mapped_service().slam, mode="full_slam", map_path="", now_s=1.0), path
    )
    path.write_bytes(path.read_bytes()[:100])
    with pytest.raises(ValueError, match="not a SLAM checkpoint"):
        persist.read(path)


@METHODS
def test_set_pose_relocates_on_the_kept_map(method: str) -> None:
    service = mapped_service(method)
    before = map_cells(service).copy()
    assert service.on_initial_pose(Pose2D(0.3, -0.2, 0.5))
    assert np.array_equal(map_cells(service), before)
    assert (service.slam.pose.x, service.slam.pose.y) == (0.3, -0.2)
    assert not service.on_initial_pose(Pose2D(math.nan, 0.0, 0.0))
    assert service.counters.relocation_errors == 1


class Watch:
    """SLAM_MAP known cells, SLAM_POSE and TRUE_POSE / odometry, with arrival times."""

    def __init__(self, lcm_url: str) -> None:
        self.bus = Bus(lcm_url)
        self.maps: list[tuple[float, int]] = []
        self.slam: list[tuple[float, Pose2D]] = []
        self.truth: list[Pose2D] = []
        self.odom0: Pose2D | None = None
        self.bus.subscribe(ch.SLAM_MAP, codec.GRID, self._map)
        self.bus.subscribe(
            ch.SLAM_POSE, codec.POSE, lambda p: self.slam.append((time.monotonic(), p))
        )
        self.bus.subscribe(ch.TRUE_POSE, codec.POSE, self.truth.append)
        self.bus.subscribe(ch.MBOT_ODOMETRY, codec.POSE, self._odom)
        self.bus.start()

    def _map(self, grid: OccupancyGrid) -> None:
        self.maps.append((time.monotonic(), int(np.count_nonzero(grid.cells))))

    def _odom(self, pose: Pose2D) -> None:
        if self.odom0 is None and self.truth:
            self.odom0, self.truth0 = pose, self.truth[-1]

    def error_m(self, pose: Pose2D) -> float:
        """Distance of a SLAM pose from the truth at its time (truth in the odometry frame)."""
        assert self.odom0 is not None
        align = self.truth0.compose(self.odom0.inverse())
        truth = min(self.truth, key=lambda p: abs(p.t - pose.t))
        local = align.inverse().compose(truth)
        return math.hypot(local.x - pose.x, local.y - pose.y)


@pytest.mark.slow
def test_kill_9_of_slam_during_a_drive_keeps_the_map_and_the_pose(
    lcm_url: str, tmp_path: Path
) -> None:
    checkpoint = tmp_path / "slam.ckpt.npz"
    slam = NodeSpec(
        name="slam", args=["--checkpoint", str(checkpoint), "--checkpoint-period-s", "1"]
    )
    bot = NodeSpec(
        name="bot", command=sim_command(world="maze", speed=1.0, seed=3, lcm_url=lcm_url)
    )
    policy = SupervisorPolicy(backoff_initial_s=0.5, startup_grace_s=0.3)
    watch = Watch(lcm_url)
    driver = Bus(lcm_url)
    driving = threading.Event()

    def drive() -> None:  # a slow circle inside the start cell, 10 Hz like a teleop
        while not driving.is_set():
            driver.send(ch.MBOT_VEL_CMD, codec.TWIST, Twist2D(0.04, 0.5, time.time()))
            time.sleep(0.1)

    async def scenario() -> dict[str, float]:
        sup = Supervisor([bot, slam], lcm_url, policy)
        started = time.monotonic()
        await sup.start_all()
        threading.Thread(target=drive, daemon=True).start()
        try:
            await _until(lambda: watch.maps and watch.slam, 90.0)
            first_map = watch.maps[0][0] - started
            first_pose = watch.slam[0][0] - started
            await _until(lambda: len(watch.maps) >= 8 and checkpoint.exists(), 90.0)
            await asyncio.sleep(1.5)  # a checkpoint of the grown map
            known = watch.maps[-1][1]
            pid = sup.get("slam").pid
            assert pid is not None
            killed = time.monotonic()
            os.killpg(pid, signal.SIGKILL)
            await _until(lambda: sup.get("slam").restarts >= 1, 60.0)  # the old one is reaped
            restarted = time.monotonic()
            await _until(lambda: any(t > restarted for t, _ in watch.maps), 60.0)
            back, first_known = next((t, k) for t, k in watch.maps if t > restarted)
            await _until(
                lambda: any(t > back and watch.error_m(p) <= 0.05 for t, p in watch.slam), 30.0
            )
            located = next(t for t, p in watch.slam if t > back and watch.error_m(p) <= 0.05)
            after = [watch.error_m(p) for t, p in watch.slam if t > restarted]
            return {
                "map_s": back - killed,
                "pose_s": located - killed,
                "first_error_m": after[0],
                "first_known_share": first_known / known,
                "restarts": float(sup.get("slam").restarts),
                "first_map_s": first_map,
                "first_pose_s": first_pose,
            }
        finally:
            driving.set()
            await sup.stop_all()

    try:
        result = asyncio.run(scenario())
    finally:
        watch.bus.stop()
    print("kill -9 of SLAM:", result)
    assert result["restarts"] == 1
    # the restarted node's first map is the kept one, not a map grown again from its scans ...
    assert result["first_known_share"] >= 0.99
    assert result["first_error_m"] <= 0.05  # ... and its first pose is already right
    # How long the resume takes is load-dependent and measured in bench/resume.py, not here.


async def _until(predicate: object, timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():  # type: ignore[operator]
        if time.monotonic() > deadline:
            raise AssertionError(f"not within {timeout_s} s")
        await asyncio.sleep(0.05)


# -- issue 19.1: no input kills SLAM for good -----------------------------------------------------


@METHODS
def test_slam_drops_a_pose_beyond_the_limit(method: str) -> None:
    service = mapped_service(method)
    before = service.slam.pose
    for x in (1e4, 3e38, -(POSE_LIMIT_M + 1)):
        assert not service.on_initial_pose(Pose2D(x, 0.0, 0.0))
    assert service.slam.pose == before and service.counters.relocation_errors == 3
    assert service.on_initial_pose(Pose2D(POSE_LIMIT_M, 0.0, 0.0))


def far_checkpoint(tmp_path: Path, method: str = "graph") -> Path:
    """The checkpoint a SLAM left after `POST /api/pose {"x": 10000}` was let through."""
    service = mapped_service(method)
    persist.relocate(service.slam, Pose2D(1e4, 0.0, 0.0))
    path = tmp_path / "slam.ckpt.npz"
    persist.write(persist.snapshot(service.slam, mode="full_slam", map_path="", now_s=1.0), path)
    return path


@METHODS
def test_a_checkpoint_with_a_far_pose_is_set_aside_not_resumed(tmp_path: Path, method: str) -> None:
    path = far_checkpoint(tmp_path, method)
    with pytest.raises(ValueError, match="beyond"):
        persist.check(persist.read(path))
    fresh = SlamService(replace(MAEBOT_NODE, method=method))
    why = resume(fresh, path, StartGuard(path))
    assert why is not None and "unusable" in why and "beyond" in why
    assert not path.exists() and path.with_name(path.name + ".damaged").exists()
    assert np.count_nonzero(map_cells(fresh)) == 0  # a new map


def test_a_good_checkpoint_passes_the_check(tmp_path: Path) -> None:
    snap = persist.snapshot(mapped_service().slam, mode="full_slam", map_path="", now_s=1.0)
    persist.check(snap)
    arrays = dict(snap.arrays, ray_ex=snap.arrays["ray_ex"][:-1])
    with pytest.raises(ValueError, match="rays"):
        persist.check(replace(snap, arrays=arrays))


def test_a_crash_loop_at_start_up_ends_in_a_new_map_and_an_error(tmp_path: Path) -> None:
    """Three starts in a row that resumed the checkpoint and died before running STABLE_S: the
    fourth sets it aside, starts a new map and says so (the node sends it as an ERROR)."""
    path = tmp_path / "slam.ckpt.npz"
    persist.write(
        persist.snapshot(mapped_service().slam, mode="full_slam", map_path="", now_s=1.0), path
    )
    for _ in range(CRASH_LOOP_STARTS):  # each start resumes the map, then the process dies
        service = SlamService(MAEBOT_NODE)
        assert resume(service, path, StartGuard(path)) is None
        assert np.count_nonzero(map_cells(service)) > 1000
    service = SlamService(MAEBOT_NODE)
    why = resume(service, path, StartGuard(path))
    assert why is not None and f"crashed {CRASH_LOOP_STARTS} times" in why
    assert path.with_name(path.name + ".crashloop").exists() and not path.exists()
    assert np.count_nonzero(map_cells(service)) == 0
    assert StartGuard(path).failed() == 0


def test_a_start_that_ran_stable_does_not_count(tmp_path: Path) -> None:
    path = tmp_path / "slam.ckpt.npz"
    persist.write(
        persist.snapshot(mapped_service().slam, mode="full_slam", map_path="", now_s=1.0), path
    )
    for _ in range(CRASH_LOOP_STARTS + 2):
        guard = StartGuard(path)
        assert resume(SlamService(MAEBOT_NODE), path, guard) is None
        guard.stable()  # ran STABLE_S
    assert path.exists()


def test_the_node_alerts_the_checkpoint_it_set_aside(tmp_path: Path, lcm_url: str) -> None:
    path = far_checkpoint(tmp_path)
    bus = Bus(lcm_url)
    reports: list[Diagnostic] = []
    listener = Bus(lcm_url)
    listener.subscribe(ch.DIAGNOSTICS, codec.DIAGNOSTIC, reports.append)
    listener.start()
    node = SlamNode(bus, SlamService(MAEBOT_NODE), checkpoint=path)
    try:
        deadline = time.monotonic() + 5.0
        while not reports and time.monotonic() < deadline:
            node.spin_once()
    finally:
        node.close()
        bus.stop()
        listener.stop()
    (report,) = [r for r in reports if r.name == "checkpoint"][:1]
    assert report.level == DiagnosticLevel.ERROR and "unusable" in report.message
