"""The real-time side of the SLAM node, pure: newest scan only, odometry at scan time, map rate.

The LCM node feeds messages in (`on_scan`, `on_odometry`, `on_reset`) and calls `step(now_s)`
in its loop; `step` processes at most the newest waiting scan and returns what to publish.
Older waiting scans are dropped and counted, so the node never builds a backlog. Wall time
(`now_s`) is passed in; it only paces the map publications and the wait for odometry.

The map goes out two ways: SLAM_MAP, the whole known extent as one grid (as MBot tools expect,
less often when it is large), and SLAM_MAP_TILES, the tiles that changed (`TilePublisher`),
with a generation that a re-render from optimised poses (a loop closure) or a reset raises.
After a re-render the optimised keyframe poses go out as SLAM_TRAJECTORY, so that a listener
redraws the robot's past from the corrected poses.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
import numpy.typing as npt

from botlab.codes import SlamMode as SlamModeCode
from botlab.maptiles import pose_within_limit
from botlab.messages import MapTiles, Path2D
from botlab.pose_timeline import PoseTimeline
from botlab.types import LidarScan, OccupancyGrid, Pose2D
from server.slam.backend import SlamBackend, make_slam
from server.slam.config import MAEBOT_NODE, SlamConfig, SlamMode
from server.slam.graphslam import GraphSlam
from server.slam.grid import CoreMap
from server.slam.persist import relocate
from server.slam.scan import sweep_twist
from server.slam.tiles import TILE_CELLS, TiledMap

TileKey = tuple[int, int]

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
            as close to it as a whole factor allows (the MBot publishes 2.5 cm cells; the graph
            method's tiles take a power of two).
        tiles_period_s: Wall time between two SLAM_MAP_TILES messages, s.
        tiles_catch_up_period_s: ... while changed tiles wait their turn (after a re-render), s.
        max_tiles_per_message: Most tiles in one message (256 tiles of 32 x 32 cells: 256 kB).
        refresh_tiles_per_message: Unchanged tiles sent again per message, in turn, so that a
            listener that joined late or lost a message holds the whole map after a while.
    """

    map_period_s: float = 1.0
    map_period_cells: int = 640_000
    map_keepalive_s: float = 5.0
    status_period_s: float = 1.0
    odometry_wait_s: float = 0.25
    empty_scan_beams: int = 1
    map_publish_cell_m: float = 0.025
    tiles_period_s: float = 0.5
    tiles_catch_up_period_s: float = 0.1
    max_tiles_per_message: int = 256
    refresh_tiles_per_message: int = 64

    def __post_init__(self) -> None:
        if self.max_tiles_per_message < 1 or self.refresh_tiles_per_message < 0:
            raise ValueError("max_tiles_per_message must be >= 1, refresh_tiles >= 0")
        if not (self.tiles_period_s > 0 and self.tiles_catch_up_period_s > 0):
            raise ValueError("tile periods must be > 0 s")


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
    tiles_sent: int = 0
    tile_messages: int = 0
    generations: int = 0


@dataclass
class StepOutput:
    """What to publish after one `step`.

    Attributes:
        pose: SLAM_POSE.
        grid: SLAM_MAP.
        tiles: SLAM_MAP_TILES.
        trajectory: SLAM_TRAJECTORY: every keyframe's optimised pose (at its scan's time),
            after a re-render from optimised poses.
        status: SLAM_STATUS (mode, map path).
    """

    pose: Pose2D | None = None
    grid: OccupancyGrid | None = None
    tiles: MapTiles | None = None
    trajectory: Path2D | None = None
    status: tuple[SlamMode, str] | None = None


class TileView(Protocol):
    """A SLAM map seen as tiles (`TilePublisher`'s input)."""

    origin_x_m: float
    origin_y_m: float
    cell_size_m: float
    tile_cells: int

    def refresh(self) -> tuple[bool, list[TileKey]]:
        """Bring the map up to date: (a new map or a re-render since the last call, changed
        tiles since the last call)."""
        ...

    def keys(self) -> list[TileKey]:
        """Every tile of the map."""
        ...

    def cells(self, keys: list[TileKey]) -> npt.NDArray[np.int8]:
        """(N, T, T) int8 log-odds of these tiles."""
        ...


