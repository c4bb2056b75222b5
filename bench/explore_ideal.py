"""Exploration strategy on an ideal robot: the explorer and the planner's session, no SLAM.

`bench/maze.py --explore-floor` runs the whole stack (sim, SLAM, planner, guidance, explorer
as processes) and takes hours of wall time on a building floor on this machine; this runs the
explorer's own logic (`server.exploration.explore.step`, `find_frontiers`) and the planner's
(`server.planning.session.PlannerSession`) against a perfect map built by ray casting from the
true pose, with a robot that follows each path at guidance's 0.3 m/s cruise and turns in place
at 1.8 rad/s where the path bends by more than 20°. So it measures what the *strategy* costs
(which frontiers, how often goals change, how far the robot drives, how long the explorer and
planner compute) on many floors, in minutes. What it leaves out: SLAM's drift and stale poses,
guidance's braking profile and joins, process and network latency.

Each floor is `bot.floors.generate_floor(FloorSpec(seed, size))`; the ray caster is 360 beams
to 6 m (the sim's LIDAR) four times a second; the map goes to the planner and the explorer once
a second (SLAM_MAP's rate). The run ends when the explorer completes (home again) or the
sim-time budget runs out. Reported per floor: outcome, the share of the true free area seen
(free or wall in the map, as `bench/maze.py` counts it), time, distance driven, goals sent,
the explorer's and the planner's compute per call (median and p95, ms), and the time the
robot stood waiting for a path.

Usage: `python bench/explore_ideal.py --seeds 100 101 --size 30x30 [--budget-s 3600]`.
"""

from __future__ import annotations

import argparse
import math
import statistics
import time
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from bot.floors import FloorSpec, generate_floor, parse_size
from botlab.codes import GuidanceState
from botlab.types import OccupancyGrid, Pose2D
from server.exploration.explore import (
    ExplorerConfig,
    ExplorerInputs,
    ExplorerState,
    GuidanceFeedback,
    Phase,
    PlannerFeedback,
    step,
)
from server.exploration.frontier import known_free_fraction
from server.planning.config import PlannerConfig
from server.planning.session import PlannerSession

INFLATION_M = 0.12
SPEED_M_S = 0.3
TURN_RAD_S = 1.8
TURN_IN_PLACE_RAD = math.radians(20.0)
RANGE_M = 6.0
BEAMS = 360
SCAN_PERIOD_S = 0.25
MAP_PERIOD_S = 1.0
DT_S = 0.05
ROBOT_RADIUS_M = 0.055
STUCK_S = 4.0


@dataclass
class Result:
    seed: int
    outcome: str = "timed out"
    coverage: float = math.nan
    time_s: float = 0.0
    driven_m: float = 0.0
    goals: int = 0
    waiting_s: float = 0.0
    home_m: float = math.nan
    explorer_ms: list[float] = field(default_factory=list)
    planner_ms: list[float] = field(default_factory=list)
    wall_s: float = 0.0
    free_m2: float = 0.0
    seen_at_s: dict[int, float] = field(default_factory=dict)
    """Sim time at which 50, 90, 95 % of the free area had been seen, s."""
    notes: list[str] = field(default_factory=list)

    def line(self) -> str:
        def med_p95(v: list[float]) -> str:
            if not v:
                return "-"
            return f"{statistics.median(v):.1f}/{float(np.percentile(v, 95)):.1f}"

        return (
            f"floor-{self.seed} ({self.free_m2:.0f} m2): {self.outcome}, "
            f"{self.coverage * 100:.1f} % seen, {self.time_s:.0f} s, {self.driven_m:.0f} m, "
            f"{self.goals} goals, {self.waiting_s:.0f} s waiting, home {self.home_m:.2f} m; "
            f"explorer {med_p95(self.explorer_ms)} ms, planner {med_p95(self.planner_ms)} ms "
            f"(median/p95); {self.wall_s:.0f} s wall; seen 50/90/95 % at "
            + "/".join(f"{self.seen_at_s.get(k, math.nan):.0f}" for k in (50, 90, 95))
            + " s"
        )


