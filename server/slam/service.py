"""The real-time side of the SLAM node, pure: newest scan only, odometry at scan time, map rate.

The LCM node feeds messages in (`on_scan`, `on_odometry`, `on_reset`) and calls `step(now_s)`
in its loop; `step` processes at most the newest waiting scan and returns what to publish.
Older waiting scans are dropped and counted, so the node never builds a backlog. Wall time
(`now_s`) is passed in; it only paces the map publication and the wait for odometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from botlab.codes import SlamMode as SlamModeCode
from botlab.types import LidarScan, OccupancyGrid, Pose2D
from server.slam.backend import make_slam
from server.slam.config import MAEBOT_NODE, SlamConfig, SlamMode
from server.slam.graphslam import GraphSlam
from server.slam.persist import relocate
from server.slam.scan import sweep_twist
from server.slam.timeline import PoseTimeline

MODE_BY_CODE: dict[int, SlamMode] = {
    SlamModeCode.MAPPING_ONLY: "mapping_only",
    SlamModeCode.ACTION_ONLY: "action_only",
    SlamModeCode.LOCALIZATION_ONLY: "localization_only",
    SlamModeCode.FULL_SLAM: "full_slam",
}
"""SLAM's modes by their wire code (`mbot_slam_reset_t.slam_mode`, `slam_status_t.slam_mode`)."""
CODE_BY_MODE: dict[SlamMode, SlamModeCode] = {
    mode: SlamModeCode(code) for code, mode in MODE_BY_CODE.items()
}


@dataclass(frozen=True)
class ServiceConfig:
    """Pacing of the node.

    Attributes:
        map_period_s: Wall time between two map publications, s (≥ 1 Hz by default); a map
            larger than `map_period_cells` cells is published proportionally less often.
        map_period_cells: Cells of a map published every `map_period_s` (800 x 800).
        map_keepalive_s: A map that has not changed since it was last published is published
            again only after this long, s: a robot standing still does not make SLAM, the
            planner, the explorer and the server encode and decode the same map every second,
            and a node that starts late still gets one within this time.
        status_period_s: Wall time between two status publications, s.
        odometry_wait_s: How long a scan may wait for odometry that reaches its time, s; a scan
            still without odometry then is dropped and counted (unless no odometry ever came).
        empty_scan_beams: Scans with fewer beams than this are dropped as empty.
        map_publish_cell_m: Cell size of the published map, m: SLAM's cells are merged to get
            as close to it as a whole factor allows (the MBot publishes 2.5 cm cells).
    """

    map_period_s: float = 1.0
    map_period_cells: int = 640_000
    map_keepalive_s: float = 5.0
    status_period_s: float = 1.0
    odometry_wait_s: float = 0.25
    empty_scan_beams: int = 1
    map_publish_cell_m: float = 0.025


@dataclass
class ServiceCounters:
    """What the node dropped, beyond `SlamStats`.

    Attributes:
        scans_in: Scans received.
        stale_dropped: Waiting scans replaced by a newer one before they were processed.
        empty_dropped: Scans with no beams.
        odometry_in: Odometry poses received.
        odometry_rejected: Odometry poses out of order, repeated or not finite.
        without_odometry: Scans dropped because odometry did not cover their time.
        resets: Resets applied.
        reset_errors: Resets refused (unknown mode, unreadable map).
        relocations: Poses set on the kept map (SLAM_INITIAL_POSE).
        relocation_errors: Poses refused (not finite).
    """

    scans_in: int = 0
    stale_dropped: int = 0
    empty_dropped: int = 0
    odometry_in: int = 0
    odometry_rejected: int = 0
    without_odometry: int = 0
    resets: int = 0
    reset_errors: int = 0
    relocations: int = 0
    relocation_errors: int = 0


@dataclass
class StepOutput:
    """What to publish after one `step`."""

    pose: Pose2D | None = None
    grid: OccupancyGrid | None = None
    status: tuple[SlamMode, str] | None = None