class GraphTileView:
    """The graph method's own tiles (`TiledMap`), merged `factor` x `factor` for publishing.

    Args:
        slam: The graph SLAM.
        factor: Cells merged per side; divides the tile side (`TILE_CELLS`).
    """

    def __init__(self, slam: GraphSlam, factor: int) -> None:
        if TILE_CELLS % factor:
            raise ValueError(f"the tile side {TILE_CELLS} is not a multiple of {factor}")
        self.slam, self.factor = slam, factor
        self.origin_x_m = self.origin_y_m = 0.0
        self.cell_size_m = slam.cell_size_m * factor
        self.tile_cells = TILE_CELLS // factor
        self._map: TiledMap | None = None
        self._seen = -1

    def refresh(self) -> tuple[bool, list[TileKey]]:
        tiled = self.slam.rendered_map()
        fresh = tiled is not self._map or tiled.cleared_since(self._seen)
        seen = -1 if fresh else self._seen
        slots = np.flatnonzero(tiled.tile_gen[: tiled.tile_count] > seen)
        self._map, self._seen = tiled, tiled.generation
        return fresh, [tiled.tile_xy[int(i)] for i in slots]

    def keys(self) -> list[TileKey]:
        return [] if self._map is None else list(self._map.tile_xy)

    def cells(self, keys: list[TileKey]) -> npt.NDArray[np.int8]:
        side = self.tile_cells
        if not keys or self._map is None:
            return np.zeros((0, side, side), dtype=np.int8)
        tiled = self._map
        t = TILE_CELLS
        values = np.concatenate([tiled.dense(tx * t, ty * t, t, t) for tx, ty in keys])
        merged = CoreMap(values, 0.0, 0.0, tiled.cell_size_m).to_occupancy_grid(factor=self.factor)
        return merged.cells.reshape(len(keys), side, side)


