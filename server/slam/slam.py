"""`CoreSlam`: CoreSLAM / tinySLAM with RMHC search, in four modes.

Per scan: predict the pose from wheel odometry, de-skew the beams, search the pose whose hits
best fit the map (RMHC), then blend the scan into the map at that pose. Modes:
`full_slam` (search + map update), `mapping_only` (pose from odometry, map updated),
`localization_only` (search on a fixed, usually loaded map), `action_only` (odometry only).

Bad input never raises: repeated or out-of-order scans, scans with too few usable beams and
odometry jumps are counted in `SlamStats` and SLAM goes on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from botlab.types import LidarScan, OccupancyGrid, Pose2D, wrap_angle
from server.slam.config import SlamConfig, SlamMode
from server.slam.grid import OCCUPIED_BELIEF, CoreMap, map_update, occupied_fraction
from server.slam.rmhc import new_rng_state, rmhc_search
from server.slam.scan import BodyTwist, PreparedScan, odometry_step, prepare_scan

POOR_MATCHES_BEFORE_FORCED_UPDATE = 5
"""After this many poor matches in a row the map is updated anyway (new ground, not a jump)."""
CLOCK_RESTART_S = 10.0
"""A scan this much older than the last one means the sender's clock restarted (not stale)."""
RELATIVE_POOR_MATCH = 0.5
"""A match whose hit ratio falls below this fraction of the recent average is poor."""
RETRY_SIGMA_FACTOR = 3.0
"""A poor match is searched again with sigmas, iterations and bounds this much wider."""
RELOCALIZE_AFTER = 2
"""After this many poor matches in a row, search a grid of starts (the robot was moved)."""
RELOCALIZE_HEADING_STEP_DEG = 30.0
RELOCALIZE_ITERATIONS = 100


@dataclass
class SlamStats:
    """Counters of what `CoreSlam.update` saw.

    Attributes:
        scans: Scans given to `update`.
        processed: Scans that changed the pose estimate.
        stale: Scans dropped because their time was not after the last one.
        sparse: Scans with fewer than `min_hits` usable hits (pose from odometry only).
        dropped_beams: Beams dropped (NaN, out of range, untraced no-return).
        odometry_jumps: Odometry steps too long to be real motion (ignored).
        poor_matches: Matches with too few hits on believed obstacles.
        evaluated_poses: Poses scored by the search in all.
        clock_restarts: Times the scan clock jumped far back (a restarted bot or log).
        relocalizations: Grid searches after repeated poor matches.
        last_match_ratio: Fraction of the last matched scan's hits on believed obstacles.
    """

    scans: int = 0
    processed: int = 0
    stale: int = 0
    sparse: int = 0
    dropped_beams: int = 0
    odometry_jumps: int = 0
    poor_matches: int = 0
    evaluated_poses: int = 0
    clock_restarts: int = 0
    relocalizations: int = 0
    last_match_ratio: float = 0.0