@dataclass
class SlamService:
    """SLAM with the node's real-time policy.

    Args:
        config: SLAM parameters.
        service: Pacing.
        mode: Start mode.
        initial_pose: SLAM's pose at its first scan (None: from the first odometry pose).
        odom_origin: Map-frame pose of the odometry origin (None: identity).
    """

    config: SlamConfig = MAEBOT_NODE
    service: ServiceConfig = field(default_factory=ServiceConfig)
    mode: SlamMode = "full_slam"
    initial_pose: Pose2D | None = None
    odom_origin: Pose2D | None = None

    def __post_init__(self) -> None:
        self.slam = make_slam(
            self.config,
            mode=self.mode,
            initial_pose=self.initial_pose,
            odom_origin=self.odom_origin,
            keep_trajectory=False,
        )
        self._map_period_s = self.service.map_period_s
        self.odometry = PoseTimeline(max_gap_s=0.5, max_extrapolation_s=0.05, max_length=1000)
        self.counters = ServiceCounters()
        self.map_path = ""
        self._pending: LidarScan | None = None
        self._pending_since = 0.0
        self._last_map_s = -1e18
        self._last_sent_map_s = -1e18
        self._last_map_key: tuple[object, int] | None = None
        self._last_grid: OccupancyGrid | None = None
        self._last_status_s = -1e18
        self._force_map = True

    def on_scan(self, scan: LidarScan, now_s: float) -> None:
        """A scan arrived; it replaces (and counts) any scan still waiting."""
        self.counters.scans_in += 1
        if len(scan) < self.service.empty_scan_beams:
            self.counters.empty_dropped += 1
            return
        if self._pending is not None:
            self.counters.stale_dropped += 1
        self._pending = scan
        self._pending_since = now_s

    def on_odometry(self, pose: Pose2D) -> None:
        """An odometry pose arrived (out-of-order or non-finite ones are counted and dropped)."""
        self.counters.odometry_in += 1
        last = self.odometry.last
        if last is not None and pose.t < last.t - 10.0:
            self.odometry.clear()  # the bot's clock restarted
        if not self.odometry.append(pose):
            self.counters.odometry_rejected += 1

    def on_reset(
        self, mode_code: int, grid: OccupancyGrid | None, map_path: str, retain_pose: bool
    ) -> bool:
        """Switch mode and reset the map (to `grid` for localization); False if refused."""
        mode = MODE_BY_CODE.get(mode_code)
        if mode is None or (mode == "localization_only" and grid is None):
            self.counters.reset_errors += 1
            return False
        self.slam.reset(mode=mode, grid=grid, retain_pose=retain_pose)
        self.map_path = map_path if grid is not None else ""
        self._pending = None
        self._force_map = True
        self._last_status_s = -1e18
        self.counters.resets += 1
        return True

    def on_initial_pose(self, pose: Pose2D) -> bool:
        """Relocate SLAM at `pose` (map frame) on its current map, which is kept; False (and
        counted) for a pose that is not finite."""
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)):
            self.counters.relocation_errors += 1
            return False
        relocate(self.slam, pose)
        self._pending = None
        self.counters.relocations += 1
        return True

    def step(self, now_s: float) -> StepOutput:
        """Process the newest waiting scan if its odometry is in, and pace map and status."""
        out = StepOutput()
        scan = self._pending
        if scan is not None and self._odometry_ready(scan, now_s):
            self._pending = None
            odom = self.odometry.at(scan.t)
            if odom is None and len(self.odometry):
                self.counters.without_odometry += 1
            else:
                twist = (
                    sweep_twist(self.odometry, scan, self.config.scan_period_s) if odom else None
                )
                out.pose = self.slam.update(scan, odom, twist)
        due = now_s - self._last_map_s >= self._map_period_s
        if self._force_map or (due and self.slam.stats.processed):
            out.grid = self._map_to_publish(now_s, force=self._force_map)
            self._last_map_s = now_s
            self._force_map = False
        if out.grid is not None:
            cells = out.grid.width * out.grid.height
            scale = max(1.0, cells / self.service.map_period_cells)
            self._map_period_s = self.service.map_period_s * scale
            self._last_sent_map_s = now_s
        if now_s - self._last_status_s >= self.service.status_period_s:
            out.status = (self.slam.mode, self.map_path)
            self._last_status_s = now_s
        return out

    def _map_to_publish(self, now_s: float, *, force: bool) -> OccupancyGrid | None:
        """The map to publish now, or None when it has not changed since the last one (until
        `map_keepalive_s` has passed)."""
        keepalive = force or now_s - self._last_sent_map_s >= self.service.map_keepalive_s
        key = self._map_key()
        if not keepalive and _same_revision(key, self._last_map_key):
            return None
        grid = self.published_grid()
        last = self._last_grid
        self._last_map_key = key
        self._last_grid = grid
        if not keepalive and last is not None and grid.same_map(last):
            return None
        return grid

    def _map_key(self) -> tuple[object, int] | None:
        """The graph SLAM's map revision; None for a backend without one (CoreSlam)."""
        return self.slam.map_revision() if isinstance(self.slam, GraphSlam) else None

    @property
    def publish_factor(self) -> int:
        """Cells merged per side in the published map."""
        cell = self.slam.cell_size_m
        return max(1, round(self.service.map_publish_cell_m / cell))

    def published_grid(self) -> OccupancyGrid:
        """The whole map for SLAM_MAP: the known extent, and at least the configured square
        (`map_size_meters` around the map centre) so that a planner can aim into it."""
        if not isinstance(self.slam, GraphSlam):
            return self.slam.occupancy_grid(factor=self.publish_factor)
        c = self.config
        half = c.map_size_meters / 2
        box = (
            c.map_center_x_m - half,
            c.map_center_y_m - half,
            c.map_center_x_m + half,
            c.map_center_y_m + half,
        )
        return self.slam.occupancy_grid(factor=self.publish_factor, include_m=box)

    def _odometry_ready(self, scan: LidarScan, now_s: float) -> bool:
        last = self.odometry.last
        if last is None or last.t >= scan.t:
            return True
        return now_s - self._pending_since >= self.service.odometry_wait_s

    def counters_dict(self) -> dict[str, int | float]:
        """All counters (service and SLAM) for logs and status."""
        merged: dict[str, int | float] = dict(vars(self.counters))
        merged.update({f"slam_{k}": v for k, v in vars(self.slam.stats).items()})
        return merged


def _same_revision(a: tuple[object, int] | None, b: tuple[object, int] | None) -> bool:
    """Both revisions known and of the same map object at the same generation."""
    return a is not None and b is not None and a[0] is b[0] and a[1] == b[1]
