"""SLAM parameters: one frozen dataclass with BreezySLAM-compatible defaults.

Parameters that BreezySLAM exposes keep its names and units (`hole_width_mm`, `sigma_theta_deg`)
so that its published settings can be typed in unchanged; everything else is in metres, radians
and seconds.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Literal

from server.slam.consistency import ConsistencyModel

SlamMode = Literal["mapping_only", "action_only", "localization_only", "full_slam"]
SlamMethod = Literal["graph", "rmhc"]
"""`graph`: submaps, loop closure and a pose graph (`graphslam.GraphSlam`, the default);
`rmhc`: the seed's CoreSLAM with random-mutation hill climbing on one fixed map (`CoreSlam`)."""


@dataclass(frozen=True)
class GraphConfig:
    """Front end, loop closure and pose graph of `GraphSlam` (set as `graph.NAME=VALUE`).

    Attributes:
        submap_scans: Scans blended into a submap before the next one starts; the front end
            matches against the older of the two live submaps (N to 2N scans).
        insert_min_move_m: A scan is blended into the submaps only after the robot moved this
            far since the last one blended (or turned `insert_min_turn_rad`), m.
        insert_min_turn_rad: See `insert_min_move_m`, rad.
        still_move_m: While odometry has moved less than this since the last matched scan
            (and turned less than `still_turn_rad`), a scan is not matched: the pose is the
            odometry's (a robot standing still costs next to no CPU, as slam_toolbox's minimum
            travel), m ...
        still_turn_rad: ... rad ...
        still_rematch_s: ... but one scan is matched at least this often, s (a robot moved
            without its wheels turning is found again) ...
        still_after_scans: ... and not before this many scans were matched (the first map is
            built from several scans, as before).
        window_m: Translation window of the front-end search with no motion, m.
        window_per_m: Growth of the window per metre of odometry motion since the last scan.
        window_rad: Heading window with no motion, rad.
        window_rad_per_rad: Growth of the heading window per radian of odometry turn.
        window_rad_per_m: Growth of the heading window per metre of odometry motion, rad/m.
        grid_search_min_m: Below this translation window (and `grid_search_min_rad`) the
            front end only fits (Gauss-Newton from the prediction); above either, a
            branch-and-bound search over the window comes first, m.
        grid_search_min_rad: See `grid_search_min_m`, rad.
        window_prior: Cost of the front end's grid search, per hit and of a free cell's value,
            for moving the pose to the window's edge (quadratic in the distance): where the
            scan does not tell (along a plain corridor) the prediction wins.
        motion_model_window_m: Without odometry the prediction is the last scan's motion
            repeated (constant velocity, `motion.MotionModel`); the front-end window is the
            largest residual (matched against predicted) of the last
            `motion_model_residual_scans` matches times `motion_model_gain`, plus this, m ...
        motion_model_window_rad: ... and plus this in heading, rad ...
        motion_model_residual_scans: ... (see `motion_model_window_m`) ...
        motion_model_gain: ... (see `motion_model_window_m`) ...
        motion_model_max_m: ... at most this (and this, with any heading, before
            `motion_model_residual_scans` residuals are known), m ...
        motion_model_max_rad: ... and this in heading (a corridor matched the wrong way round
            is π off), rad.
        motion_model_wall_lo: Without odometry the front end's grid search scores a cell at
            or below this (of free) as a wall ...
        motion_model_wall_hi: ... at or above this as free, linearly between
            (`matcher.search`'s `wall_band`: a wall seen once counts as one seen often) ...
        motion_model_wall_band_above_m: ... when the window is at least this wide (scans
            far apart, so that much of what a scan sees was seen by one scan before), m.
        motion_model_turn_prior: Without odometry, the cost of the front end's grid search, per
            hit and of a free cell's value, for a heading at the window's edge (quadratic in
            the turn from the prediction; `window_prior` for translation) ...
        motion_model_grid_range_m: Without odometry the front end's grid search uses the hits
            this close (with odometry 12 m or the nearer half): along a corridor only the
            far hits on its end tell how far the robot went, m.
        coarse_above_rad: Without odometry (the motion model's prediction), a front-end
            search over a heading window wider than this is coarse to fine: first a heading
            grid whose step moves a hit `coarse_range_m` away by a cell, over the window ...
        coarse_range_m: ... m, then the fine grid over two coarse steps and at most
            `coarse_fine_window_m` around the coarse result, m.
        coarse_fine_window_m: See `coarse_range_m`, m.
        keyframe_distance_m: A scan becomes a keyframe (a graph node whose scan is kept) after
            this much motion since the last keyframe, m ...
        keyframe_angle_rad: ... or this much turn, rad ...
        keyframe_interval_s: ... or this much time, s.
        loop_radius_m: Keyframes this close to the current estimate (or as far as the loop
            search window reaches, if farther) are loop candidates, m; 0 turns loop closure
            off.
        loop_min_path_m: ... if the path since them is at least this long, m, ...
        loop_min_detour: ... and at least this many times their distance (a return after a
            detour, not the same corridor a few metres back).
        loop_window_m: Translation window of a loop search right after a closure, m ...
        loop_window_per_m: ... growing by this much per metre of path since (the drift that
            may have built up), ...
        loop_max_window_m: ... up to this, m; candidates are looked for as far as the window
            reaches (at least `loop_radius_m`).
        loop_window_rad: Heading window of a loop search right after a closure, rad ...
        loop_window_rad_per_m: ... growing by this much per metre of path since, rad/m ...
        loop_max_window_rad: ... up to this, rad.
        loop_min_hit_ratio: A loop match is accepted only with at least this share of its hits
            on the candidate map's walls ...
        loop_max_score: ... a mean map value under its hits (of free) at most this ...
        loop_min_ambiguity: ... and no pose farther than `loop_ambiguity_m` scoring within this
            of it (two identical corridors: the match is ambiguous and rejected).
        loop_max_grid_score: The loop search's grid looks only for poses whose mean value
            under the thinned hits (of free; never-seen cells as free) is at most this, and
            prunes the others at the coarsest level of the branch and bound it can; a
            candidate whose best is within `loop_min_ambiguity` of it is rejected as poor
            before the fit (the ambiguity test stays exact below); above 1: no bound.
        loop_ambiguity_m: See `loop_min_ambiguity`, m (small: a maze of 0.5 m cells offers
            a second fit one cell away); at least the hole width (the score is smooth over it).
        loop_ambiguity_reach: A closure found is also tested for a pose that fits nearly as
            well (`loop_min_ambiguity`) over this many times the window, up to
            `loop_max_window_m` (the true place just outside a window the drift outgrew,
            an alias inside it); 1: only the window. Not for a window narrower than
            `loop_ambiguity_m` (no two fits it could tell apart fit in it).
        loop_window_prior: Cost of the loop search, per hit and of a free cell's value, for a
            pose at the window's edge (quadratic): of two equal fits the nearer wins.
        loop_confirm_m: A verified closure that moves the estimate by more than this waits
            for a later closure that agrees with it (`ClosureGate`), m ...
        loop_confirm_keyframes: ... for this many keyframes at most ...
        loop_consistency_m: ... agreeing: asking for the same correction within this, m ...
        loop_consistency_rad: ... and this, rad.
        loop_map_radius_m: The map a candidate is verified against is rendered from the chain
            of keyframes around it (consecutive ones) that lie within this distance of it, m;
        loop_map_keyframes: the chain is this many keyframes long.
        loop_every_keyframes: Loop closure is tried at every n-th keyframe ...
        loop_cooldown_m: ... once the path since the last accepted closure is this long, m.
        loop_retry_m: A chain of old keyframes a loop search rejected is not searched again
            (until a closure is accepted) for a keyframe within this of the rejected one, in
            the frame of the candidate then, ... (0: always searched), m ...
        loop_retry_rad: ... and this in heading, unless the window grew by `loop_retry_m`, rad.
        render_quality: Blending weight of a keyframe scan in the rendered map, of 256.
        rerender_shift_cells: After an optimisation, the map is rendered again from all
            keyframes when a keyframe moved more than this many cells.
        odom_sigma_m: Std of a front-end constraint between consecutive keyframes, m ...
        odom_sigma_per_m: ... plus this per metre between them ...
        odom_sigma_rad: ... and on heading, rad ...
        odom_sigma_rad_per_rad: ... plus this per radian turned.
        loop_sigma_m: Std of a loop-closure constraint, m (cell sizes are added).
        loop_sigma_rad: Same on heading, rad.
        robust_k: Huber kernel scale of loop constraints (whitened units).
        pcm: Keep in the graph only the largest set of closures consistent with each other
            and the odometry chain (`consistency.ConsistentClosures`, pairwise consistency
            maximisation); False adds every closure `ClosureGate` passes.
        pcm_closure_sigma_m: Std of a closure's translation in that test, m ...
        pcm_closure_sigma_rad: ... and heading, rad.
        pcm_chain_sigma_m: Std of the odometry chain between two nodes, m ...
        pcm_chain_sigma_per_m: ... plus this per metre of path between them ...
        pcm_chain_sigma_rad: ... on heading, rad ...
        pcm_chain_sigma_rad_per_m: ... plus this per metre of path, rad/m.
        pcm_chi2: Bound on the squared Mahalanobis distance of two closures' loop (3 degrees
            of freedom; 11.3 is the 99 % quantile).
        stretch_check: After the optimisation that follows new closures, withdraw them if
            they raised the chi-square of the front end's chain of keyframe constraints by
            more than `stretch_chi2` (`stretch.py`: closures that agree with each other but
            bend the chain far beyond its noise); False keeps every closure PCM holds.
        stretch_chi2: That bound, chi-square units summed over the chain.
        prune_keyframes: A scan due to become a keyframe in an area already mapped is not
            added to the graph (Cartographer's and slam_toolbox's bounded graph on a long
            stay), when the front end's match was good and an existing keyframe lies within
            `prune_distance_m` and `prune_angle_rad` of its estimate: if that keyframe is the
            one the front end follows and the scan moved less than a merge's correction from
            it (standing on the spot; the interval trigger), nothing is added; otherwise the
            scan is matched against the map around the nearest old keyframe there (as a loop
            closure is verified, over a window of the drift since the last closure or merge,
            searched only while that drift is under `prune_max_drift_m`) and, if accepted
            with a small correction, *merged*: the motion from the keyframe the front end
            followed to the scan and the scan's match to the old keyframe become one
            constraint between the two old nodes, and the front end follows the old keyframe
            from then on. A robot circling a known room adds no node after its second lap.
        prune_distance_m: See `prune_keyframes`, m ...
        prune_angle_rad: ... rad ...
        prune_max_drift_m: ... m; a scan is merged only where `prune_views` keyframes
            lie within `prune_distance_m` and `prune_angle_rad` already (the first pass and a
            second one are kept: a return's loop closures carry what the graph learns from it).
        prune_views: See `prune_max_drift_m`.
        prune_max_correction_m: A merge that would move the estimate by more than this is
            not made (a keyframe is, and loop closure decides), m ...
        prune_max_correction_rad: ... or turn it by more than this, rad.
        max_thin_hits: Hits used by the grid search at most (thinned on a grid).
    """

    submap_scans: int = 60
    insert_min_move_m: float = 0.01
    insert_min_turn_rad: float = 0.01
    still_move_m: float = 0.002
    still_turn_rad: float = 0.003
    still_rematch_s: float = 2.0
    still_after_scans: int = 16
    window_m: float = 0.02
    window_per_m: float = 0.25
    window_rad: float = 0.03
    window_rad_per_rad: float = 0.3
    window_rad_per_m: float = 0.25
    grid_search_min_m: float = 0.05
    grid_search_min_rad: float = 0.05
    window_prior: float = 0.05
    motion_model_window_m: float = 0.1
    motion_model_window_rad: float = 0.1
    motion_model_residual_scans: int = 10
    motion_model_gain: float = 1.5
    motion_model_max_m: float = 2.0
    motion_model_max_rad: float = 2.0
    motion_model_wall_lo: float = 0.5
    motion_model_wall_hi: float = 0.8
    motion_model_wall_band_above_m: float = 0.5
    motion_model_turn_prior: float = 0.05
    motion_model_grid_range_m: float = 50.0
    coarse_above_rad: float = 0.4
    coarse_range_m: float = 2.0
    coarse_fine_window_m: float = 0.2
    keyframe_distance_m: float = 0.25
    keyframe_angle_rad: float = 0.35
    keyframe_interval_s: float = 10.0
    loop_radius_m: float = 2.5
    loop_min_path_m: float = 4.0
    loop_min_detour: float = 4.0
    loop_window_m: float = 0.15
    loop_window_per_m: float = 0.03
    loop_max_window_m: float = 8.0
    loop_window_rad: float = 0.08
    loop_window_rad_per_m: float = 0.005
    loop_max_window_rad: float = 0.35
    loop_min_hit_ratio: float = 0.55
    loop_max_score: float = 0.5
    loop_min_ambiguity: float = 0.04
    loop_ambiguity_reach: float = 2.0
    loop_window_prior: float = 0.02
    loop_ambiguity_m: float = 0.15
    loop_max_grid_score: float = 0.7
    loop_confirm_m: float = 2.0
    loop_confirm_keyframes: int = 12
    loop_consistency_m: float = 0.3
    loop_consistency_rad: float = 0.05
    loop_map_radius_m: float = 4.0
    loop_map_keyframes: int = 40
    loop_every_keyframes: int = 1
    loop_cooldown_m: float = 1.0
    loop_retry_m: float = 0.0
    loop_retry_rad: float = 0.5
    render_quality: int = 90
    rerender_shift_cells: float = 0.3
    odom_sigma_m: float = 0.005
    odom_sigma_per_m: float = 0.02
    odom_sigma_rad: float = 0.003
    odom_sigma_rad_per_rad: float = 0.02
    loop_sigma_m: float = 0.01
    loop_sigma_rad: float = 0.005
    robust_k: float = 3.0
    pcm: bool = True
    pcm_closure_sigma_m: float = ConsistencyModel.closure_sigma_m
    pcm_closure_sigma_rad: float = ConsistencyModel.closure_sigma_rad
    pcm_chain_sigma_m: float = ConsistencyModel.chain_sigma_m
    pcm_chain_sigma_per_m: float = ConsistencyModel.chain_sigma_per_m
    pcm_chain_sigma_rad: float = ConsistencyModel.chain_sigma_rad
    pcm_chain_sigma_rad_per_m: float = ConsistencyModel.chain_sigma_rad_per_m
    pcm_chi2: float = ConsistencyModel.chi2
    stretch_check: bool = True
    stretch_chi2: float = 50.0
    prune_keyframes: bool = True
    prune_distance_m: float = 0.15
    prune_angle_rad: float = 0.2
    prune_max_drift_m: float = 0.3
    prune_views: int = 2
    prune_max_correction_m: float = 0.05
    prune_max_correction_rad: float = 0.02
    max_thin_hits: int = 400


