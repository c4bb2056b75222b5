"""`GraphSlam`: scan matching to submaps, loop closure, a pose graph, a map that grows in tiles.

Per scan (in the spirit of Cartographer, Hess et al. 2016, and slam_toolbox):

1. *Predict* from wheel odometry (the local frame: the front end's own, drifting frame).
2. *Match* the scan to the older of two live submaps (each a `TiledMap` of the last scans):
   a Gauss-Newton fit from the prediction, preceded by a branch-and-bound search over a window
   that grows with the odometry motion since the last scan (sparse logs move metres between
   scans). Blend the scan into both submaps; every `submap_scans` scans a new one starts and
   the oldest is dropped, so the front end never matches against old, drifted parts of the map.
3. Every `keyframe_distance_m` / `keyframe_angle_rad` the scan becomes a *keyframe*: a node of
   the pose graph (`PoseGraph`, GTSAM iSAM2) joined to the last one by the front end's motion.
4. *Loop closure*: old keyframes near the current estimate are candidates; the scan is matched
   against a map rendered from the old keyframes around the nearest one, over a window that
   grows with the path since the last closure. It is accepted only if enough hits land on
   walls, the fit is good and no distant pose fits nearly as well (ambiguity); the constraint
   carries a robust kernel. The graph is then optimised.
5. The *map* (`self.map`) is rendered from the keyframes at their optimised poses: each new
   keyframe is blended in, and after an optimisation that moved keyframes it is rendered again.

The pose returned for a scan is the optimised pose of its keyframe composed with the front
end's motion since: it jumps when a loop closes. `trajectory()` gives every scan's pose from
the final graph. Deterministic: no random numbers at all (the seed is for the `rmhc` method).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import numpy.typing as npt

from botlab.types import LidarScan, OccupancyGrid, Pose2D, wrap_angle
from server.slam.config import GraphConfig, SlamConfig, SlamMode
from server.slam.consistency import ConsistencyModel, ConsistentClosures, Decision
from server.slam.grid import FREE, OCCUPIED_BELIEF, UNKNOWN
from server.slam.matcher import Match, Window, angle_step_for, search, thin_hits
from server.slam.motion import MotionModel, MotionModelConfig
from server.slam.posegraph import PoseGraph, Sigmas
from server.slam.scan import BodyTwist, PreparedScan, odometry_step, prepare_scan
from server.slam.stretch import edges_increase
from server.slam.tiles import TiledMap

CLOCK_RESTART_S = 10.0
"""A scan this much older than the last one means the sender's clock restarted (not stale)."""
POOR_MATCHES_BEFORE_FORCED_INSERT = 5
"""After this many poor front-end matches in a row the scan is blended in anyway."""
GRID_REFINE_CELLS = 1.5
"""After a grid search, the fit moves the pose at most this many cells (the grid's step)."""
CLOSURE_ITERATIONS = 4
"""Extra iSAM2 iterations after a loop closure (the robust kernel is re-weighted each)."""
RETRY_BELOW_AVERAGE = 0.75
"""A front-end match whose hit ratio is below this share of the recent average is retried."""
RETRY_WIDEN = 3.0
"""The retry's window is this many times wider."""
LOOP_MAPS_KEPT = 6
"""Loop-closure maps kept for reuse (each covers a square of `loop_map_radius_m`)."""

F32 = npt.NDArray[np.float32]


@dataclass
class GraphStats:
    """Counters of `GraphSlam`.

    Attributes:
        scans: Scans given to `update`.
        processed: Scans that produced a pose.
        stale: Scans dropped because their time was not after the last one.
        sparse: Scans with fewer than `min_hits` usable hits (pose from odometry only).
        dropped_beams: Beams dropped (NaN, out of range, untraced no-return).
        odometry_jumps: Odometry steps too long to be real motion (ignored).
        poor_matches: Front-end matches with too few hits on the submap's walls.
        grid_searches: Front-end matches that needed the branch-and-bound search.
        retries: Front-end matches searched again over a wider window.
        keyframes: Keyframes (graph nodes) made.
        keyframes_pruned: Scans due to become keyframes not added: the keyframe the front
            end follows lies within `prune_distance_m` / `prune_angle_rad` (standing, or
            turning back, on the spot).
        keyframes_merged: Scans due to become keyframes merged into an old keyframe nearby
            (matched to the map around it; `prune_keyframes`).
        loop_candidates: Loop-closure verifications tried.
        loop_skipped_repeat: Loop candidates not searched again: the same chain of old
            keyframes was rejected from nearly the same hypothesis (`loop_retry_m`).
        loop_closures: Loop closures accepted.
        loop_rejected_ratio: Rejected for too few hits on walls or a poor fit.
        loop_rejected_ambiguous: Rejected because another pose fitted nearly as well.
        loop_rejected_inconsistent: Verified closures rejected by `ClosureGate` (a large
            correction that a later closure contradicted, or that none confirmed in time) or
            by the pairwise consistency test (`ConsistentClosures`: not in the largest set of
            closures consistent with each other).
        loop_withdrawn: Closures taken out of the graph again: a larger consistent set of
            closures disagreed with them.
        loop_withdrawn_stretch: Closures taken out of the graph right after the optimisation
            they caused because they stretched the front end's chain beyond `stretch_chi2`
            (also counted in `loop_rejected_inconsistent`).
        loop_stretch_max: The largest rise of the chain's chi-square that a kept batch of
            closures caused.
        optimizations: Graph optimisations after a loop closure.
        renders: Full map renders from the keyframes.
        clock_restarts: Times the scan clock jumped far back.
        still: Scans not matched because odometry showed the robot standing still.
        good_matches: Front-end matches with enough hits on the submap's walls.
        motion_model: Scans predicted by the constant-velocity motion model (no odometry).
        last_match_ratio: Share of the last front-end match's hits on walls.
    """

    scans: int = 0
    processed: int = 0
    stale: int = 0
    sparse: int = 0
    dropped_beams: int = 0
    odometry_jumps: int = 0
    poor_matches: int = 0
    grid_searches: int = 0
    retries: int = 0
    keyframes: int = 0
    keyframes_pruned: int = 0
    keyframes_merged: int = 0
    loop_candidates: int = 0
    loop_skipped_repeat: int = 0
    loop_closures: int = 0
    loop_rejected_ratio: int = 0
    loop_rejected_ambiguous: int = 0
    loop_rejected_inconsistent: int = 0
    loop_withdrawn: int = 0
    loop_withdrawn_stretch: int = 0
    loop_stretch_max: float = 0.0
    optimizations: int = 0
    renders: int = 0
    clock_restarts: int = 0
    last_match_ratio: float = 0.0
    still: int = 0
    good_matches: int = 0
    motion_model: int = 0


@dataclass
class Keyframe:
    """A graph node: its scan (robot frame, float32) and its poses.

    Attributes:
        node: Graph node id (0, 1, …).
        local: Front-end pose (local frame).
        pose: Optimised pose (map frame).
        path_m: Distance travelled from the start to it, m.
        rays: (origin_x, origin_y, end_x, end_y) robot frame, m, and is_hit.
        hits: (hit_x, hit_y) robot frame, m (all hits, for matching).
    """

    node: int
    local: Pose2D
    pose: Pose2D
    path_m: float
    rays: tuple[F32, F32, F32, F32, npt.NDArray[np.bool_]]
    hits: tuple[npt.NDArray[np.float64], npt.NDArray[np.float64]]