class CoreSlam:
    """CoreSLAM with random-mutation hill climbing.

    Args:
        config: Map, search and sensor parameters.
        mode: What `update` does (see the module docstring).
        initial_pose: Pose at the first scan in the map frame; None takes the first odometry
            pose, mapped by `odom_origin`.
        odom_origin: Map-frame pose of the odometry frame's origin (for the fake bot: the
            world's start pose); None is the identity (the map frame is the odometry frame).
    """

    def __init__(
        self,
        config: SlamConfig | None = None,
        *,
        mode: SlamMode = "full_slam",
        initial_pose: Pose2D | None = None,
        odom_origin: Pose2D | None = None,
    ) -> None:
        self.config = config or SlamConfig()
        self.odom_origin = odom_origin or Pose2D()
        self.mode: SlamMode = mode
        self._rng = new_rng_state(self.config.seed)
        self.map = self._blank_map()
        self.stats = SlamStats()
        self._initial_pose = initial_pose
        self.pose: Pose2D = initial_pose or Pose2D()
        self._started = False
        self._last_t = -math.inf
        self._last_odom: Pose2D | None = None
        self._poor_in_a_row = 0
        self._ratio_average: float | None = None
        self._map_empty = True

    def _blank_map(self) -> CoreMap:
        c = self.config
        return CoreMap.blank(
            c.map_size_pixels, c.map_size_meters, c.map_center_x_m, c.map_center_y_m
        )

    def reset(
        self,
        *,
        mode: SlamMode | None = None,
        grid: OccupancyGrid | None = None,
        pose: Pose2D | None = None,
        retain_pose: bool = True,
    ) -> None:
        """Start again: a blank map (or `grid`), a new mode, the pose kept unless told.

        Args:
            mode: The new mode; None keeps the current one.
            grid: A map to localize on (e.g. loaded from a file); None starts blank.
            pose: The pose to restart from; None keeps the current estimate (or, without
                `retain_pose`, the initial pose / the next odometry pose).
            retain_pose: Keep the current pose estimate.
        """
        if mode is not None:
            self.mode = mode
        self.map = CoreMap.from_occupancy_grid(grid) if grid is not None else self._blank_map()
        self._map_empty = grid is None
        self._poor_in_a_row = 0
        self._ratio_average = None
        self._last_t = -math.inf
        self._last_odom = None
        if pose is not None:
            self.pose = pose
            self._started = True
        elif not retain_pose:
            self.pose = self._initial_pose or Pose2D()
            self._started = False

    @property
    def cell_size_m(self) -> float:
        """Side of one map cell, m."""
        return self.map.cell_size_m

    def load_grid(self, grid: OccupancyGrid) -> None:
        """Replace the map by `grid` (MBot int8 convention), keeping mode and pose."""
        self.reset(grid=grid)

    def occupancy_grid(self, t_s: float | None = None, factor: int = 1) -> OccupancyGrid:
        """The map in the MBot int8 log-odds convention (-127 free … +127 occupied, 0 unknown).

        Args:
            t_s: Time stamp, s (default: the last scan's).
            factor: Cells merged per side for a coarser copy (see `CoreMap.to_occupancy_grid`).
        """
        return self.map.to_occupancy_grid(self.pose.t if t_s is None else t_s, factor)

    def map_bytes(self) -> bytes:
        """The map as BreezySLAM's 8-bit bytes (0 obstacle … 255 free), row 0 first."""
        return self.map.to_bytes()

    def update(
        self, scan: LidarScan, odom_pose: Pose2D | None = None, twist: BodyTwist | None = None
    ) -> Pose2D:
        """Process one scan and return the pose estimate at `scan.t`.

        Args:
            scan: The scan (ranges m, thetas rad, per-beam times s).
            odom_pose: Wheel-odometry pose at `scan.t` (any fixed frame); None means no motion.
            twist: Body twist during the sweep for de-skewing; None derives it from odometry.

        Returns:
            The pose of the robot at `scan.t` in the map frame.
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
        if odom_pose is not None and not _finite_pose(odom_pose):
            odom_pose = None
        predicted, motion = self._predict(scan.t, odom_pose)
        if twist is None:
            twist = motion
        prepared = prepare_scan(scan, self.config, twist)
        self.stats.dropped_beams += prepared.dropped
        self._last_t = scan.t
        pose = self._estimate(predicted, prepared)
        self.pose = Pose2D(pose.x, pose.y, pose.theta, scan.t)
        self.stats.processed += 1
        return self.pose

    def _predict(self, t_s: float, odom: Pose2D | None) -> tuple[Pose2D, BodyTwist | None]:
        """Pose predicted by odometry, and the body twist since the last scan."""
        if not self._started:
            self._started = True
            if self._initial_pose is None and odom is not None:
                start = self.odom_origin.compose(odom)
                self.pose = Pose2D(start.x, start.y, start.theta, t_s)
            self._last_odom = odom
            return Pose2D(self.pose.x, self.pose.y, self.pose.theta, t_s), None
        # The pose estimate stays paired with the odometry it was predicted from: a scan
        # without odometry breaks the pairing (no motion is predicted across it, none twice).
        last, self._last_odom = self._last_odom, odom
        predicted, twist, jumped = odometry_step(self.pose, last, odom, t_s, self.config)
        self.stats.odometry_jumps += int(jumped)
        return predicted, twist

    def _estimate(self, predicted: Pose2D, prepared: PreparedScan) -> Pose2D:
        """Search (if the mode says so) and update the map (if the mode says so)."""
        if self.mode == "action_only":
            return predicted
        if prepared.hit_count < self.config.min_hits:
            self.stats.sparse += 1
            return predicted
        searching = self.mode in ("full_slam", "localization_only") and not self._map_empty
        pose, good = self._search(predicted, prepared) if searching else (predicted, True)
        if self.mode in ("full_slam", "mapping_only") and (
            good or self._poor_in_a_row >= POOR_MATCHES_BEFORE_FORCED_UPDATE
        ):
            first = self._map_empty
            for _ in range(self.config.first_scan_weight if first else 1):
                self._integrate(pose, prepared)
        return pose

    def _search(self, predicted: Pose2D, prepared: PreparedScan) -> tuple[Pose2D, bool]:
        """RMHC from the prediction; a poor result is searched again with wider sigmas.

        A match is poor when its hit ratio is below `poor_match_ratio`, or below half the
        recent average (a sudden drop: the robot was moved, or the scan is corrupt).
        """
        c = self.config
        hits_x, hits_y = self._hits_px(prepared)
        pose, score = self._rmhc(predicted, hits_x, hits_y, 1.0)
        ratio = self._match_ratio(pose, hits_x, hits_y)
        threshold = max(c.poor_match_ratio, RELATIVE_POOR_MATCH * (self._ratio_average or 0.0))
        if ratio < threshold:
            retry, retry_score = self._rmhc(predicted, hits_x, hits_y, RETRY_SIGMA_FACTOR)
            if retry_score < score:
                pose, score = retry, retry_score
                ratio = self._match_ratio(pose, hits_x, hits_y)
        relocalize = c.relocalize_radius_m > 0 and self._poor_in_a_row + 1 >= RELOCALIZE_AFTER
        if ratio < threshold and relocalize:
            found, _ = self._relocalize(predicted, hits_x, hits_y)
            found_ratio = self._match_ratio(found, hits_x, hits_y)
            if found_ratio > ratio:
                pose, ratio = found, found_ratio
        self.stats.last_match_ratio = ratio
        good = ratio >= threshold
        if good or self._poor_in_a_row >= POOR_MATCHES_BEFORE_FORCED_UPDATE:
            average = self._ratio_average
            self._ratio_average = ratio if average is None else 0.9 * average + 0.1 * ratio
        if good:
            self._poor_in_a_row = 0
        else:
            self.stats.poor_matches += 1
            self._poor_in_a_row += 1
        return pose, good

    def _hits_px(self, prepared: PreparedScan) -> tuple[np.ndarray, np.ndarray]:
        inv = 1.0 / self.map.cell_size_m
        mask = prepared.is_hit
        return (
            np.ascontiguousarray(prepared.end_x[mask] * inv),
            np.ascontiguousarray(prepared.end_y[mask] * inv),
        )

    def _rmhc(
        self, start: Pose2D, hits_x: np.ndarray, hits_y: np.ndarray, widen: float
    ) -> tuple[Pose2D, float]:
        """The configured search, its sigmas, iterations and bounds scaled by `widen`."""
        c = self.config
        return self._rmhc_with(
            start,
            hits_x,
            hits_y,
            sigma_xy_m=widen * c.sigma_xy_mm / 1000.0,
            sigma_theta_rad=widen * math.radians(c.sigma_theta_deg),
            max_iter=int(widen * c.max_search_iter),
            max_shift_m=widen * c.max_correction_m,
            max_turn_rad=widen * c.max_correction_rad,
        )

    def _rmhc_with(
        self,
        start: Pose2D,
        hits_x: np.ndarray,
        hits_y: np.ndarray,
        *,
        sigma_xy_m: float,
        sigma_theta_rad: float,
        max_iter: int,
        max_shift_m: float,
        max_turn_rad: float,
    ) -> tuple[Pose2D, float]:
        c, m = self.config, self.map
        inv = 1.0 / m.cell_size_m
        x_px, y_px, theta, score, evaluated = rmhc_search(
            m.values,
            hits_x,
            hits_y,
            *m.to_pixels(start.x, start.y),
            start.theta,
            sigma_xy_m * inv,
            sigma_theta_rad,
            max_iter,
            max(1, min(c.halve_after, max_iter // 3)),
            self._rng,
            c.bilinear_score,
            c.odometry_prior,
            m.cell_size_m / c.prior_sigma_xy_m,
            1.0 / c.prior_sigma_theta_rad,
            max_shift_m * inv,
            max_turn_rad,
        )
        self.stats.evaluated_poses += evaluated
        pose = Pose2D(
            m.origin_x_m + x_px * m.cell_size_m,
            m.origin_y_m + y_px * m.cell_size_m,
            wrap_angle(theta),
            start.t,
        )
        return pose, float(score)

    def _relocalize(
        self, predicted: Pose2D, hits_x: np.ndarray, hits_y: np.ndarray
    ) -> tuple[Pose2D, float]:
        """Short searches from a grid of starts around the prediction; the best, refined.

        Candidates are ranked by their share of hits on believed obstacles, not by score: the
        score favours hits on unmapped cells over hits on free ones, so a wrong pose that puts
        hits outside the map can score better than the right one.
        """
        radius = self.config.relocalize_radius_m
        step = radius / 2.0
        turn = math.radians(RELOCALIZE_HEADING_STEP_DEG)
        best: tuple[Pose2D, float] | None = None
        best_ratio = -1.0
        offsets = np.arange(-radius, radius + 1e-9, step)
        headings = np.arange(-math.pi, math.pi - 1e-9, turn)
        for dx in offsets:
            for dy in offsets:
                for dth in headings:
                    start = Pose2D(
                        predicted.x + dx, predicted.y + dy, predicted.theta + dth, predicted.t
                    )
                    found = self._rmhc_with(
                        start,
                        hits_x,
                        hits_y,
                        sigma_xy_m=step / 2,
                        sigma_theta_rad=turn / 2,
                        max_iter=RELOCALIZE_ITERATIONS,
                        max_shift_m=step,
                        max_turn_rad=turn,
                    )
                    ratio = self._match_ratio(found[0], hits_x, hits_y)
                    if ratio > best_ratio:
                        best, best_ratio = found, ratio
        assert best is not None
        self.stats.relocalizations += 1
        return self._rmhc(best[0], hits_x, hits_y, 1.0)

    def _match_ratio(self, pose: Pose2D, hits_x: np.ndarray, hits_y: np.ndarray) -> float:
        m = self.map
        return float(
            occupied_fraction(
                m.values,
                hits_x,
                hits_y,
                *m.to_pixels(pose.x, pose.y),
                pose.theta,
                OCCUPIED_BELIEF,
            )
        )

    def _integrate(self, pose: Pose2D, prepared: PreparedScan) -> None:
        """Blend the scan into the map at `pose`."""
        m, c = self.map, self.config
        cos_t, sin_t = math.cos(pose.theta), math.sin(pose.theta)
        inv = 1.0 / m.cell_size_m
        base_x, base_y = m.to_pixels(pose.x, pose.y)

        def to_px(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            return base_x + (cos_t * x - sin_t * y) * inv, base_y + (sin_t * x + cos_t * y) * inv

        ox, oy = to_px(prepared.origin_x, prepared.origin_y)
        ex, ey = to_px(prepared.end_x, prepared.end_y)
        hole_half_px = max(0.5, c.hole_width_mm / 2000.0 * inv)
        free_quality = int(c.map_quality * c.no_return_quality_factor)
        map_update(
            m.values, ox, oy, ex, ey, prepared.is_hit, hole_half_px, c.map_quality, free_quality
        )
        self._map_empty = False


def _finite_pose(pose: Pose2D) -> bool:
    return bool(np.isfinite([pose.x, pose.y, pose.theta]).all())