class Caster:
    """Rays from a pose through the true map, drawn into a perfect log-odds map."""

    def __init__(self, occupied: npt.NDArray[np.bool_], res_m: float) -> None:
        self.occupied = occupied
        self.res = res_m
        self.cells = np.zeros(occupied.shape, dtype=np.int8)
        n = int(RANGE_M / (res_m / 2.0))
        self.steps = (np.arange(1, n + 1) * (res_m / 2.0))[None, :]
        a = np.arange(BEAMS) * (2.0 * math.pi / BEAMS)
        self.cos, self.sin = np.cos(a)[:, None], np.sin(a)[:, None]

    def scan(self, x: float, y: float) -> None:
        h, w = self.occupied.shape
        c = np.floor((x + self.cos * self.steps) / self.res).astype(np.int64)
        r = np.floor((y + self.sin * self.steps) / self.res).astype(np.int64)
        inside = (r >= 0) & (r < h) & (c >= 0) & (c < w)
        rc, cc = np.clip(r, 0, h - 1), np.clip(c, 0, w - 1)
        hit = self.occupied[rc, cc] | ~inside
        first = np.where(hit.any(axis=1), hit.argmax(axis=1), hit.shape[1])
        before = np.arange(hit.shape[1])[None, :] < first[:, None]
        free = before & inside
        self.cells[rc[free], cc[free]] = -127
        beams = np.nonzero(first < hit.shape[1])[0]
        hr, hc = rc[beams, first[beams]], cc[beams, first[beams]]
        ok = inside[beams, first[beams]]
        self.cells[hr[ok], hc[ok]] = 127


def run(
    seed: int, size: tuple[float, float], budget_s: float, settings: dict[str, str] | None = None
) -> Result:
    floor = generate_floor(FloorSpec(seed=seed, width_m=size[0], height_m=size[1]))
    res = floor.spec.resolution_m
    result = Result(seed, free_m2=floor.free_area_m2)
    wall0 = time.monotonic()
    clearance_m = ndimage.distance_transform_edt(~floor.occupied) * res
    caster = Caster(floor.occupied, res)
    planner_cfg = PlannerConfig(inflation_radius_m=INFLATION_M)
    cfg = configure(ExplorerConfig(planner=planner_cfg), settings or {})
    session = PlannerSession(cfg=planner_cfg)
    state = ExplorerState()
    x, y = floor.start_xy_m
    th = 0.0
    home = (x, y)
    t = 0.0
    path: list[Pose2D] = []
    path_goal: tuple[float, float] | None = None
    blocked_s = 0.0
    pending_cmd = True
    planner_fb: list[PlannerFeedback] = []
    guidance_fb: GuidanceFeedback | None = None
    next_scan, next_map = 0.0, 0.0
    world_free = ~floor.occupied
    frame = OccupancyGrid(np.zeros(floor.occupied.shape, np.int8), 0.0, 0.0, res)

    def grid() -> OccupancyGrid:
        return OccupancyGrid(caster.cells.copy(), 0.0, 0.0, res, t)

    def take(out: object) -> None:
        nonlocal path, path_goal
        if out is None:
            return
        status = out.status  # type: ignore[attr-defined]
        poses = out.path  # type: ignore[attr-defined]
        planner_fb.append(
            PlannerFeedback(status.result, (status.goal.x, status.goal.y), status.path_length_m)
        )
        path = list(poses)
        path_goal = (poses[-1].x, poses[-1].y) if poses else None

    while t < budget_s:
        if t >= next_scan:
            caster.scan(x, y)
            next_scan += SCAN_PERIOD_S
        pose = Pose2D(x, y, th, t)
        session.on_slam_pose(pose, t)
        if t >= next_map:
            next_map += MAP_PERIOD_S
            g = grid()
            t0 = time.process_time()
            session.set_map(g, t)
            take(session.check_path(t))
            result.planner_ms.append((time.process_time() - t0) * 1e3)
            inputs = ExplorerInputs(
                pose=pose,
                grid=g,
                grid_is_new=True,
                command=None,
                planner=tuple(planner_fb),
                guidance=guidance_fb,
            )
            if pending_cmd:
                from server.exploration.explore import ExplorerCommand

                inputs = ExplorerInputs(pose, g, True, ExplorerCommand(True, True))
                pending_cmd = False
            planner_fb, guidance_fb = [], None
            t0 = time.process_time()
            state, out = step(state, inputs, cfg, t)
            result.explorer_ms.append((time.process_time() - t0) * 1e3)
            if out.note:
                result.notes.append(f"{t:.0f} s: {out.note}")
            if int(t) % 10 == 0:
                seen = known_free_fraction(g, world_free, frame, planner_cfg, observed=True)
                for k in (50, 90, 95):
                    if seen * 100 >= k and k not in result.seen_at_s:
                        result.seen_at_s[k] = t
            if out.stop:
                path, path_goal = [], None
            if out.request is not None:
                t0 = time.process_time()
                take(session.on_request(out.request, t))
                result.planner_ms.append((time.process_time() - t0) * 1e3)
            if state.phase in (Phase.COMPLETED_EXPLORATION, Phase.FAILED_EXPLORATION):
                result.outcome = state.phase.name.lower()
                break
        # follow the path
        if not path:
            result.waiting_s += DT_S
        else:
            target = path[0]
            dx, dy = target.x - x, target.y - y
            dist = math.hypot(dx, dy)
            if dist < 0.01:
                path.pop(0)
                if not path and path_goal is not None:
                    guidance_fb = GuidanceFeedback(GuidanceState.REACHED, path_goal)
                    path_goal = None
            else:
                want = math.atan2(dy, dx)
                err = math.atan2(math.sin(want - th), math.cos(want - th))
                if abs(err) > TURN_IN_PLACE_RAD:
                    th += math.copysign(min(abs(err), TURN_RAD_S * DT_S), err)
                else:
                    th = want
                    move = min(dist, SPEED_M_S * DT_S)
                    nx, ny = x + move * math.cos(th), y + move * math.sin(th)
                    r, c = int(ny / res), int(nx / res)
                    if clearance_m[r, c] < ROBOT_RADIUS_M:
                        blocked_s += DT_S
                        if blocked_s >= STUCK_S and path_goal is not None:
                            guidance_fb = GuidanceFeedback(GuidanceState.FAILED, path_goal)
                            path, path_goal, blocked_s = [], None, 0.0
                    else:
                        blocked_s = 0.0
                        x, y = nx, ny
                        result.driven_m += move
        t += DT_S
    result.time_s = t
    result.goals = state.goals_sent
    result.home_m = math.hypot(x - home[0], y - home[1])
    result.coverage = known_free_fraction(grid(), world_free, frame, planner_cfg, observed=True)
    result.wall_s = time.monotonic() - wall0
    return result