@dataclass
class Submap:
    """A live submap of the front end (local frame)."""

    map: TiledMap
    scans: int = 0


@dataclass
class _ScanRecord:
    t: float
    node: int
    relative: Pose2D  # the scan's local pose in its keyframe's local frame


@dataclass
class _LoopMap:
    """A map rendered from old keyframes at `poses` (its own frame: the map frame then)."""

    poses: dict[int, Pose2D]
    map: TiledMap = field(repr=False)


def _compose_arrays(pose: Pose2D, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    return pose.x + c * x - s * y, pose.y + s * x + c * y


class GraphSlam:
    """Graph SLAM over a growing tiled map.

    Args:
        config: Sensor, map and search parameters (`config.graph` for this method).
        mode: `full_slam`, `mapping_only` (poses from odometry), `localization_only` (match
            against a loaded map, nothing added) or `action_only` (odometry only).
        initial_pose: Pose at the first scan (map frame); None takes the first odometry pose
            mapped by `odom_origin`.
        odom_origin: Map-frame pose of the odometry frame's origin; None is the identity.
        keep_trajectory: Keep every scan's pose for `trajectory()` (off for a long live run).
    """

    def __init__(
        self,
        config: SlamConfig | None = None,
        *,
        mode: SlamMode = "full_slam",
        initial_pose: Pose2D | None = None,
        odom_origin: Pose2D | None = None,
        keep_trajectory: bool = True,
    ) -> None:
        self.config = config or SlamConfig()
        self.odom_origin = odom_origin or Pose2D()
        self.mode: SlamMode = mode
        self.keep_trajectory = keep_trajectory
        self._initial_pose = initial_pose
        self._fixed_map: TiledMap | None = None
        self._fixed_grid: OccupancyGrid | None = None
        self._start()

    def _start(self) -> None:
        self.stats = GraphStats()
        self.graph = PoseGraph(robust_k=self.config.graph.robust_k)
        self.keyframes: list[Keyframe] = []
        self.submaps: list[Submap] = []
        self.map = TiledMap(self.config.cell_size_m)
        self.pose: Pose2D = self._initial_pose or Pose2D()
        self._local = self.pose
        self._matched = self.pose  # the last matched scan's local pose
        self._last_matched_t = -math.inf
        self._started = False
        self._last_t = -math.inf
        self._last_odom: Pose2D | None = None
        self._last_inserted: Pose2D | None = None
        self._poor_in_a_row = 0
        self._ratio_average = 0.0
        self._motion = MotionModel(motion_model_config(self.config.graph))
        self._weak_prediction = False
        self._front_fit: Pose2D | None = None  # the last front-end match, if good
        self._path_m = 0.0
        self._last_closure_path_m = 0.0
        self._gate = ClosureGate(self.config.graph)
        g = self.config.graph
        self._consistency = ConsistentClosures(
            ConsistencyModel(
                closure_sigma_m=g.pcm_closure_sigma_m,
                closure_sigma_rad=g.pcm_closure_sigma_rad,
                chain_sigma_m=g.pcm_chain_sigma_m,
                chain_sigma_per_m=g.pcm_chain_sigma_per_m,
                chain_sigma_rad=g.pcm_chain_sigma_rad,
                chain_sigma_rad_per_m=g.pcm_chain_sigma_rad_per_m,
                chi2=g.pcm_chi2,
            )
        )
        self._book = ClosureBook(self.graph, self._consistency if g.pcm else None)
        self._local_xyt = np.zeros((0, 3))  # keyframe local poses, for the consistency test
        # The front end's constraints between keyframes (nodes, measured, sigmas), for `stretch`.
        self._edge_nodes: list[tuple[int, int]] = []
        self._edge_measured: list[tuple[float, float, float]] = []
        self._edge_sigmas: list[tuple[float, float, float]] = []
        # The keyframe the front end follows (the last one made, or an old one a scan was
        # merged into) and its pose in the front end's local frame now.
        self._anchor: Keyframe | None = None
        self._anchor_local = Pose2D()
        self._last_merge_path_m = 0.0
        self._batch_closure_path_m = 0.0  # the path at the closure before the last batch
        self._records: list[_ScanRecord] = []
        self._map_dirty = False
        self._rendered_nodes = 0
        self._loop_maps: dict[tuple[int, int], _LoopMap] = {}
        self._rejected = RejectedSearches(self.config.graph)
        self._xy = np.zeros((0, 2))  # keyframe positions (map frame), for neighbour queries
        self._path = np.zeros(0)  # keyframe path lengths, m

    # --- the public API shared with CoreSlam -------------------------------------------------

    @property
    def cell_size_m(self) -> float:
        """Side of one map cell, m."""
        return self.config.cell_size_m

    def reset(
        self,
        *,
        mode: SlamMode | None = None,
        grid: OccupancyGrid | None = None,
        pose: Pose2D | None = None,
        retain_pose: bool = True,
    ) -> None:
        """Start again: an empty graph and map (or `grid` to localize on), the pose kept unless
        told otherwise (see `CoreSlam.reset`)."""
        if mode is not None:
            self.mode = mode
        kept = self.pose
        self._fixed_map = None if grid is None else _tiled_from_grid(grid)
        self._fixed_grid = grid
        self._start()
        if pose is not None:
            self.pose = self._local = pose
            self._started = True
        elif retain_pose and kept is not None:
            self.pose = self._local = kept
            self._started = kept != Pose2D()
            if not self._started:
                self.pose = self._local = self._initial_pose or Pose2D()

    def load_grid(self, grid: OccupancyGrid) -> None:
        """Localize on `grid` (MBot int8 convention) from now on, keeping mode and pose."""
        self.reset(grid=grid)

    def occupancy_grid(
        self,
        t_s: float | None = None,
        factor: int = 1,
        include_m: tuple[float, float, float, float] | None = None,
    ) -> OccupancyGrid:
        """The map of the known extent in the MBot int8 log-odds convention.

        Args:
            t_s: Time stamp, s (default: the last scan's).
            factor: Cells merged per side for a coarser copy.
            include_m: A box (x0, y0, x1, y1), m, the grid covers even where nothing is known.
        """
        stamp = self.pose.t if t_s is None else t_s
        if self._fixed_grid is not None and not self.keyframes:
            g = self._fixed_grid
            if factor <= 1:  # the loaded map, as it was given (never updated)
                return OccupancyGrid(g.cells, g.origin_x_m, g.origin_y_m, g.cell_size_m, stamp)
            assert self._fixed_map is not None
            return self._fixed_map.to_occupancy_grid(stamp, factor, include_m)
        return self.rendered_map().to_occupancy_grid(stamp, factor, include_m)

    def map_revision(self) -> tuple[object, int]:
        """What `occupancy_grid()` renders from, and that map's generation: equal revisions
        give equal cells (every write bumps a `TiledMap`'s generation; a reset makes a new
        map), so a publisher can tell an unchanged map without rendering it."""
        if self._fixed_grid is not None and not self.keyframes:
            return (self._fixed_grid, 0)
        tiled = self.rendered_map()
        return (tiled, tiled.generation)

    def rendered_map(self) -> TiledMap:
        """The map rendered from the keyframes at their optimised poses (brought up to date)."""
        if self._map_dirty:
            self._render_all()
        elif self._rendered_nodes < len(self.keyframes):
            for kf in self.keyframes[self._rendered_nodes :]:
                self._render(self.map, kf)
            self._rendered_nodes = len(self.keyframes)
        return self.map

    def trajectory(self) -> list[Pose2D]:
        """Every processed scan's pose from the current graph (map frame)."""
        out = []
        for record in self._records:
            kf = self.keyframes[record.node]
            pose = kf.pose.compose(record.relative)
            out.append(Pose2D(pose.x, pose.y, pose.theta, record.t))
        return out

    @property
    def anchor_node(self) -> int | None:
        """The graph node the front end's pose is kept relative to: the last keyframe made,
        or an old one a scan was merged into (`GraphConfig.prune_keyframes`); None before the
        first keyframe."""
        return None if self._anchor is None else self._anchor.node

    def keyframe_poses(self) -> list[Pose2D]:
        """The optimised pose of every keyframe."""
        return [kf.pose for kf in self.keyframes]

    # --- per scan ---------------------------------------------------------------------------

    def update(
        self, scan: LidarScan, odom_pose: Pose2D | None = None, twist: BodyTwist | None = None
    ) -> Pose2D:
        """Process one scan and return the pose estimate at `scan.t` (map frame).

        Args:
            scan: The scan (ranges m, thetas rad, per-beam times s).
            odom_pose: Wheel-odometry pose at `scan.t` (any fixed frame); None means no motion.
            twist: Body twist during the sweep for de-skewing; None derives it from odometry.
        """
        self.stats.scans += 1
        if not math.isfinite(scan.t):
            self.stats.stale += 1
            return self.pose
        if scan.t < self._last_t - CLOCK_RESTART_S:
            self.stats.clock_restarts += 1
            self._last_t = -math.inf
            self._last_odom = None
        if scan.t <= self._last_t:
            self.stats.stale += 1
            return self.pose
        if odom_pose is not None and not all(
            math.isfinite(v) for v in (odom_pose.x, odom_pose.y, odom_pose.theta)
        ):
            odom_pose = None
        predicted, motion = self._predict(scan.t, odom_pose)
        self._weak_prediction = odom_pose is None and self.stats.processed > 0
        if self._weak_prediction:
            # No odometry: constant velocity, the motion of the last scan repeated.
            self.stats.motion_model += 1
            predicted = self._motion.predict(self._local, scan.t)
        if self._standing_still(predicted, odom_pose):
            self.stats.still += 1
            self._last_t = scan.t
            self._local = predicted
            return self._publish_pose(scan.t)
        self._last_matched_t = scan.t
        prepared = prepare_scan(scan, self.config, motion if twist is None else twist)
        self.stats.dropped_beams += prepared.dropped
        self._last_t = scan.t
        moved = math.hypot(predicted.x - self._local.x, predicted.y - self._local.y)
        self._front_fit = None
        local = self._estimate(predicted, prepared)
        if odom_pose is None:
            self._motion.observe(self._local, predicted, self._front_fit)
        self._path_m += moved
        self._local = Pose2D(local.x, local.y, local.theta, scan.t)
        self._matched = self._local
        self.stats.processed += 1
        if self.mode in ("full_slam", "mapping_only") and prepared.hit_count >= 1:
            self._maybe_keyframe(prepared)
        return self._publish_pose(scan.t)

    def _publish_pose(self, t_s: float) -> Pose2D:
        """The map-frame pose of the local one (kept for the trajectory when asked)."""
        self.pose = self._global_of(self._local)
        if self.keep_trajectory and self._anchor is not None:
            relative = self._local.relative_to(self._anchor_local)
            self._records.append(_ScanRecord(t_s, self._anchor.node, relative))
        return self.pose

    def _standing_still(self, predicted: Pose2D, odom: Pose2D | None) -> bool:
        """Whether this scan may go unmatched: full SLAM or localization with odometry, the
        odometry within `still_move_m` / `still_turn_rad` of the last matched scan's pose, and
        a match less than `still_rematch_s` ago."""
        g = self.config.graph
        if odom is None or self.mode not in ("full_slam", "localization_only"):
            return False
        if not self.keyframes or self.stats.processed < g.still_after_scans:
            return False
        if predicted.t - self._last_matched_t >= g.still_rematch_s:
            return False
        moved = math.hypot(predicted.x - self._matched.x, predicted.y - self._matched.y)
        turned = abs(wrap_angle(predicted.theta - self._matched.theta))
        return moved < g.still_move_m and turned < g.still_turn_rad

    def _predict(self, t_s: float, odom: Pose2D | None) -> tuple[Pose2D, BodyTwist | None]:
        """Local pose predicted by odometry, and the body twist since the last scan."""
        if not self._started:
            self._started = True
            if self._initial_pose is None and odom is not None and not self.keyframes:
                start = self.odom_origin.compose(odom)
                self.pose = self._local = Pose2D(start.x, start.y, start.theta, t_s)
            self._last_odom = odom
            return Pose2D(self._local.x, self._local.y, self._local.theta, t_s), None
        last, self._last_odom = self._last_odom, odom
        predicted, twist, jumped = odometry_step(self._local, last, odom, t_s, self.config)
        self.stats.odometry_jumps += int(jumped)
        return predicted, twist

    def _estimate(self, predicted: Pose2D, prepared: PreparedScan) -> Pose2D:
        if self.mode == "action_only":
            return predicted
        if prepared.hit_count < self.config.min_hits:
            self.stats.sparse += 1
            return predicted
        hx, hy = prepared.end_x[prepared.is_hit], prepared.end_y[prepared.is_hit]
        if self.mode == "localization_only":
            if self._fixed_map is None:
                return predicted
            return self._front_match(self._fixed_map, predicted, hx, hy)[0]
        if self.mode == "mapping_only" or not self.submaps:
            pose = predicted
        else:
            pose, good = self._front_match(self.submaps[0].map, predicted, hx, hy)
            if not good and self._poor_in_a_row < POOR_MATCHES_BEFORE_FORCED_INSERT:
                return pose
        self._insert_into_submaps(pose, prepared)
        return pose

    def _front_match(
        self, target: TiledMap, predicted: Pose2D, hx: np.ndarray, hy: np.ndarray
    ) -> tuple[Pose2D, bool]:
        """Match to `target` over a window grown with the motion; a poor result (hit ratio
        well below the recent average) is searched again over a window `RETRY_WIDEN` times
        wider, and the better of the two kept."""
        g = self.config.graph
        moved = math.hypot(predicted.x - self._local.x, predicted.y - self._local.y)
        turned = abs(math.remainder(predicted.theta - self._local.theta, math.tau))
        window = Window(
            g.window_m + g.window_per_m * moved,
            g.window_rad + g.window_rad_per_rad * turned + g.window_rad_per_m * moved,
        )
        if self._weak_prediction:
            window = self._motion.window()
        fitted = self._match_in(target, predicted, hx, hy, window)
        expected = max(self.config.poor_match_ratio, RETRY_BELOW_AVERAGE * self._ratio_average)
        if fitted.hit_ratio < expected:
            wide = Window(
                RETRY_WIDEN * window.xy_m + g.window_m,
                min(math.pi, RETRY_WIDEN * window.theta_rad + g.window_rad),
            )
            if self._weak_prediction:  # the motion model's widest window
                wide = Window(
                    max(window.xy_m, g.motion_model_max_m),
                    max(window.theta_rad, g.motion_model_max_rad),
                )
            retry = self._match_in(target, predicted, hx, hy, wide)
            self.stats.retries += 1
            if retry.hit_ratio > fitted.hit_ratio:
                fitted = retry
        self.stats.last_match_ratio = fitted.hit_ratio
        good = fitted.hit_ratio >= self.config.poor_match_ratio
        if good:
            self.stats.good_matches += 1
            self._front_fit = Pose2D(fitted.x_m, fitted.y_m, fitted.theta_rad, predicted.t)
            self._poor_in_a_row = 0
            self._ratio_average = 0.9 * self._ratio_average + 0.1 * fitted.hit_ratio
        else:
            self.stats.poor_matches += 1
            self._poor_in_a_row += 1
        return Pose2D(fitted.x_m, fitted.y_m, fitted.theta_rad, predicted.t), good

    def _match_in(
        self,
        target: TiledMap,
        predicted: Pose2D,
        hx: np.ndarray,
        hy: np.ndarray,
        window: Window,
    ) -> Match:
        g = self.config.graph
        cell = target.cell_size_m
        reach = window.xy_m + cell
        if window.xy_m < g.grid_search_min_m and window.theta_rad < g.grid_search_min_rad:
            window = Window(0.0, 0.0)
        else:
            self.stats.grid_searches += 1
            reach = GRID_REFINE_CELLS * cell
        tx, ty = self._thin(hx, hy) if window.xy_m > 0 else (hx, hy)
        start = (predicted.x, predicted.y, predicted.theta)
        window_search = functools.partial(
            search,
            target,
            tx,
            ty,
            refine=False,
            occupied_threshold=OCCUPIED_BELIEF,
            prior_at_edge=g.window_prior,
            wall_band=(g.motion_model_wall_lo, g.motion_model_wall_hi)
            if self._weak_prediction and window.xy_m >= g.motion_model_wall_band_above_m
            else None,
            grid_range_m=g.motion_model_grid_range_m if self._weak_prediction else 12.0,
        )
        # Without odometry, a prior on the turn too: a building's corridors meet at right
        # angles, and a scan turned by one looks much like the right one.
        turn = g.motion_model_turn_prior if self._weak_prediction else 0.0
        if self._weak_prediction and window.theta_rad > g.coarse_above_rad:
            # Without odometry, coarse to fine: a heading grid for hits `coarse_range_m` away
            # over the whole window, then the fine grid over two coarse steps around its best.
            coarse = window_search(
                start, window, angle_step_range_m=g.coarse_range_m, turn_prior_at_edge=turn
            )
            step = angle_step_for(g.coarse_range_m, cell)
            start = (coarse.x_m, coarse.y_m, coarse.theta_rad)
            window = Window(min(window.xy_m, g.coarse_fine_window_m), 2 * step)
            turn = 0.0
        found = window_search(start, window, turn_prior_at_edge=turn)
        return search(
            target,
            hx,
            hy,
            (found.x_m, found.y_m, found.theta_rad),
            Window(0.0, 0.0),
            occupied_threshold=OCCUPIED_BELIEF,
            refine_reach_m=reach,
        )

    def _thin(self, hx: np.ndarray, hy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cell = self.config.cell_size_m
        size = cell
        tx, ty = thin_hits(hx, hy, size)
        while tx.size > self.config.graph.max_thin_hits:
            size *= 1.5
            tx, ty = thin_hits(hx, hy, size)
        return tx, ty

    def _insert_into_submaps(self, pose: Pose2D, prepared: PreparedScan) -> None:
        g = self.config.graph
        last = self._last_inserted
        if last is not None and self.submaps:
            moved = math.hypot(pose.x - last.x, pose.y - last.y)
            turned = abs(math.remainder(pose.theta - last.theta, math.tau))
            if moved < g.insert_min_move_m and turned < g.insert_min_turn_rad:
                return
        self._last_inserted = pose
        if not self.submaps or self.submaps[-1].scans >= g.submap_scans:
            self.submaps.append(Submap(TiledMap(self.config.cell_size_m)))
        first = self.submaps[0].scans == 0
        for submap in self.submaps:
            for _ in range(self.config.first_scan_weight if first else 1):
                self._blend(submap.map, pose, prepared, self.config.map_quality)
            submap.scans += 1
        if self.submaps[0].scans >= 2 * g.submap_scans and len(self.submaps) > 1:
            self.submaps.pop(0)

    def _blend(self, target: TiledMap, pose: Pose2D, prepared: PreparedScan, quality: int) -> None:
        ox, oy = _compose_arrays(pose, prepared.origin_x, prepared.origin_y)
        ex, ey = _compose_arrays(pose, prepared.end_x, prepared.end_y)
        c = self.config
        target.insert_rays(
            ox,
            oy,
            ex,
            ey,
            prepared.is_hit,
            hole_width_m=c.hole_width_mm / 1000.0,
            quality=quality,
            free_quality=int(quality * c.no_return_quality_factor),
        )

    # --- keyframes and the graph -------------------------------------------------------------

    def _global_of(self, local: Pose2D) -> Pose2D:
        if self._anchor is None:
            return local
        pose = self._anchor.pose.compose(local.relative_to(self._anchor_local))
        return Pose2D(pose.x, pose.y, pose.theta, local.t)

    def _add_edge(self, first: int, second: int, measured: Pose2D, sigmas: Sigmas) -> None:
        self._edge_nodes.append((first, second))
        self._edge_measured.append((measured.x, measured.y, measured.theta))
        self._edge_sigmas.append((sigmas.x_m, sigmas.y_m, sigmas.theta_rad))

    def _maybe_keyframe(self, prepared: PreparedScan) -> None:
        g = self.config.graph
        local = self._local
        anchor = self._anchor
        if anchor is not None:
            since = self._anchor_local
            moved = math.hypot(local.x - since.x, local.y - since.y)
            turned = abs(math.remainder(local.theta - since.theta, math.tau))
            waited = local.t - since.t
            if (
                moved < g.keyframe_distance_m
                and turned < g.keyframe_angle_rad
                and waited < g.keyframe_interval_s
            ):
                return
            if g.prune_keyframes and self.mode == "full_slam" and self._prune(prepared):
                return
        node = len(self.keyframes)
        pose = self._global_of(local)
        rays = (
            prepared.origin_x.astype(np.float32),
            prepared.origin_y.astype(np.float32),
            prepared.end_x.astype(np.float32),
            prepared.end_y.astype(np.float32),
            prepared.is_hit.copy(),
        )
        hits = (
            np.ascontiguousarray(prepared.end_x[prepared.is_hit]),
            np.ascontiguousarray(prepared.end_y[prepared.is_hit]),
        )
        kf = Keyframe(node, local, pose, self._path_m, rays, hits)
        self.graph.add_node(node, pose)
        if anchor is not None:
            measured = local.relative_to(self._anchor_local)
            sigmas = self._motion_sigmas(measured)
            self.graph.add_constraint(anchor.node, node, measured, sigmas)
            self._add_edge(anchor.node, node, measured, sigmas)
        self.keyframes.append(kf)
        self._anchor, self._anchor_local = kf, local
        self._path = np.append(self._path, kf.path_m)
        self._local_xyt = np.vstack([self._local_xyt, [local.x, local.y, local.theta]])
        self.stats.keyframes += 1
        closed = False
        cooled = kf.path_m - self._last_closure_path_m >= g.loop_cooldown_m
        if self.mode == "full_slam" and cooled and node % max(1, g.loop_every_keyframes) == 0:
            closed = self._try_loop(kf)
        if closed:
            self.stats.optimizations += 1
            estimates = self.graph.optimize(extra_iterations=CLOSURE_ITERATIONS)
            if g.stretch_check:
                estimates = self._check_stretch(estimates)
            self._apply(estimates)
        else:
            kf.pose = self.graph.optimize_latest(node)
            self._xy = np.vstack([self._xy, [kf.pose.x, kf.pose.y]])

    def _check_stretch(self, estimates: dict[int, Pose2D]) -> dict[int, Pose2D]:
        """Withdraw the closures just added if the optimisation they caused stretched the
        front end's chain beyond `stretch_chi2` (`stretch.py`); the estimates to apply."""
        g = self.config.graph
        before = np.array([[kf.pose.x, kf.pose.y, kf.pose.theta] for kf in self.keyframes])
        after = np.array([[p.x, p.y, p.theta] for p in (estimates[k.node] for k in self.keyframes)])
        nodes = np.array(self._edge_nodes, dtype=np.int64).reshape(-1, 2)
        rise = edges_increase(
            before,
            after,
            nodes[:, 0],
            nodes[:, 1],
            np.array(self._edge_measured).reshape(-1, 3),
            np.array(self._edge_sigmas).reshape(-1, 3),
        )
        if rise <= g.stretch_chi2:
            self.stats.loop_stretch_max = max(self.stats.loop_stretch_max, rise)
            return estimates
        vetoed, restored = self._book.withdraw_batch(self._loop_sigmas())
        self.stats.loop_withdrawn -= restored
        self.stats.loop_withdrawn_stretch += vetoed
        self.stats.loop_rejected_inconsistent += vetoed
        self.stats.loop_closures = len(self._book.held)
        self._last_closure_path_m = self._batch_closure_path_m
        return self.graph.optimize(extra_iterations=CLOSURE_ITERATIONS)

    def _loop_sigmas(self) -> Sigmas:
        g = self.config.graph
        cell = self.config.cell_size_m
        return Sigmas(g.loop_sigma_m + cell, g.loop_sigma_m + cell, g.loop_sigma_rad)

    def _odom_sigmas(self, a: Keyframe, b: Keyframe) -> Sigmas:
        return self._motion_sigmas(b.local.relative_to(a.local))

    def _motion_sigmas(self, delta: Pose2D) -> Sigmas:
        """Sigmas of a front-end constraint for the relative motion `delta`."""
        g = self.config.graph
        distance = math.hypot(delta.x, delta.y)
        xy = g.odom_sigma_m + g.odom_sigma_per_m * distance
        th = g.odom_sigma_rad + g.odom_sigma_rad_per_rad * abs(delta.theta)
        return Sigmas(xy, xy, th + 0.01 * distance)

    def _apply(self, estimates: dict[int, Pose2D]) -> None:
        shift = 0.0
        for kf in self.keyframes:
            new = estimates[kf.node]
            shift = max(shift, math.hypot(new.x - kf.pose.x, new.y - kf.pose.y))
            kf.pose = new
        self._xy = np.array([[kf.pose.x, kf.pose.y] for kf in self.keyframes])
        if shift > self.config.graph.rerender_shift_cells * self.config.cell_size_m:
            self._map_dirty = True

    def _try_loop(self, kf: Keyframe) -> bool:
        """Look for, verify and (once consistent) add a loop closure at keyframe `kf`.

        The candidate radius and the search window grow with the path since the last accepted
        closure (`loop_search`). A verified closure that moves the estimate by more than
        `loop_confirm_m` is held (`ClosureGate`) until a closure at a later keyframe agrees
        with it; one that disagrees, or none within `loop_confirm_keyframes`, rejects it.
        """
        g = self.config.graph
        count = len(self.keyframes) - 1
        if count <= 0 or g.loop_radius_m <= 0:
            return False
        since = kf.path_m - self._last_closure_path_m
        radius, window = loop_search(g, since)
        xy, path = self._xy[:count], self._path[:count]
        distance = np.hypot(xy[:, 0] - kf.pose.x, xy[:, 1] - kf.pose.y)
        travelled = kf.path_m - path
        # A loop is a return after a detour: along a straight corridor the path back to an
        # earlier keyframe is about as long as the distance to it, and a match there only
        # tells how much of the corridor overlaps (nothing along it).
        eligible = (
            (travelled >= g.loop_min_path_m)
            & (travelled >= g.loop_min_detour * distance)
            & (distance <= radius)
        )
        self.stats.loop_rejected_inconsistent += self._gate.expire(kf.node)
        if not eligible.any():
            return False
        candidate = self.keyframes[int(np.argmin(np.where(eligible, distance, np.inf)))]
        key = self._chain_key(candidate)
        # The hypothesis in the candidate's frame: the same one asked again (the same chain,
        # nearly the same place and heading, the drift not grown) gets the same answer.
        asked = kf.pose.relative_to(candidate.pose)
        held = self._rejected.node(key)
        if held is not None and self._rejected.repeats(
            key, self.keyframes[held].pose, kf.pose, window.xy_m
        ):
            self.stats.loop_skipped_repeat += 1
            return False
        loop_map = self._loop_target(kf.path_m, candidate)
        # The rendered map may lag the graph by a rigid move: search in its frame.
        rendered = loop_map.poses[candidate.node]
        start = rendered.compose(asked)
        self.stats.loop_candidates += 1
        fitted, verdict = self._verify(loop_map.map, kf.hits, start, window)
        if verdict == "poor":
            self.stats.loop_rejected_ratio += 1
        elif verdict == "ambiguous":
            self.stats.loop_rejected_ambiguous += 1
        if fitted is None:
            self._rejected.note(key, candidate.node, asked, window.xy_m)
            return False
        measured = Pose2D(fitted.x_m, fitted.y_m, fitted.theta_rad, kf.local.t)
        relative = measured.relative_to(rendered)
        # The correction: how the closure would move the current estimate (map frame).
        corrected = candidate.pose.compose(relative)
        closure = Closure(candidate.node, kf.node, relative, corrected.compose(kf.pose.inverse()))
        accepted, rejected = self._gate.offer(closure)
        self.stats.loop_rejected_inconsistent += rejected
        if not accepted:
            return False
        if not self._add_closures(accepted):
            return False
        self._batch_closure_path_m = self._last_closure_path_m
        self._last_closure_path_m = kf.path_m
        # The graph moved: old answers were given about other estimates.
        self._rejected.clear()
        return True

    def _add_closures(self, closures: list[Closure]) -> bool:
        """Put closures in the graph, through the pairwise consistency test unless it is off;
        True if the graph changed."""
        batch = self._book.add(closures, self._local_xyt, self._path, self._loop_sigmas())
        self.stats.loop_rejected_inconsistent += batch.rejected
        self.stats.loop_withdrawn += batch.withdrawn
        self.stats.loop_closures = len(self._book.held)
        return batch.changed

    def closures(self) -> list[Closure]:
        """The loop closures the graph holds, in the order they were found."""
        return self._book.held_closures()

    def _chain_key(self, candidate: Keyframe) -> tuple[int, int]:
        half = max(1, self.config.graph.loop_map_keyframes // 2)
        return (candidate.node // half, 0)

    def _verify(
        self, target: TiledMap, hits: tuple[np.ndarray, np.ndarray], start: Pose2D, window: Window
    ) -> tuple[Match | None, LoopVerdict]:
        """`verify_loop` with the configuration's ambiguity distance at least the width of
        the wall profile the map is drawn with (the score is smooth over it: two fits are told
        apart only beyond it)."""
        hole_m = self.config.hole_width_mm / 1000.0
        graph = self.config.graph
        if hole_m > graph.loop_ambiguity_m:
            graph = dataclasses.replace(graph, loop_ambiguity_m=hole_m)
        return verify_loop(target, hits, (start.x, start.y, start.theta), window, graph)

    def _prune(self, prepared: PreparedScan) -> bool:
        """Whether the scan due to become a keyframe stays out of the graph
        (`GraphConfig.prune_keyframes`): an existing keyframe lies within `prune_distance_m`
        and `prune_angle_rad` of its estimate and either it is the anchor (nothing to add) or
        the scan, matched to the map around that old keyframe, is merged into it."""
        g = self.config.graph
        anchor = self._anchor
        if anchor is None or self.stats.last_match_ratio < self.config.poor_match_ratio:
            return False
        pose = self._global_of(self._local)
        distance = np.hypot(self._xy[:, 0] - pose.x, self._xy[:, 1] - pose.y)
        near = np.flatnonzero(distance <= g.prune_distance_m)
        if near.size == 0:
            return False
        turned = np.array(
            [abs(math.remainder(self.keyframes[i].pose.theta - pose.theta, math.tau)) for i in near]
        )
        near = near[turned <= g.prune_angle_rad]
        if anchor.node in near:
            # Standing (or turned back) on the spot: the keyframe the front end follows is
            # this view already; a scan that moved within a merge's correction adds nothing.
            moved = self._local.relative_to(self._anchor_local)
            if (
                math.hypot(moved.x, moved.y) <= g.prune_max_correction_m
                and abs(moved.theta) <= g.prune_max_correction_rad
            ):
                self.stats.keyframes_pruned += 1
                return True
            return False
        old = near[self._path_m - self._path[near] >= g.loop_min_path_m]
        if old.size == 0 or near.size < g.prune_views:
            return False
        since = self._path_m - max(self._last_closure_path_m, self._last_merge_path_m)
        _, window = loop_search(g, since)
        if window.xy_m > g.prune_max_drift_m:
            return False
        candidate = self.keyframes[int(old[np.argmin(distance[old])])]
        loop_map = self._loop_target(self._path_m, candidate)
        rendered = loop_map.poses[candidate.node]
        start = rendered.compose(pose.relative_to(candidate.pose))
        hits = (prepared.end_x[prepared.is_hit], prepared.end_y[prepared.is_hit])
        fitted, _ = self._verify(loop_map.map, hits, start, window)
        if fitted is None:
            return False
        measured = Pose2D(fitted.x_m, fitted.y_m, fitted.theta_rad)
        relative = measured.relative_to(rendered)  # the scan in the old keyframe's frame
        # A merge is for a robot that knows where it is: a larger correction is a loop
        # closure's to make (checked against the others), from a keyframe made as usual.
        moved = pose.relative_to(candidate.pose).relative_to(relative)
        if (
            math.hypot(moved.x, moved.y) > g.prune_max_correction_m
            or abs(math.remainder(moved.theta, math.tau)) > g.prune_max_correction_rad
        ):
            return False
        if candidate.node != anchor.node:
            front = self._local.relative_to(self._anchor_local)  # the scan in the anchor's
            between = front.compose(relative.inverse())
            a, b = self._motion_sigmas(front), self._loop_sigmas()
            sigmas = Sigmas(
                math.hypot(a.x_m, b.x_m),
                math.hypot(a.y_m, b.y_m),
                math.hypot(a.theta_rad, b.theta_rad),
            )
            self.graph.add_constraint(anchor.node, candidate.node, between, sigmas, robust=True)
            self._add_edge(anchor.node, candidate.node, between, sigmas)
            self._apply(self.graph.optimize())
        back = self._local.compose(relative.inverse())
        self._anchor = candidate
        self._anchor_local = Pose2D(back.x, back.y, back.theta, self._local.t)
        self._last_merge_path_m = self._path_m
        self.stats.keyframes_merged += 1
        return True

    def _loop_target(self, path_m: float, candidate: Keyframe) -> _LoopMap:
        """A map of the chain of old keyframes around `candidate`, at their optimised poses.

        A chain (consecutive keyframes, `loop_map_keyframes` of them centred on a multiple of
        half that) is consistent in itself; keyframes that are merely near in space may come
        from a later pass that has not been closed yet, and mixing the two would double the
        walls. Chains are kept a few at a time and rendered afresh only if their keyframes
        moved relative to each other (a rigid move leaves the map valid in its own frame,
        which the caller searches in).
        """
        g = self.config.graph
        half = max(1, g.loop_map_keyframes // 2)
        key = self._chain_key(candidate)
        first = max(0, key[0] * half - half // 2)
        last = min(len(self.keyframes) - 1, first + 2 * half)
        radius = g.loop_map_radius_m
        chain = [
            other
            for other in self.keyframes[first : last + 1]
            if path_m - other.path_m >= g.loop_min_path_m
            and math.hypot(other.pose.x - candidate.pose.x, other.pose.y - candidate.pose.y)
            <= radius
        ]
        cached = self._loop_maps.pop(key, None)
        if cached is not None and not self._still_rigid(cached):
            cached = None
        if cached is None:
            cached = _LoopMap({}, TiledMap(self.config.cell_size_m))
        for other in chain:
            if other.node not in cached.poses:
                self._render(cached.map, other)
                cached.poses[other.node] = other.pose
        if candidate.node not in cached.poses:
            self._render(cached.map, candidate)
            cached.poses[candidate.node] = candidate.pose
        self._loop_maps[key] = cached
        while len(self._loop_maps) > LOOP_MAPS_KEPT:
            self._loop_maps.pop(next(iter(self._loop_maps)))
        return cached

    def _still_rigid(self, cached: _LoopMap) -> bool:
        """True if the keyframes of `cached` kept their poses relative to each other since
        they were rendered."""
        limit = self.config.graph.rerender_shift_cells * self.config.cell_size_m
        nodes = list(cached.poses)
        if not nodes:
            return True
        anchor = self.keyframes[nodes[0]]
        then = cached.poses[nodes[0]]
        for node in nodes[1:]:
            now_rel = self.keyframes[node].pose.relative_to(anchor.pose)
            then_rel = cached.poses[node].relative_to(then)
            if math.hypot(now_rel.x - then_rel.x, now_rel.y - then_rel.y) > limit:
                return False
            if abs(math.remainder(now_rel.theta - then_rel.theta, math.tau)) > 0.002:
                return False
        return True

    # --- rendering --------------------------------------------------------------------------

    def _render(self, target: TiledMap, kf: Keyframe) -> None:
        ox, oy, ex, ey, is_hit = kf.rays
        wox, woy = _compose_arrays(kf.pose, ox.astype(np.float64), oy.astype(np.float64))
        wex, wey = _compose_arrays(kf.pose, ex.astype(np.float64), ey.astype(np.float64))
        c = self.config
        quality = c.graph.render_quality
        target.insert_rays(
            wox,
            woy,
            wex,
            wey,
            is_hit,
            hole_width_m=c.hole_width_mm / 1000.0,
            quality=quality,
            free_quality=int(quality * c.no_return_quality_factor),
        )

    def _render_all(self) -> None:
        self.map.clear()
        for kf in self.keyframes:
            self._render(self.map, kf)
        self._rendered_nodes = len(self.keyframes)
        self._map_dirty = False
        self.stats.renders += 1


LoopVerdict = Literal["accepted", "poor", "ambiguous"]


def loop_search(config: GraphConfig, since_m: float) -> tuple[float, Window]:
    """Candidate radius (m) and verification window of a loop search after `since_m` metres
    of path since the last accepted closure.

    The drift that may have built up since grows with that path (`loop_window_m` plus
    `loop_window_per_m` per metre, up to `loop_max_window_m`): the window covers it, and
    candidates are looked for at least that far (and at least `loop_radius_m`) from the
    estimate, so that a return after metres of drift still finds the place it came back to.
    """
    drift = min(config.loop_max_window_m, config.loop_window_m + config.loop_window_per_m * since_m)
    heading = min(
        config.loop_max_window_rad,
        config.loop_window_rad + config.loop_window_rad_per_m * since_m,
    )
    return max(config.loop_radius_m, drift), Window(drift, heading)


@dataclass(frozen=True)
class BatchChange:
    """What `ClosureBook.add` did to the graph.

    Attributes:
        changed: Closures went in or out.
        rejected: Closures offered that the consistency test left out.
        withdrawn: Closures taken out again (a larger consistent set disagreed).
    """

    changed: bool
    rejected: int
    withdrawn: int


@dataclass(frozen=True)
class _Offer:
    """One closure of the last batch: the test's decision (None without it), the ids it put in
    and took out of the graph, and its own id."""

    decision: Decision | None
    added: list[int]
    removed: list[int]
    ident: int


class ClosureBook:
    """The loop closures a pose graph holds: every closure offered (its id is its place in
    `offered`), put in through the pairwise consistency test when there is one, and the last
    batch's changes, so that a batch can be withdrawn again (the chain-stretch check)."""

    def __init__(self, graph: PoseGraph, consistency: ConsistentClosures | None) -> None:
        self.graph = graph
        self.consistency = consistency
        self.offered: list[Closure] = []
        self.held: set[int] = set()  # ids of those the graph holds
        self._batch: list[_Offer] = []

    def add(
        self, closures: list[Closure], local_xyt: npt.NDArray[np.float64],
        path_m: npt.NDArray[np.float64], sigmas: Sigmas,
    ) -> BatchChange:  # fmt: skip
        """Offer `closures` (keyframe local poses `local_xyt`, path at each `path_m`)."""
        self._batch = []
        changed, rejected, withdrawn = False, 0, 0
        for closure in closures:
            ident = len(self.offered)
            self.offered.append(closure)
            decision: Decision | None = None
            if self.consistency is not None:
                r = closure.relative
                z = np.array([r.x, r.y, r.theta])
                decision = self.consistency.offer(
                    closure.old_node, closure.new_node, z, local_xyt, path_m
                )
                added, removed = decision.added, decision.removed
                rejected += int(decision.rejected)
            else:
                added, removed = [ident], []
            self._batch.append(_Offer(decision, added, removed, ident))
            self._take_out(removed)
            self._put_in(added, sigmas)
            withdrawn += len(removed)
            changed = changed or bool(added or removed)
        return BatchChange(changed, rejected, withdrawn)

    def withdraw_batch(self, sigmas: Sigmas) -> tuple[int, int]:
        """Undo the last batch: what it put in goes out (its own closures vetoed for good),
        what it took out comes back. Returns (closures vetoed, closures put back)."""
        vetoed = restored = 0
        for offer in reversed(self._batch):
            self._take_out(offer.added)
            self._put_in(offer.removed, sigmas)
            restored += len(offer.removed)
            own = [k for k in offer.added if k >= offer.ident]
            if offer.decision is not None and self.consistency is not None:
                self.consistency.withdraw(offer.decision, own)
            vetoed += len(own)
        self._batch = []
        return vetoed, restored

    def held_closures(self) -> list[Closure]:
        """The closures the graph holds, in the order they were offered."""
        return [self.offered[i] for i in sorted(self.held)]

    def _put_in(self, ids: list[int], sigmas: Sigmas) -> None:
        for k in ids:
            c = self.offered[k]
            self.graph.add_constraint(
                c.old_node, c.new_node, c.relative, sigmas, robust=True, key=k
            )
            self.held.add(k)

    def _take_out(self, ids: list[int]) -> None:
        for k in ids:
            self.graph.remove_constraint(k)
            self.held.discard(k)


class RejectedSearches:
    """Loop searches rejected since the last accepted closure, so as not to ask the same
    question twice (the cost of a wide search is paid once per place, not once per keyframe).

    A search of a chain of old keyframes (`key`) that was rejected (poor or ambiguous) is not
    repeated for a keyframe within `loop_retry_m` and `loop_retry_rad` of the rejected one,
    both seen from the candidate then (at its current pose), unless the window grew by more
    than `loop_retry_m` since (the drift grew). Cleared when a closure moves the graph.
    """

    def __init__(self, config: GraphConfig) -> None:
        self.config = config
        self._held: dict[tuple[int, int], tuple[int, Pose2D, float]] = {}

    def note(self, key: tuple[int, int], node: int, asked: Pose2D, window_m: float) -> None:
        """A search of chain `key` for a keyframe at `asked` (in candidate `node`'s frame)
        over a `window_m` window was rejected."""
        if self.config.loop_retry_m > 0:
            self._held[key] = (node, asked, window_m)

    def node(self, key: tuple[int, int]) -> int | None:
        """The candidate of the rejected search of chain `key`, if one is held."""
        held = self._held.get(key)
        return None if held is None else held[0]

    def repeats(
        self, key: tuple[int, int], candidate: Pose2D, pose: Pose2D, window_m: float
    ) -> bool:
        """True if searching chain `key` for a keyframe at `pose` (map frame) over `window_m`
        asks again what was rejected; `candidate`: the current pose of `node(key)`."""
        g = self.config
        held = self._held.get(key)
        if g.loop_retry_m <= 0 or held is None:
            return False
        _, then, then_window_m = held
        now = pose.relative_to(candidate)
        return (
            math.hypot(now.x - then.x, now.y - then.y) <= g.loop_retry_m
            and abs(math.remainder(now.theta - then.theta, math.tau)) <= g.loop_retry_rad
            and window_m <= then_window_m + g.loop_retry_m
        )

    def clear(self) -> None:
        self._held.clear()


@dataclass(frozen=True)
class Closure:
    """A verified loop closure.

    Attributes:
        old_node, new_node: The graph nodes it joins.
        relative: The new node's pose in the old one's frame (the constraint).
        correction: The map-frame move it asks of the current estimate (corrected ⊕ estimate⁻¹).
    """

    old_node: int
    new_node: int
    relative: Pose2D
    correction: Pose2D


def _moves(correction: Pose2D) -> float:
    return math.hypot(correction.x, correction.y)


class ClosureGate:
    """Consistency of loop closures with each other and with the odometry, before they move
    the graph (a light form of pairwise consistency, Mangelson et al. 2018).

    A closure whose correction is within `loop_confirm_m` of the estimate agrees with the
    odometry and passes at once. A larger one is held: it passes, with the closure that
    confirms it, when a closure at a later keyframe asks for the same correction (within
    `loop_consistency_m` and `loop_consistency_rad`); one that asks for another correction
    rejects it (the later one is held in its place); so does no confirmation within
    `loop_confirm_keyframes` keyframes. A wrong closure that looks right (a place like
    another) is thus one closure at most, and never moves the graph alone.
    """

    def __init__(self, config: GraphConfig) -> None:
        self.config = config
        self.pending: Closure | None = None

    def offer(self, closure: Closure) -> tuple[list[Closure], int]:
        """The closures to add now, and how many held ones were rejected (the search window
        already bounds a correction by the drift since the last closure)."""
        g = self.config
        if self.pending is None:
            if _moves(closure.correction) <= g.loop_confirm_m:
                return [closure], 0
            self.pending = closure
            return [], 0
        held = self.pending
        gap = closure.correction.relative_to(held.correction)
        agree = (
            math.hypot(gap.x, gap.y) <= g.loop_consistency_m
            and abs(math.remainder(gap.theta, math.tau)) <= g.loop_consistency_rad
        )
        if agree:
            self.pending = None
            return [held, closure], 0
        if _moves(closure.correction) <= g.loop_confirm_m:
            # The new one agrees with the odometry, the held one with nothing.
            self.pending = None
            return [closure], 1
        self.pending = closure
        return [], 1

    def expire(self, node: int) -> int:
        """Drop a held closure no later one confirmed within `loop_confirm_keyframes` of
        `node`; how many were dropped (0 or 1)."""
        held = self.pending
        if held is not None and node - held.new_node > self.config.loop_confirm_keyframes:
            self.pending = None
            return 1
        return 0


def verify_loop(
    target: TiledMap,
    hits: tuple[np.ndarray, np.ndarray],
    start: tuple[float, float, float],
    window: Window,
    config: GraphConfig,
) -> tuple[Match | None, LoopVerdict]:
    """Verify a loop-closure candidate: match a keyframe's hits to an old part of the map.

    A branch-and-bound search over `window` around `start` (x, y, theta in the target's frame),
    then a fit. Accepted only if enough hits land on walls (`loop_min_hit_ratio`), the fit is
    good (`loop_max_score`) and no pose farther than `loop_ambiguity_m` scores within
    `loop_min_ambiguity` of the best: a scan that fits two places (two identical corridors,
    a featureless hall) says nothing about which one it is in.

    Returns:
        (the fitted match, "accepted") or (None, why it was rejected).
    """
    hx, hy = hits
    cell = target.cell_size_m
    size = cell
    tx, ty = thin_hits(hx, hy, size)
    while tx.size > config.max_thin_hits:
        size *= 1.5
        tx, ty = thin_hits(hx, hy, size)
    coarse = search(
        target,
        tx,
        ty,
        start,
        window,
        ambiguity_m=config.loop_ambiguity_m,
        refine=False,
        occupied_threshold=OCCUPIED_BELIEF,
        prior_at_edge=config.loop_window_prior,
        max_grid_score=config.loop_max_grid_score,
    )
    # Nothing under the bound (or too near it for the ambiguity test to be exact): no pose
    # of the window can pass; the fine fit is not made.
    if coarse.grid_score is not None and (
        coarse.grid_score > config.loop_max_grid_score - config.loop_min_ambiguity
    ):
        return None, "poor"
    fitted = search(
        target,
        hx,
        hy,
        (coarse.x_m, coarse.y_m, coarse.theta_rad),
        Window(0.0, 0.0),
        occupied_threshold=OCCUPIED_BELIEF,
        refine_reach_m=GRID_REFINE_CELLS * cell,
    )
    if coarse.ambiguity is not None and coarse.ambiguity < config.loop_min_ambiguity:
        return None, "ambiguous"
    if fitted.hit_ratio < config.loop_min_hit_ratio or fitted.score > config.loop_max_score:
        return None, "poor"
    if _aliased_beyond(target, (tx, ty), start, window, coarse, config):
        return None, "ambiguous"
    return fitted, "accepted"


def _aliased_beyond(
    target: TiledMap,
    thinned: tuple[np.ndarray, np.ndarray],
    start: tuple[float, float, float],
    window: Window,
    coarse: Match,
    config: GraphConfig,
) -> bool:
    """Whether another pose fits nearly as well as the one found, looked for over
    `loop_ambiguity_reach` times the window (up to `loop_max_window_m`).

    The window covers the drift the model expects; where the real drift is larger, the true
    place may lie just outside it while a place like it (the same doors one period along a
    corridor) lies inside, alone: the search would take it, and the closures after it agree
    with it (a consistent group of wrong closures). Looking as far again finds the true place
    beside the alias: ambiguous. Only poses within `loop_min_ambiguity` of the best are looked
    for (the score bound prunes the rest), with the slight prior towards the estimate set at
    the wider window's edge. Not for a window narrower than the ambiguity distance: two fits
    it could tell apart do not fit in it, and the look beyond would ask another question.
    """
    if coarse.grid_score is None or not math.isfinite(coarse.grid_score):
        return False
    reach_m = min(
        max(window.xy_m, config.loop_max_window_m), config.loop_ambiguity_reach * window.xy_m
    )
    if reach_m <= window.xy_m + target.cell_size_m or window.xy_m < config.loop_ambiguity_m:
        return False
    probe = search(
        target,
        thinned[0],
        thinned[1],
        start,
        Window(reach_m, window.theta_rad),
        ambiguity_m=config.loop_ambiguity_m,
        refine=False,
        occupied_threshold=OCCUPIED_BELIEF,
        prior_at_edge=config.loop_window_prior,
        max_grid_score=coarse.grid_score + config.loop_min_ambiguity,
    )
    if probe.grid_score is None or not math.isfinite(probe.grid_score):
        return False
    elsewhere = math.hypot(probe.x_m - coarse.x_m, probe.y_m - coarse.y_m) > config.loop_ambiguity_m
    return elsewhere or (
        probe.ambiguity is not None and probe.ambiguity < config.loop_min_ambiguity
    )


def motion_model_config(config: GraphConfig) -> MotionModelConfig:
    """The motion model's settings from the graph method's."""
    return MotionModelConfig(
        residual_scans=config.motion_model_residual_scans,
        gain=config.motion_model_gain,
        margin_m=config.motion_model_window_m,
        margin_rad=config.motion_model_window_rad,
        max_m=config.motion_model_max_m,
        max_rad=config.motion_model_max_rad,
    )


def _tiled_from_grid(grid: OccupancyGrid) -> TiledMap:
    """A loaded MBot grid as a tiled CoreSLAM map (its origin snapped to whole cells)."""
    target = TiledMap(grid.cell_size_m)
    values = np.clip(
        np.rint(UNKNOWN - grid.cells.astype(np.float64) * (UNKNOWN / 127.0)), 0, FREE
    ).astype(np.uint16)
    ix0 = round(grid.origin_x_m / grid.cell_size_m)
    iy0 = round(grid.origin_y_m / grid.cell_size_m)
    target.write_dense(ix0, iy0, values)
    return target