class GridTileView:
    """Any SLAM's published grid cut into tiles; a tile changed when its cells differ from the
    last look (the rmhc method's fixed square, a loaded map).

    Args:
        slam: The SLAM.
        factor: Cells merged per side.
        tile_cells: Side of a tile, cells.
    """

    def __init__(self, slam: SlamBackend, factor: int, tile_cells: int = 32) -> None:
        self.slam, self.factor, self.tile_cells = slam, factor, tile_cells
        self.origin_x_m = self.origin_y_m = 0.0
        self.cell_size_m = slam.cell_size_m * factor
        self._tiles: npt.NDArray[np.int8] | None = None  # (rows, cols, T, T)

    def refresh(self) -> tuple[bool, list[TileKey]]:
        grid = self.slam.occupancy_grid(factor=self.factor)
        t = self.tile_cells
        rows, cols = -(-grid.height // t), -(-grid.width // t)
        padded = np.zeros((rows * t, cols * t), dtype=np.int8)
        padded[: grid.height, : grid.width] = grid.cells
        tiles = padded.reshape(rows, t, cols, t).swapaxes(1, 2)
        frame = (grid.origin_x_m, grid.origin_y_m, grid.cell_size_m)
        fresh = (
            self._tiles is None
            or self._tiles.shape != tiles.shape
            or frame != (self.origin_x_m, self.origin_y_m, self.cell_size_m)
        )
        if fresh:
            changed = np.ones((rows, cols), dtype=np.bool_)
        else:
            assert self._tiles is not None
            changed = (self._tiles != tiles).any(axis=(2, 3))
        self.origin_x_m, self.origin_y_m, self.cell_size_m = frame
        self._tiles = np.ascontiguousarray(tiles)
        ty, tx = np.nonzero(changed & self._known())
        return fresh, [(int(x), int(y)) for x, y in zip(tx, ty, strict=True)]

    def _known(self) -> npt.NDArray[np.bool_]:
        assert self._tiles is not None
        known: npt.NDArray[np.bool_] = (self._tiles != 0).any(axis=(2, 3))
        return known

    def keys(self) -> list[TileKey]:
        if self._tiles is None:
            return []
        ty, tx = np.nonzero(self._known())
        return [(int(x), int(y)) for x, y in zip(tx, ty, strict=True)]

    def cells(self, keys: list[TileKey]) -> npt.NDArray[np.int8]:
        t = self.tile_cells
        if not keys or self._tiles is None:
            return np.zeros((0, t, t), dtype=np.int8)
        return np.stack([self._tiles[ty, tx] for tx, ty in keys])


class TilePublisher:
    """Which tiles go out next on SLAM_MAP_TILES, and when.

    Changed tiles wait in order of their change and go out `max_tiles_per_message` at a time;
    a message has room for `refresh_tiles_per_message` unchanged tiles, taken in turn. A new
    map or a re-render starts a new generation (the counter never goes back, resets included),
    all of whose tiles go out, every `tiles_catch_up_period_s` until none waits.

    Args:
        config: Pacing and sizes.
    """

    def __init__(self, config: ServiceConfig) -> None:
        self.config = config
        self.generation = 0
        self.cleared = True
        self._pending: dict[TileKey, None] = {}
        self._cursor = 0
        self._next_s = -math.inf

    def due(self, now_s: float) -> bool:
        """A message is due (`take` looks at the map)."""
        return now_s >= self._next_s

    def take(
        self, view: TileView, now_s: float, t_s: float, reset: bool
    ) -> tuple[MapTiles | None, bool]:
        """The next message (None if there is nothing to send), and whether the map was
        re-rendered (a new generation of the same map). Call it when `due`.

        Args:
            view: The map.
            now_s: Wall time, s (pacing only).
            t_s: Time of the map, s.
            reset: The map was reset since the last call: a new map, `cleared`.
        """
        fresh, changed = view.refresh()
        rerendered = False
        if fresh or reset:
            self.generation += 1
            self.cleared = reset or self.generation == 1
            rerendered = not self.cleared
            self._pending = dict.fromkeys(view.keys())
        else:
            self._pending.update(dict.fromkeys(changed))
        send = self._next_keys(view)
        cfg = self.config
        period = cfg.tiles_catch_up_period_s if self._pending else cfg.tiles_period_s
        self._next_s = now_s + period
        if not send and not (fresh or reset):
            return None, rerendered
        side = view.tile_cells
        cells = view.cells(send)
        tiles = MapTiles(
            generation=self.generation,
            cleared=self.cleared,
            tile_count=len(view.keys()),
            origin_x_m=view.origin_x_m,
            origin_y_m=view.origin_y_m,
            cell_size_m=view.cell_size_m,
            tile_x=np.array([k[0] for k in send], dtype=np.int32),
            tile_y=np.array([k[1] for k in send], dtype=np.int32),
            cells=cells.reshape(len(send), side, side),
            t=t_s,
        )
        return tiles, rerendered

    def _next_keys(self, view: TileView) -> list[TileKey]:
        cfg = self.config
        send = list(_take(self._pending, cfg.max_tiles_per_message))
        room = min(cfg.refresh_tiles_per_message, cfg.max_tiles_per_message - len(send))
        every = view.keys()
        if room <= 0 or not every:
            return send
        chosen = set(send)
        for _ in range(min(room, len(every))):
            self._cursor %= len(every)
            key = every[self._cursor]
            self._cursor += 1
            if key not in chosen:
                chosen.add(key)
                send.append(key)
        return send


def _take(pending: dict[TileKey, None], n: int) -> Iterable[TileKey]:
    """Remove and yield up to `n` keys, oldest first."""
    for key in list(pending)[:n]:
        del pending[key]
        yield key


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
        self.tiles = TilePublisher(self.service)
        self._view = self._tile_view()
        self._reset_pending = False

    def on_scan(self, scan: LidarScan, now_s: float) -> None:
        """A scan arrived; it replaces (and counts) any scan still waiting."""
        self.counters.scans_in += 1
        if len(scan) < self.service.empty_scan_beams:
            self.counters.empty_dropped += 1
            return
        if self._pending is not None:
            self.counters.stale_dropped += 1
        else:  # the wait for odometry counts from the first scan waiting, so none starves
            self._pending_since = now_s
        self._pending = scan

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
        self._view = self._tile_view()
        self._reset_pending = True
        self.counters.resets += 1
        return True

    def load_map(self, grid: OccupancyGrid, map_path: str) -> None:
        """Localize on a loaded map from now on (keeping mode and pose); it is what goes out."""
        self.slam.reset(grid=grid)
        self.map_path = map_path
        self.map_replaced()

    def map_replaced(self) -> None:
        """SLAM's map was replaced from outside (a loaded map, a checkpoint resumed): it goes
        out whole, its tiles as a new cleared generation."""
        self._view = self._tile_view()
        self._reset_pending = True
        self._force_map = True

    def on_initial_pose(self, pose: Pose2D) -> bool:
        """Relocate SLAM at `pose` (map frame) on its current map, which is kept; False (and
        counted) for a pose that is not finite or beyond `POSE_LIMIT_M` (the map would grow out
        to it)."""
        if not (math.isfinite(pose.theta) and pose_within_limit(pose.x, pose.y)):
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
        self._publish_tiles(out, now_s)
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

    def _publish_tiles(self, out: StepOutput, now_s: float) -> None:
        if not self.tiles.due(now_s):
            return
        tiles, rerendered = self.tiles.take(
            self._view, now_s, self.slam.pose.t, reset=self._reset_pending
        )
        self._reset_pending = False
        if rerendered and isinstance(self.slam, GraphSlam):
            out.trajectory = self.corrected_trajectory()
        if tiles is None:
            return
        out.tiles = tiles
        self.counters.tiles_sent += len(tiles)
        self.counters.tile_messages += 1
        self.counters.generations = self.tiles.generation

    def corrected_trajectory(self) -> Path2D:
        """Every keyframe's optimised pose, stamped with its scan's time (graph method)."""
        assert isinstance(self.slam, GraphSlam)
        poses = tuple(
            Pose2D(kf.pose.x, kf.pose.y, kf.pose.theta, kf.local.t) for kf in self.slam.keyframes
        )
        return Path2D(poses, self.slam.pose.t)

    def _tile_view(self) -> TileView:
        """The graph method's own tiles while it maps; else its (or rmhc's) grid cut in tiles."""
        slam = self.slam
        mapping = slam.mode in ("full_slam", "mapping_only") and not self.map_path
        if isinstance(slam, GraphSlam) and mapping:
            return GraphTileView(slam, self.publish_factor)
        return GridTileView(slam, self.publish_factor)

    @property
    def publish_factor(self) -> int:
        """Cells merged per side in the published map (a power of two for the graph method,
        whose tiles it must divide)."""
        ratio = max(1.0, self.service.map_publish_cell_m / self.slam.cell_size_m)
        if isinstance(self.slam, GraphSlam):
            return int(min(TILE_CELLS, 2 ** round(math.log2(ratio))))
        return max(1, round(ratio))

    def published_grid(self) -> OccupancyGrid:
        """The whole map for SLAM_MAP: the known extent (graph method: growing; rmhc: its
        fixed square)."""
        return self.slam.occupancy_grid(factor=self.publish_factor)

    def _odometry_ready(self, scan: LidarScan, now_s: float) -> bool:
        last = self.odometry.last
        if last is not None and last.t >= scan.t:
            return True
        if last is None and not self._expects_odometry():
            return True  # a run without odometry: scans alone
        return now_s - self._pending_since >= self.service.odometry_wait_s

    def _expects_odometry(self) -> bool:
        """Odometry came before, or SLAM holds an odometry anchor (a resumed checkpoint): a
        scan that arrives first waits for it rather than being matched with no motion."""
        return self.counters.odometry_in > 0 or getattr(self.slam, "_last_odom", None) is not None

    def counters_dict(self) -> dict[str, int | float]:
        """All counters (service and SLAM) for logs and status."""
        merged: dict[str, int | float] = dict(vars(self.counters))
        merged.update({f"slam_{k}": v for k, v in vars(self.slam.stats).items()})
        return merged


def _same_revision(a: tuple[object, int] | None, b: tuple[object, int] | None) -> bool:
    """Both revisions known and of the same map object at the same generation."""
    return a is not None and b is not None and a[0] is b[0] and a[1] == b[1]