def configure(cfg: ExplorerConfig, settings: dict[str, str]) -> ExplorerConfig:
    """`cfg` with `{"keep_by_cluster": "true", "frontier.size_cap_m": "2"}` applied."""
    frontier_kw: dict[str, object] = {}
    explorer_kw: dict[str, object] = {}
    for key, text in settings.items():
        owner, name = (cfg.frontier, key[9:]) if key.startswith("frontier.") else (cfg, key)
        kind = type(getattr(owner, name))
        value = text.lower() in ("1", "true", "yes") if kind is bool else kind(text)
        (frontier_kw if owner is cfg.frontier else explorer_kw)[name] = value
    return replace(cfg, frontier=replace(cfg.frontier, **frontier_kw), **explorer_kw)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, nargs="+", default=[100])
    parser.add_argument("--size", default="30x30", help="floor size, m (default 30x30)")
    parser.add_argument("--budget-s", type=float, default=3600.0, help="sim s per floor")
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an ExplorerConfig field (frontier.NAME: a FrontierConfig one)",
    )
    parser.add_argument("--notes", type=int, default=0, help="print the explorer's last N notes")
    args = parser.parse_args()
    size = parse_size(args.size)
    results = []
    for seed in args.seeds:
        settings = dict(item.split("=", 1) for item in args.set)
        r = run(seed, size, args.budget_s, settings)
        results.append(r)
        print(r.line(), flush=True)
        if args.notes:
            print("\n".join(f"  {n}" for n in r.notes[-args.notes :]))
    done = [r for r in results if r.outcome == "completed_exploration"]
    print(
        f"{len(done)}/{len(results)} completed; coverage median "
        f"{statistics.median(r.coverage for r in results) * 100:.1f} %, min "
        f"{min(r.coverage for r in results) * 100:.1f} %; time median "
        f"{statistics.median(r.time_s for r in results):.0f} s; "
        f"{statistics.median(r.free_m2 / r.time_s for r in results):.2f} m2/s"
    )
    return 0 if len(done) == len(results) and all(r.coverage >= 0.95 for r in results) else 1


if __name__ == "__main__":
    raise SystemExit(main())