@dataclass(frozen=True)
class SlamConfig:
    """Map, search and sensor parameters of `CoreSlam`.

    Attributes:
        map_size_pixels: Side of the square map, cells (BreezySLAM default 800).
        map_size_meters: Side of the square map, m (BreezySLAM default 32 → 40 mm cells).
        map_center_x_m: World x of the map centre, m (the start pose of a log is the origin).
        map_center_y_m: World y of the map centre, m.
        map_quality: Blending weight of a new scan into the map, of 255 (BreezySLAM default 50).
        hole_width_mm: Width of the obstacle profile drawn around each hit, mm (default 600).
        sigma_xy_mm: Std of the x and y mutations of the search, mm (default 100).
        sigma_theta_deg: Std of the heading mutation of the search, degrees (default 20).
        max_search_iter: The search stops after this many rejected mutations (default 1000).
        halve_sigma_after: Consecutive rejections after which both sigmas are halved; None means
            max_search_iter // 10 (so a search ends with sigmas of a few per cent).
        bilinear_score: Score poses on the map interpolated between cell centres (sub-cell
            precision, about 2x slower); False scores the cell under each hit as CoreSLAM does.
        odometry_prior: Weight of a Gaussian prior around the odometry prediction in the
            search score, map value units (of 65535) per hit at one sigma; 0 (CoreSLAM) has no
            prior. It keeps the pose from drifting where the scan does not constrain it (along
            a corridor, where hits on mapped walls score better than hits on unmapped ones).
        prior_sigma_xy_m: Std of the prior on position, m.
        prior_sigma_theta_rad: Std of the prior on heading, rad.
        max_correction_m: The search never moves the pose farther than this from the odometry
            prediction, m (a bound against runaway matches; widened 3x on a retry).
        max_correction_rad: Same for the heading, rad.
        relocalize_radius_m: After repeated poor matches, short searches start from a grid of
            poses within this distance of the prediction and every 30° of heading (a robot
            picked up and put down elsewhere); 0 disables it, m.
        seed: Seed of the search's random generator; the same seed gives the same run.
        laser_offset_x_m: Forward offset of the lidar from the robot centre, m.
        min_range_m: Shorter ranges are dropped (no return or the robot itself), m.
        max_range_m: Longer ranges are dropped, m.
        no_return_range_m: If set, a beam with range 0 (no return) is traced as free space out
            to this distance (BreezySLAM's "no detection" distance); if None it is dropped.
        no_return_quality_factor: The blending weight of a traced no-return ray is map_quality
            times this (a missing return is weaker evidence of free space than a hit).
        scan_period_s: Duration of one sweep, s; used to spread the motion over a sweep when a
            scan carries no per-beam times.
        deskew: Correct each beam for the robot's motion between its time and the scan time.
        max_odometry_jump_m: An odometry step between two scans longer than this plus
            max_speed_m_s times their time apart is a jump (an odometry reset) and is ignored, m.
        max_odometry_jump_rad: Same for the heading step (with max_turn_rate_rad_s), rad.
        max_speed_m_s: Fastest real motion, m/s (scales the jump test with the time between
            scans, which grows when scans are dropped).
        max_turn_rate_rad_s: Fastest real turn, rad/s.
        poor_match_ratio: A match is poor when fewer than this fraction of the scan's hits land
            on cells the map believes occupied; a poor match does not update the map.
        first_scan_weight: The first scan on a blank map is blended this many times, so the
            next scans are matched against a well-formed map (1: as CoreSLAM).
        min_hits: Scans with fewer usable hits are not matched (pose from odometry only).
        method: `graph` (submaps, loop closure, pose graph) or `rmhc` (the seed's CoreSLAM).
        graph: Settings of the graph method.
    """

    map_size_pixels: int = 800
    map_size_meters: float = 32.0
    map_center_x_m: float = 0.0
    map_center_y_m: float = 0.0
    map_quality: int = 50
    hole_width_mm: float = 600.0
    sigma_xy_mm: float = 100.0
    sigma_theta_deg: float = 20.0
    max_search_iter: int = 1000
    halve_sigma_after: int | None = None
    bilinear_score: bool = False
    odometry_prior: float = 0.0
    prior_sigma_xy_m: float = 0.02
    prior_sigma_theta_rad: float = 0.02
    max_correction_m: float = 1.0
    max_correction_rad: float = 1.0
    relocalize_radius_m: float = 0.0
    seed: int = 0
    laser_offset_x_m: float = 0.0
    min_range_m: float = 0.05
    max_range_m: float = 30.0
    no_return_range_m: float | None = None
    no_return_quality_factor: float = 0.25
    scan_period_s: float = 0.1
    deskew: bool = True
    max_odometry_jump_m: float = 0.3
    max_odometry_jump_rad: float = 0.5
    max_speed_m_s: float = 1.5
    max_turn_rate_rad_s: float = 8.0
    poor_match_ratio: float = 0.2
    min_hits: int = 10
    first_scan_weight: int = 1
    method: SlamMethod = "graph"
    graph: GraphConfig = field(default_factory=GraphConfig)

    def __post_init__(self) -> None:
        if self.map_size_pixels < 2 or self.map_size_meters <= 0:
            raise ValueError("map_size_pixels must be >= 2 and map_size_meters > 0")
        if not 0 < self.map_quality <= 255:
            raise ValueError("map_quality must be in 1..255")
        if self.hole_width_mm <= 0 or self.sigma_xy_mm < 0 or self.sigma_theta_deg < 0:
            raise ValueError("hole_width_mm must be > 0 and the sigmas >= 0")
        if self.max_search_iter < 0:
            raise ValueError("max_search_iter must be >= 0")
        if self.method not in ("graph", "rmhc"):
            raise ValueError(f"method must be graph or rmhc, not {self.method!r}")

    @property
    def cell_size_m(self) -> float:
        """Side of one map cell, m."""
        return self.map_size_meters / self.map_size_pixels

    @property
    def halve_after(self) -> int:
        """Consecutive rejections before the sigmas are halved."""
        if self.halve_sigma_after is not None:
            return max(1, self.halve_sigma_after)
        return max(1, self.max_search_iter // 10)

    def with_overrides(self, overrides: dict[str, str]) -> SlamConfig:
        """A copy with fields set from strings (`{"hole_width_mm": "100"}`), typed by field.

        Raises:
            ValueError: for an unknown field or a value of the wrong type.
        """
        fields = {f.name: f for f in dataclasses.fields(self)}
        graph_fields = {f.name for f in dataclasses.fields(GraphConfig)}
        values: dict[str, object] = {}
        graph_values: dict[str, object] = {}
        for name, text in overrides.items():
            if name.startswith("graph."):
                key = name.removeprefix("graph.")
                if key not in graph_fields:
                    known = sorted(graph_fields)
                    raise ValueError(f"unknown SLAM parameter {name!r}; graph.* known: {known}")
                graph_values[key] = _parse_value(getattr(self.graph, key), key, text)
                continue
            if name not in fields or name == "graph":
                raise ValueError(f"unknown SLAM parameter {name!r}; known: {sorted(fields)}")
            values[name] = _parse_value(getattr(self, name), name, text)
        if graph_values:
            values["graph"] = dataclasses.replace(self.graph, **graph_values)  # type: ignore[arg-type]
        return dataclasses.replace(self, **values)  # type: ignore[arg-type]


def _parse_value(current: object, name: str, text: str) -> object:
    if isinstance(current, str):
        return text
    if text.lower() in ("none", "null") and name in ("no_return_range_m", "halve_sigma_after"):
        return None
    if isinstance(current, bool):
        if text.lower() not in ("1", "0", "true", "false", "yes", "no"):
            raise ValueError(f"{name} takes true/false, not {text!r}")
        return text.lower() in ("1", "true", "yes")
    if isinstance(current, int) or name == "halve_sigma_after":
        return int(text)
    value = float(text)
    if not math.isfinite(value):  # "nan", "inf" and "1e999" parse; no parameter can use them
        raise ValueError(f"{name} takes a finite number, not {text!r}")
    return value


BREEZYSLAM_DAT = SlamConfig(laser_offset_x_m=0.145, min_range_m=0.02, scan_period_s=0.1)
"""Settings for BreezySLAM's example logs (exp1.dat, exp2.dat): its map and search defaults and
the MinesLaser offset. BreezySLAM traces a 0 reading as free space to 4 m; on exp2 (55 % zeros)
that erases walls and the map drifts, so zeros are dropped here. `no_return_range_m=4.0`
restores BreezySLAM's behaviour."""

MAEBOT_NODE = SlamConfig(
    map_size_pixels=1600,
    map_size_meters=20.0,
    hole_width_mm=100.0,
    sigma_xy_mm=50.0,
    sigma_theta_deg=5.0,
    bilinear_score=True,
    max_correction_m=0.15,
    max_correction_rad=0.3,
    relocalize_radius_m=0.6,
    min_range_m=0.12,
    max_range_m=6.0,
    scan_period_s=0.125,
)
"""Defaults of the live node for the MaeBot in a maze: RPLIDAR A1 (360 beams, 6 m, ~8 Hz), the
MBot's 20 m x 20 m map but at 1.25 cm cells (the node publishes it at the MBot's 2.5 cm), a hole
width for thin maze walls. Finer cells matter: on the sim maze 2.5 cm cells give about 18 mm ATE
RMSE, 1.25 cm cells about 9 mm."""

SEED = SlamConfig(
    method="rmhc",
    map_size_pixels=800,
    map_size_meters=8.0,
    map_center_x_m=2.0,
    map_center_y_m=2.0,
    max_range_m=12.0,
    deskew=False,
    poor_match_ratio=0.0,
)
"""The seed's BreezySLAM (the `rmhc` method: no loop closure): RMHC_SLAM with its defaults (map
quality 50, hole width 600 mm, sigma 100 mm / 20°, 1000 search iterations), 1 cm cells on an
800 × 800 map (the 640 000 cells its A* scanned), ranges up to BreezySLAM's RPLidarA1 model's
12 m, no de-skew of turns, and every scan blended (no poor-match rule; the check for a sudden
drop in the hit ratio remains). The map spans (−2, −2) … (6, 6) m around the start, so a maze
started from a corner fits. BreezySLAM's A1 model traces a 0 reading as free space to 12 m:
`--param no_return_range_m=12` does that too; it is off here because the sim's 2 % dropouts then
erase walls."""

PRESETS: dict[str, SlamConfig] = {"default": MAEBOT_NODE, "seed": SEED}
"""Named settings of the live node (`botlab node slam --preset NAME`); "default" is MAEBOT_NODE."""
