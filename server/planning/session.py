"""The planner node's logic, without LCM: maps, poses and goal requests in; paths and statuses out.

`PlannerSession` is what `server.planning.node` drives. Time is passed in (`now_s`, a monotonic
clock of the caller's); plan times are measured by the caller.

Behaviour:

* A request with a new goal plans from the current pose (replans reset to 0); a request with the
  same goal (guidance asks again when it strays or is stuck) replans and counts a replan.
* A request with a non-finite goal cancels: an empty path (stop) and status IDLE.
* The map comes in tiles (SLAM_MAP_TILES) or as whole grids (SLAM_MAP), kept in a `MapSpace`
  whose C-space is updated around the changed tiles. After each change, if the remaining path
  (from the segment nearest the robot) is no longer clear, the planner replans from the current
  pose. A goal that had no path is retried on every new map (the map fills in).
* A goal beyond the map is planned to through unknown space (optimistically, when unknown cells
  count as free) if it lies within `max_goal_beyond_m` of the known map, with a bounded search
  (`plan_beyond_map`); farther, the answer is GOAL_OUTSIDE_MAP with the reason.
* The current pose is the SLAM pose; if none arrived within `pose_timeout_s`, the last SLAM pose
  carried forward by the odometry (MBOT_ODOMETRY) moved since; before any SLAM pose, odometry
  itself (the map frame is the odometry frame until SLAM corrects it). The status says which.
* A SLAM pose that jumps away from where odometry puts it (odometry at the SLAM poses' own
  times: they come late; a loop closure corrected it) makes the next map replan from the
  corrected pose, even if the path is still clear there: the old path was planned in the map
  before the correction.
* A failed plan publishes an empty path (stop) with the reason.
* Outputs are stamped with the latest time seen on a pose or map stamp (the node's clock),
  not `now_s`.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from botlab.codes import PlanCode
from botlab.maptiles import distance_beyond_m
from botlab.messages import MapTiles, PlannerStatus
from botlab.types import OccupancyGrid, Pose2D
from server.planning.astar import (
    GoalOccupied,
    GoalOutsideMap,
    NoPathFound,
    PlanResult,
    StartOccupied,
    StartOutsideMap,
    path_is_clear,
)
from server.planning.config import PlannerConfig
from server.planning.cspace import CSpace, compute_cspace
from server.planning.frames import world_in_bounds, world_to_cells
from server.planning.mapspace import MapSpace
from server.planning.planner import check_goal_beyond, plan_beyond_map, plan_on_map
from server.planning.smooth import round_corners


@dataclass(frozen=True)
class PlannerOutput:
    """What to publish: a CONTROLLER_PATH (empty = stop) and a PLANNER_STATUS."""

    path: list[Pose2D]
    status: PlannerStatus


@dataclass
class PlannerSession:
    """The planner node's state and rules (see the module docstring).

    Attributes:
        cfg: Planner settings.
        planner: Planner name.
        pose_timeout_s: A SLAM pose older than this gives way to odometry, s.
        same_goal_tol_m: Requests whose goals are this close (and headings within
            `same_goal_tol_rad`) are the same goal, m.
        same_goal_tol_rad: See `same_goal_tol_m`, rad.
        pose_jump_m: A SLAM pose this far from the last one carried forward by odometry is a
            jump (a loop closure): the next map replans, m.
        pose_jump_rad: ... or one turned this much from it, rad.
        pose_jumps: Jumps seen.
        switch_fraction: Route commitment: a replan replaces the route being followed (still
            clear from the robot) only if the new route is shorter than the rest of it by this
            share of it and by `switch_margin_m`.
        switch_margin_m: See `switch_fraction`, m.
        routes_kept: Replans that kept the route being followed.
        routes_switched: Replans that replaced a route still clear by a clearly shorter one.
    """

    cfg: PlannerConfig = field(default_factory=PlannerConfig)
    planner: str = "astar"
    pose_timeout_s: float = 3.0
    same_goal_tol_m: float = 0.01
    same_goal_tol_rad: float = 0.01
    pose_jump_m: float = 0.15
    pose_jump_rad: float = 0.15
    pose_jumps: int = 0
    switch_fraction: float = 0.15
    switch_margin_m: float = 1.0
    routes_kept: int = 0
    routes_switched: int = 0
    grid: OccupancyGrid | None = None
    space: CSpace | None = None
    goal: Pose2D | None = None
    result: PlanResult | None = None
    path: list[Pose2D] = field(default_factory=list)
    replans: int = 0
    plans: int = 0
    maps: MapSpace | None = None
    _slam_pose: tuple[Pose2D, float] | None = None
    _odom_pose: tuple[Pose2D, float] | None = None
    _odom_track: deque[Pose2D] = field(default_factory=lambda: deque(maxlen=256))
    """Recent odometry poses, to find the one at a SLAM pose's time (SLAM poses come late)."""
    _odom_at_slam: Pose2D | None = None
    _replan_on_map: bool = False
    _route: npt.NDArray[np.float64] | None = None
    """The route being followed (waypoints, m), from where the robot joined it last."""
    _route_ahead: npt.NDArray[np.float64] | None = None

    # --- inputs ---
    def on_slam_pose(self, pose: Pose2D, now_s: float) -> None:
        """Record the SLAM pose (map frame) received at `now_s` (ValueError if not finite)."""
        _require_finite(pose, "SLAM pose")
        odom = self._odom_near(pose.t)
        if self._jumped(pose, odom):
            self.pose_jumps += 1
            self._replan_on_map = True
        self._slam_pose = (pose, now_s)
        self._odom_at_slam = odom

    def _jumped(self, pose: Pose2D, odom: Pose2D | None) -> bool:
        """The SLAM pose is far from the last one moved on by odometry (both SLAM poses with
        odometry within 0.1 s of their times)."""
        last, anchor = self._slam_pose, self._odom_at_slam
        if last is None or anchor is None or odom is None:
            return False
        if abs(odom.t - pose.t) > 0.1 or abs(anchor.t - last[0].t) > 0.1:
            return False
        expected = last[0].compose(odom.relative_to(anchor))
        far = math.hypot(pose.x - expected.x, pose.y - expected.y) >= self.pose_jump_m
        turned = abs(math.remainder(pose.theta - expected.theta, math.tau))
        return far or turned >= self.pose_jump_rad

    def on_odometry(self, pose: Pose2D, now_s: float) -> None:
        """Record the odometry pose received at `now_s` (ValueError if not finite)."""
        _require_finite(pose, "odometry pose")
        self._odom_pose = (pose, now_s)
        self._odom_track.append(pose)

    def _odom_near(self, t_s: float) -> Pose2D | None:
        """The recent odometry pose nearest in time to t_s (the newest of equals), or None."""
        best: Pose2D | None = None
        for pose in reversed(self._odom_track):
            if best is None or abs(pose.t - t_s) < abs(best.t - t_s):
                best = pose
        return best

    def on_map(self, grid: OccupancyGrid, now_s: float) -> PlannerOutput | None:
        """A new SLAM map: new C-space; replan if the path is blocked or the goal was pending."""
        self.set_map(grid, now_s)
        return self.check_path(now_s)

    def on_tiles(self, tiles: MapTiles, now_s: float) -> PlannerOutput | None:
        """Changed tiles of the SLAM map: as `on_map`."""
        self.set_tiles(tiles, now_s)
        return self.check_path(now_s)

    def set_map(self, grid: OccupancyGrid, now_s: float = 0.0) -> None:
        """Take a whole SLAM map and update the C-space (the first half of `on_map`); while
        tiles come, it only fills in tiles not received yet."""
        self._map_space().apply_grid(grid, now_s)
        self._sync_map()

    def set_tiles(self, tiles: MapTiles, now_s: float) -> None:
        """Take changed tiles and update the C-space around them."""
        self._map_space().apply_tiles(tiles, now_s)
        self._sync_map()

    def _map_space(self) -> MapSpace:
        if self.maps is None or self.maps.cfg != self.cfg:
            self.maps = MapSpace(self.cfg)
        return self.maps

    def _sync_map(self) -> None:
        assert self.maps is not None
        self.grid, self.space = self.maps.grid, self.maps.space

    def check_path(self, now_s: float) -> PlannerOutput | None:
        """Replan if the current path is blocked in the current map or the goal is pending."""
        if self.goal is None:
            self._replan_on_map = False
            return None
        if self._replan_on_map and self.result is not None:
            self._replan_on_map = False
            return self._plan(
                now_s, replan=True, reason="the pose jumped (map corrected)", commit=False
            )
        if self.result is None or not self._remaining_path_clear(now_s):
            reason = "path blocked in the new map" if self.result is not None else "map updated"
            return self._plan(now_s, replan=self.plans > 0, reason=reason)
        return None

    def on_request(self, goal: Pose2D, now_s: float) -> PlannerOutput:
        """A PATH_REQUEST: plan to `goal` (same goal: replan; non-finite goal: cancel)."""
        if not all(math.isfinite(v) for v in (goal.x, goal.y)):
            self.goal, self.result, self.path, self._route = None, None, [], None
            self.replans = self.plans = 0
            status = PlannerStatus(PlanCode.IDLE, goal, message="goal cancelled", t=self.stamp_s())
            return PlannerOutput([], status)
        if not math.isfinite(goal.theta):
            goal = Pose2D(goal.x, goal.y, 0.0, goal.t)
        same = self.goal is not None and self._same_goal(self.goal, goal)
        if not same:
            self.goal, self.replans, self.plans = goal, 0, 0
        return self._plan(now_s, replan=same, reason="requested again" if same else "new goal")

    # --- queries ---
    def current_pose(self, now_s: float) -> tuple[Pose2D, str] | None:
        """The pose to plan from and where it came from, or None.

        A fresh SLAM pose ("slam"); else the last SLAM pose carried forward by the odometry
        moved since ("slam + odometry"); else, before any SLAM pose, odometry itself
        ("odometry": the map frame is the odometry frame until SLAM corrects it); else a stale
        SLAM pose ("slam (stale)").
        """
        slam, odom = self._slam_pose, self._odom_pose
        if slam is not None and now_s - slam[1] <= self.pose_timeout_s:
            return slam[0], "slam"
        if odom is not None and now_s - odom[1] <= self.pose_timeout_s:
            if slam is None:
                return odom[0], "odometry"
            if self._odom_at_slam is not None:
                moved = odom[0].relative_to(self._odom_at_slam)
                return slam[0].compose(moved), "slam + odometry"
        if slam is not None:
            return slam[0], "slam (stale)"
        return None

    # --- internals ---
    def _same_goal(self, a: Pose2D, b: Pose2D) -> bool:
        dtheta = abs(math.remainder(a.theta - b.theta, math.tau))
        close = math.hypot(a.x - b.x, a.y - b.y) <= self.same_goal_tol_m
        return close and dtheta <= self.same_goal_tol_rad

    def _remaining_path_clear(self, now_s: float) -> bool:
        if self.space is None or self.grid is None or len(self.path) < 2:
            return True
        space = self.space
        if self.result is not None and self.result.occupied_threshold != space.occupied_threshold:
            # planned through relaxed walls (dynamic thresholding): check at that threshold
            threshold = self.result.occupied_threshold
            space = compute_cspace(self.grid, self.cfg, occupied_threshold=threshold)
        xy = np.array([(p.x, p.y) for p in self.path])
        pose = self.current_pose(now_s)
        k = 0
        if pose is not None:
            k = _nearest_segment(xy, (pose[0].x, pose[0].y))
        cells = world_to_cells(space, xy[k:])
        return path_is_clear(space, cells, outside_free=self.cfg.unknown_as_free)

    def _known_bounds(self) -> tuple[float, float, float, float] | None:
        return None if self.maps is None else self.maps.mosaic.known_bounds_m()

    def _search(self, pose: Pose2D, goal: Pose2D) -> tuple[PlanResult, str]:
        """Plan on the map, or beyond it when the start or the goal is off it; and a note."""
        assert self.grid is not None and self.space is not None
        start, end = (pose.x, pose.y), (goal.x, goal.y)
        known = self._known_bounds()
        check_goal_beyond(known, *end, self.cfg)
        beyond = 0.0 if known is None else distance_beyond_m(known, *end)
        factor = 1
        if world_in_bounds(self.space, *start) and world_in_bounds(self.space, *end):
            result, _ = plan_on_map(
                self.grid, start, end, self.cfg, space=self.space, planner=self.planner
            )
        else:
            result, factor = plan_beyond_map(
                self.space, known, start, end, self.cfg, planner=self.planner
            )
        if beyond <= 0.0:
            return result, ""
        note = f"through unknown space, the goal {beyond:.1f} m beyond the known map"
        if factor > 1:
            note += f" (searched at {factor} x {factor} cells)"
        return result, note

    def stamp_s(self) -> float:
        """The latest bot-clock time seen on a pose or map, s (0 before any)."""
        stamps = [0.0]
        stamps += [p[0].t for p in (self._slam_pose, self._odom_pose) if p is not None]
        if self.grid is not None:
            stamps.append(self.grid.t)
        return max(stamps)

    def _fail(self, code: PlanCode, goal: Pose2D, message: str, now_s: float) -> PlannerOutput:
        self.result, self.path, self._route = None, [], None
        status = PlannerStatus(code, goal, replans=self.replans, message=message, t=self.stamp_s())
        return PlannerOutput([], status)

    def _committed_rest(self, pose: Pose2D) -> npt.NDArray[np.float64] | None:
        """The route being followed from the robot on: (robot, its nearest point on the route,
        the waypoints after it), or None if there is none or any of it is blocked now."""
        if self.space is None or self._route is None or len(self._route) < 2:
            return None
        xy = self._route
        here = np.array([pose.x, pose.y])
        k = _nearest_segment(xy, (pose.x, pose.y))
        a, b = xy[k], xy[k + 1]
        ab = b - a
        s = float(np.clip(np.dot(here - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
        points = [here, a + s * ab, *xy[k + 1 :]]
        self._route_ahead = np.array(points[1:])
        # (no zero-length segments: the nearest point may be the robot or the next waypoint)
        kept = [points[0]]
        for q in points[1:]:
            if math.hypot(*(q - kept[-1])) > 0.01:
                kept.append(q)
        if len(kept) == 1:
            kept.append(points[-1])
        rest = np.array(kept)
        cells = world_to_cells(self.space, rest)
        if not path_is_clear(self.space, cells, outside_free=self.cfg.unknown_as_free):
            return None
        return rest

    def _keep_route(
        self, pose: Pose2D, new: PlanResult
    ) -> tuple[npt.NDArray[np.float64], str] | None:
        """Route commitment: the rest of the route being followed, if the new route does not
        beat it by the clear margin (`switch_fraction` and `switch_margin_m`) and ends at the
        same place; else None (take the new one)."""
        rest = self._committed_rest(pose)
        if rest is None:
            return None
        end_new = new.waypoints_xy_m[-1]
        if math.hypot(*(rest[-1] - end_new)) > 0.05:
            return None
        rest_m = float(np.sum(np.hypot(*np.diff(rest, axis=0).T)))
        gain_m = rest_m - new.length_m
        if gain_m > self.switch_margin_m and gain_m > self.switch_fraction * rest_m:
            self.routes_switched += 1
            return None
        self.routes_kept += 1
        note = f"kept the route followed ({rest_m:.1f} m left; the new one {new.length_m:.1f} m)"
        return rest, note

    def _plan(
        self, now_s: float, *, replan: bool, reason: str, commit: bool = True
    ) -> PlannerOutput:
        """Plan to the goal; `replans` counts searches after the first (waits do not count).

        With `commit`, a replan keeps the route being followed unless it is blocked or the new
        one is clearly shorter (`_keep_route`)."""
        goal = self.goal
        assert goal is not None
        if self.grid is None or self.space is None:
            return self._fail(
                PlanCode.NO_MAP, goal, "no SLAM map yet; will plan on the first", now_s
            )
        found = self.current_pose(now_s)
        if found is None:
            return self._fail(PlanCode.NO_PATH, goal, "no robot pose yet", now_s)
        pose, source = found
        if replan and self.plans > 0:
            self.replans += 1
        self.plans += 1
        try:
            result, beyond = self._search(pose, goal)
        except GoalOutsideMap as exc:
            return self._fail(PlanCode.GOAL_OUTSIDE_MAP, goal, str(exc), now_s)
        except StartOutsideMap as exc:
            return self._fail(PlanCode.NO_PATH, goal, f"robot is off the map: {exc}", now_s)
        except (StartOccupied, GoalOccupied, NoPathFound) as exc:
            return self._fail(PlanCode.NO_PATH, goal, str(exc), now_s)
        result = self._rounded(result)
        kept = None
        followed = self.result
        if commit and replan and followed is not None:
            kept = self._keep_route(pose, result)
        if kept is not None and followed is not None:
            xy, kept_note = kept
            length = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
            result = replace(followed, waypoints_xy_m=xy, length_m=length)
        self._route = self._route_ahead if kept is not None else result.waypoints_xy_m
        self.result = result
        self.path = _poses(result, pose, goal, self.stamp_s())
        final = self.path[-1]
        code = PlanCode.GOAL_ADJUSTED if result.goal_adjusted else PlanCode.PLANNED
        notes = [reason, f"pose from {source}"]
        if kept is not None:
            notes.append(kept_note)
        if beyond:
            notes.append(beyond)
        if result.goal_adjusted:
            notes.append(f"goal moved to the nearest free cell ({final.x:.2f}, {final.y:.2f}) m")
        if result.start_adjusted:
            notes.append("start moved out of an obstacle")
        if result.occupied_threshold != self.cfg.occupied_threshold:
            notes.append(f"walls relaxed to log-odds > {result.occupied_threshold}")
        status = PlannerStatus(
            code,
            final,
            num_waypoints=len(self.path),
            path_length_m=result.length_m,
            replans=self.replans,
            message="; ".join(notes),
            t=self.stamp_s(),
        )
        return PlannerOutput(list(self.path), status)

    def _rounded(self, result: PlanResult) -> PlanResult:
        """The path with its corners rounded in the map's C-space (`cfg.corner_cut_m`), when
        it was planned at the map's wall threshold."""
        space = self.space
        if space is None or self.cfg.corner_cut_m <= 0.0:
            return result
        if result.occupied_threshold != space.occupied_threshold:
            return result  # planned through relaxed walls (dynamic thresholding): as planned
        xy = round_corners(
            space,
            result.waypoints_xy_m,
            cut_m=self.cfg.corner_cut_m,
            outside_free=self.cfg.unknown_as_free,
        )
        if xy is result.waypoints_xy_m or len(xy) == len(result.waypoints_xy_m):
            return result
        length = float(np.sum(np.hypot(*np.diff(xy, axis=0).T)))
        return replace(result, waypoints_xy_m=xy, length_m=length)


def _require_finite(pose: Pose2D, what: str) -> None:
    if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)):
        raise ValueError(f"{what} with a non-finite value: {pose}")


def _nearest_segment(xy: np.ndarray, p: tuple[float, float]) -> int:
    """Index of the start of the polyline segment nearest to point p."""
    a, b = xy[:-1], xy[1:]
    ab = b - a
    denom = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
    s = np.clip(np.einsum("ij,ij->i", np.asarray(p) - a, ab) / denom, 0.0, 1.0)
    closest = a + ab * s[:, None]
    return int(np.argmin(np.hypot(*(closest - np.asarray(p)).T)))


def _poses(result: PlanResult, pose: Pose2D, goal: Pose2D, now_s: float) -> list[Pose2D]:
    """Waypoints as poses: the first carries the robot's heading, the last the goal's, the rest
    the heading of the segment that reaches them."""
    xy = result.waypoints_xy_m
    out = [Pose2D(float(xy[0, 0]), float(xy[0, 1]), pose.theta, now_s)]
    for i in range(1, len(xy)):
        heading = math.atan2(xy[i, 1] - xy[i - 1, 1], xy[i, 0] - xy[i - 1, 0])
        out.append(Pose2D(float(xy[i, 0]), float(xy[i, 1]), heading, now_s))
    last = out[-1]
    out[-1] = Pose2D(last.x, last.y, goal.theta, now_s)
    return out
