"""One interface over the two SLAM methods, and offline runs of a whole log.

`make_slam` picks `GraphSlam` (config.method "graph", the default) or the seed's `CoreSlam`
("rmhc"). `run_log` runs one over a log with no parameters needed: the map frame starts at
the robot's pose at the first scan (whatever the log's odometry frame: hundreds of metres off
and turned), the graph map grows as needed and the rmhc map is sized from the odometry's extent.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from botlab.types import LidarScan, OccupancyGrid, Pose2D
from server.slam.config import SlamConfig, SlamMode
from server.slam.graphslam import GraphSlam
from server.slam.logs import SlamLog
from server.slam.scan import BodyTwist
from server.slam.slam import CoreSlam

RMHC_MAP_MARGIN_M = 8.0
"""An enlarged rmhc map reaches this far beyond the odometry's extent (a lidar sees that far
or more beyond the path; farther hits fall off the fixed map), m."""
RMHC_FIT_MARGIN_M = 1.0
"""The configured rmhc map is kept when the odometry stays this far inside it, m."""
MIN_MATCHED_SHARE = 0.5
"""A full-SLAM run that matched fewer of its scans than this share failed (`run_failure`)."""


class SlamBackend(Protocol):
    """What the node, the service and the offline runs use of either method."""

    mode: SlamMode
    pose: Pose2D

    @property
    def cell_size_m(self) -> float: ...

    @property
    def stats(self) -> object: ...

    def update(
        self, scan: LidarScan, odom_pose: Pose2D | None = None, twist: BodyTwist | None = None
    ) -> Pose2D: ...

    def occupancy_grid(self, t_s: float | None = None, factor: int = 1) -> OccupancyGrid: ...

    def reset(
        self,
        *,
        mode: SlamMode | None = None,
        grid: OccupancyGrid | None = None,
        pose: Pose2D | None = None,
        retain_pose: bool = True,
    ) -> None: ...

    def load_grid(self, grid: OccupancyGrid) -> None: ...


def make_slam(
    config: SlamConfig,
    *,
    mode: SlamMode = "full_slam",
    initial_pose: Pose2D | None = None,
    odom_origin: Pose2D | None = None,
    keep_trajectory: bool = True,
) -> GraphSlam | CoreSlam:
    """The SLAM of `config.method` ("graph" or "rmhc")."""
    if config.method == "rmhc":
        return CoreSlam(config, mode=mode, initial_pose=initial_pose, odom_origin=odom_origin)
    return GraphSlam(
        config,
        mode=mode,
        initial_pose=initial_pose,
        odom_origin=odom_origin,
        keep_trajectory=keep_trajectory,
    )


@dataclass(frozen=True)
class OfflineRun:
    """What `run_log` produced (map frame: the robot's pose at the first scan).

    Attributes:
        trajectory: Every scan's pose from the final estimate (the optimised graph).
        online: Every scan's pose as it was returned at its time.
        odometry: Odometry at each scan, expressed from the first pose.
        grid: The final map.
        stats: The method's counters.
        map_in_log: The map frame's pose in the log's odometry frame: a map-frame pose p is
            `map_in_log.compose(p)` in the log's frame.
        config: The configuration used (with the rmhc map sized to the log).
        closures: The loop closures the final graph holds (graph method; empty for rmhc):
            (time of the old keyframe s, time of the new one s, the new one's pose in the old
            one's frame).
    """

    trajectory: list[Pose2D]
    online: list[Pose2D]
    odometry: list[Pose2D]
    grid: OccupancyGrid
    stats: object
    map_in_log: Pose2D
    config: SlamConfig
    closures: list[tuple[float, float, Pose2D]] = dataclasses.field(default_factory=list)


def sized_for(config: SlamConfig, odometry: list[Pose2D]) -> SlamConfig:
    """The rmhc config with its fixed map enlarged (same cells) to hold the odometry's extent.

    A log that fits the configured square around the start is left as it is.
    """
    if config.method != "rmhc" or not odometry:
        return config
    xs, ys = [p.x for p in odometry], [p.y for p in odometry]
    half = config.map_size_meters / 2
    m = RMHC_FIT_MARGIN_M
    fits = (
        min(xs) - m >= config.map_center_x_m - half
        and max(xs) + m <= config.map_center_x_m + half
        and min(ys) - m >= config.map_center_y_m - half
        and max(ys) + m <= config.map_center_y_m + half
    )
    if fits:
        return config
    m = RMHC_MAP_MARGIN_M
    side = max(max(xs) - min(xs), max(ys) - min(ys), config.map_size_meters) + 2 * m
    pixels = math.ceil(side / config.cell_size_m)
    return dataclasses.replace(
        config,
        map_size_pixels=pixels,
        map_size_meters=pixels * config.cell_size_m,
        map_center_x_m=(min(xs) + max(xs)) / 2,
        map_center_y_m=(min(ys) + max(ys)) / 2,
    )


def run_log(
    log: SlamLog,
    config: SlamConfig,
    *,
    mode: SlamMode = "full_slam",
    progress: Callable[[int], None] | None = None,
    on_scan: Callable[[LidarScan, Pose2D, SlamBackend], None] | None = None,
) -> OfflineRun:
    """Run SLAM over a whole log, the map frame at the robot's pose at the first scan.

    Args:
        log: The log (records in time order).
        config: SLAM parameters (the log's suggestion, with any overrides).
        mode: full_slam, mapping_only or action_only.
        progress: Called with the number of scans done after each scan.
        on_scan: Called after each processed scan with the scan, its pose as estimated then
            and the SLAM (e.g. to take its map at that time: `botlab slam run --lcm-out`).
    """
    first = next((r.odom for r in log.records if r.odom is not None), None)
    map_in_log = Pose2D() if first is None else Pose2D(first.x, first.y, first.theta)
    to_map = map_in_log.inverse()
    odometry = [
        None if r.odom is None else _stamped(to_map.compose(r.odom), r.odom.t) for r in log.records
    ]
    present = [p for p in odometry if p is not None]
    config = sized_for(config, present)
    slam = make_slam(config, mode=mode, initial_pose=Pose2D())
    online: list[Pose2D] = []
    for k, (record, odom) in enumerate(zip(log.records, odometry, strict=True), start=1):
        before = slam.stats.processed  # type: ignore[attr-defined]
        pose = slam.update(record.scan, odom)
        if slam.stats.processed > before:  # type: ignore[attr-defined]
            online.append(pose)
            if on_scan is not None:
                on_scan(record.scan, pose, slam)
        if progress is not None:
            progress(k)
    trajectory = slam.trajectory() if isinstance(slam, GraphSlam) else list(online)
    closures = []
    if isinstance(slam, GraphSlam):
        times = [kf.local.t for kf in slam.keyframes]
        closures = [(times[c.old_node], times[c.new_node], c.relative) for c in slam.closures()]
    return OfflineRun(
        trajectory=trajectory,
        online=online,
        odometry=present,
        grid=slam.occupancy_grid(),
        stats=slam.stats,
        map_in_log=map_in_log,
        config=config,
        closures=closures,
    )


def _stamped(pose: Pose2D, t_s: float) -> Pose2D:
    return Pose2D(pose.x, pose.y, pose.theta, t_s)


def matched_share(stats: object) -> float:
    """Share of the scans given to a SLAM that its scan matching placed: processed (or
    skipped as standing still), with enough hits, and not a poor match. 0 with no scans."""
    scans = int(getattr(stats, "scans", 0))
    if scans <= 0:
        return 0.0
    matched = (
        int(getattr(stats, "processed", 0))
        + int(getattr(stats, "still", 0))
        - int(getattr(stats, "sparse", 0))
        - int(getattr(stats, "poor_matches", 0))
    )
    return max(0, matched) / scans


def run_failure(run: OfflineRun, mode: SlamMode = "full_slam") -> str | None:
    """Why a full-SLAM run is no SLAM result (None if it is one): it matched fewer than
    `MIN_MATCHED_SHARE` of its scans, so its trajectory is mostly odometry."""
    if mode != "full_slam":
        return None
    stats = run.stats
    share = matched_share(stats)
    if share >= MIN_MATCHED_SHARE:
        return None
    scans = int(getattr(stats, "scans", 0))
    parts = [
        f"{name} {int(getattr(stats, name, 0))}"
        for name in ("stale", "sparse", "poor_matches")
        if int(getattr(stats, name, 0))
    ]
    why = f" ({', '.join(parts)})" if parts else ""
    return (
        f"scan matching placed {share:.0%} of {scans} scans{why}, below "
        f"{MIN_MATCHED_SHARE:.0%}: the result would be the odometry, not a SLAM map"
    )
