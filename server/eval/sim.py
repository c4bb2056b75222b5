"""A scripted fake-bot drive with SLAM on its scans, in process (no LCM), for `botlab eval sim`.

The bot follows a route planned on the true map (steering by the true pose); SLAM runs on each
scan with the on-board odometry interpolated to the scan time. The SLAM pose starts at the true
start pose and the odometry is expressed from there too, so both are judged in the world frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from bot.sim import FakeBot
from bot.world import World
from botlab.pose_timeline import PoseTimeline
from botlab.types import OccupancyGrid, Pose2D
from server.eval.route import FollowerConfig, RouteFollower, plan_route
from server.slam.backend import make_slam
from server.slam.config import MAEBOT_NODE, SlamConfig
from server.slam.graphslam import GraphSlam
from server.slam.scan import sweep_twist

CONTROL_DT_S = 0.02


@dataclass
class SimRun:
    """What a scripted drive produced (world frame).

    Attributes:
        slam: SLAM pose per processed scan, from the final estimate (the optimised graph).
        online: SLAM pose per processed scan as it was returned at its time.
        odometry: Odometry pose per scan (composed onto the true start pose).
        truth: True pose per control tick.
        grid: The final SLAM map.
        stats: SLAM counters.
        collisions: Wall contacts of the bot.
        route: The waypoints driven, m.
    """

    slam: list[Pose2D] = field(default_factory=list)
    online: list[Pose2D] = field(default_factory=list)
    odometry: list[Pose2D] = field(default_factory=list)
    truth: list[Pose2D] = field(default_factory=list)
    grid: OccupancyGrid | None = None
    stats: object = None
    collisions: int = 0
    route: list[tuple[float, float]] = field(default_factory=list)


def run_sim(
    world: World,
    *,
    duration_s: float = 180.0,
    seed: int = 0,
    config: SlamConfig = MAEBOT_NODE,
    follower: FollowerConfig | None = None,
    progress: Callable[[float], None] | None = None,
    sweep: bool = True,
    settle_s: float = 0.5,
    route: list[tuple[float, float]] | None = None,
    on_scan: Callable[[float, object], None] | None = None,
) -> SimRun:
    """Drive the fake bot for `duration_s` of sim time with SLAM running on its scans.

    Args:
        world: The world (also the map the route is planned on).
        duration_s: Sim time to drive, s.
        seed: Seeds the bot, the route and the search.
        config: SLAM parameters (the search seed is replaced by `seed`).
        follower: Follower parameters.
        progress: Called with the sim time done, s, every simulated second.
        sweep: De-skew with the odometry twist over each sweep (else the twist between scans).
        settle_s: The bot stands still this long first, so SLAM's first scans are taken at the
            known start pose (SLAM starts from the start pose, as a real run would), s.
        route: Waypoints to follow (m, world frame); None plans one through random goals.
        on_scan: Called after each scan with the sim time done (s) and the SLAM object (for
            a benchmark that samples memory or timing as the drive goes).
    """
    bot = FakeBot(world, seed=seed)
    start = world.start
    follower = follower or FollowerConfig()
    if route is None:
        length = duration_s * follower.speed_m_s * 1.2
        route = plan_route(world, start, length_m=length, seed=seed)
    driver = RouteFollower(route, follower)
    slam = make_slam(config.with_overrides({"seed": str(seed)}))
    odometry = PoseTimeline(max_gap_s=0.5, max_extrapolation_s=0.05, max_length=500)
    result = SimRun(route=route)
    t_end = bot.t + duration_s
    next_report = bot.t + 1.0
    while bot.t < t_end - 1e-9:
        moving = bot.t - (t_end - duration_s) >= settle_s
        bot.command_velocity(*(driver.command(bot.true_pose) if moving else (0.0, 0.0)))
        out = bot.advance(CONTROL_DT_S)
        for pose in out.odometry:
            odometry.append(pose)
        result.truth += out.truth
        for scan in out.scans:
            odom = odometry.at(scan.t)
            if odom is None:
                continue
            twist = sweep_twist(odometry, scan, config.scan_period_s) if sweep else None
            world_odom = start.compose(odom)
            result.online.append(slam.update(scan, world_odom, twist))
            result.odometry.append(world_odom)
            if on_scan is not None:
                on_scan(bot.t - (t_end - duration_s), slam)
        if progress is not None and bot.t >= next_report:
            progress(bot.t - (t_end - duration_s))
            next_report += 1.0
    result.slam = slam.trajectory() if isinstance(slam, GraphSlam) else list(result.online)
    result.grid = slam.occupancy_grid(bot.t)
    result.stats = slam.stats
    result.collisions = bot.collisions
    return result
