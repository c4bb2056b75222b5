"""Planner speed on 800 x 800 grids: C-space, optimal octile A* between far corners, no-path answer.

Baselines measured in the same run: the seed's C-space (convolve2d with a circular filter) and a
plain-Python heapq A* with the same costs on the same C-space.

Run: `.venv/bin/python bench/plan.py` (on a quiet machine: the figures are wall-clock medians);
`--live`: only the replans on a 2000 x 2000-cell live map (a generated floor) with the node's costs.
"""

from __future__ import annotations

import heapq
import math
import os
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from dataclasses import replace

import numpy as np

from bot.floors import Floor
from botlab.types import OccupancyGrid
from server.planning.astar import NoPathFound, PlanResult, plan
from server.planning.config import PlannerConfig
from server.planning.cspace import (
    CellWindow,
    CSpace,
    compute_cspace,
    inflate_convolve,
    update_cspace,
    wall_mask,
)
from server.planning.dstar import DStarLite
from server.planning.frames import grid_to_world
from server.planning.synthetic import as_grid, cluttered_cells, maze_cells

SIZE = 800
CELL_M = 0.02  # 16 m x 16 m; maze corridors 0.44 m, walls 0.06 m
CFG = PlannerConfig(inflation_radius_m=0.09, clearance_weight=0.0)
CFG_KEEP_AWAY = PlannerConfig(inflation_radius_m=0.09)


def median_ms(fn: Callable[[], object], repeats: int) -> float:
    """Median wall-clock time, ms."""
    return medians_ms(fn, repeats)[0]


def medians_ms(fn: Callable[[], object], repeats: int) -> tuple[float, float]:
    """Median wall-clock and median thread-CPU time, ms (CPU time suffers less from a busy box)."""
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        fn()
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.thread_time() - c0) * 1e3)
    return statistics.median(wall), statistics.median(cpu)


def maze_grid(loops: float = 0.15) -> OccupancyGrid:
    return as_grid(maze_cells(32, 22, 3, seed=7, loops=loops)[:SIZE, :SIZE], CELL_M)


def cluttered_grid() -> OccupancyGrid:
    return as_grid(cluttered_cells(SIZE, 350, 25, seed=7), CELL_M)


def slam_like(grid: OccupancyGrid, seed: int = 3, *, unknown_band: bool = True) -> OccupancyGrid:
    """Noisy log-odds: uneven wall and free evidence, speckle, an unknown band at the edge
    (unknown cells, 0, stay unknown)."""
    rng = np.random.default_rng(seed)
    walls = grid.cells > 0
    cells = np.where(walls, rng.integers(5, 128, walls.shape), rng.integers(-127, -5, walls.shape))
    cells[rng.random(walls.shape) < 0.002] = 60
    cells[grid.cells == 0] = 0
    if unknown_band:
        cells[:, -120:] = 0
    return replace(grid, cells=cells.astype(np.int8))


def python_astar(space: CSpace, start: tuple[int, int], goal: tuple[int, int]) -> float:
    """Textbook heapq A* (octile, same costs and corner rule); returns the cost or inf."""
    blocked, h, w = space.blocked, space.height, space.width
    gr, gc = goal
    diag = math.sqrt(2.0)

    def heur(r: int, c: int) -> float:
        dr, dc = abs(r - gr), abs(c - gc)
        return dr + dc + (diag - 2.0) * min(dr, dc)

    g = {start: 0.0}
    closed: set[tuple[int, int]] = set()
    heap = [(heur(*start), start)]
    while heap:
        _, u = heapq.heappop(heap)
        if u in closed:
            continue
        if u == goal:
            return g[u]
        closed.add(u)
        r, c = u
        for dr in (-1, 0, 1):
            for dc in (-1, 0, 1):
                vr, vc = r + dr, c + dc
                if (dr == dc == 0) or not (0 <= vr < h and 0 <= vc < w) or blocked[vr, vc]:
                    continue
                if dr and dc and (blocked[r + dr, c] or blocked[r, c + dc]):
                    continue
                ng = g[u] + (diag if dr and dc else 1.0)
                if ng < g.get((vr, vc), math.inf):
                    g[(vr, vc)] = ng
                    heapq.heappush(heap, (ng + heur(vr, vc), (vr, vc)))
    return math.inf


def corners(space: CSpace) -> tuple[tuple[int, int], tuple[int, int]]:
    """Free cells of the largest component nearest two opposite corners."""
    biggest = int(np.argmax(np.bincount(space.labels.ravel())[1:]) + 1)
    cells = np.argwhere(space.labels == biggest)
    a, b = cells[np.argmin(cells.sum(axis=1))], cells[np.argmax(cells.sum(axis=1))]
    return (int(a[0]), int(a[1])), (int(b[0]), int(b[1]))


def bench_grid(name: str, grid: OccupancyGrid) -> None:
    space = compute_cspace(grid, CFG)
    start, goal = corners(space)
    s_xy, g_xy = grid_to_world(space, *start), grid_to_world(space, *goal)
    result = plan(space, s_xy, g_xy, CFG)
    ours, ours_cpu = medians_ms(lambda: plan(space, s_xy, g_xy, CFG), 21)
    cfg_astar = replace(CFG, jump_points=False)
    astar_result = plan(space, s_xy, g_xy, cfg_astar)
    astar_ms, astar_cpu = medians_ms(lambda: plan(space, s_xy, g_xy, cfg_astar), 11)
    t0 = time.perf_counter()
    ref_cost = python_astar(space, start, goal)
    py_ms = (time.perf_counter() - t0) * 1e3
    keep = compute_cspace(grid, CFG_KEEP_AWAY)
    keep_ms, keep_cpu = medians_ms(lambda: plan(keep, s_xy, g_xy, CFG_KEEP_AWAY), 11)
    print(f"\n[{name}] {SIZE}x{SIZE}, {int((~space.blocked).sum())} free cells, {start} -> {goal}")
    print(
        f"  optimal octile path (jump point search): median {ours:7.2f} ms (CPU {ours_cpu:.2f})  "
        f"({result.expansions} jump points, cost {result.cost:.3f}, "
        f"{len(result.waypoint_cells)} waypoints, {result.length_m:.2f} m)"
    )
    print(
        f"  same, plain A* (jump_points=False):      median {astar_ms:7.2f} ms "
        f"(CPU {astar_cpu:.2f})  "
        f"({astar_result.expansions} expansions, cost {astar_result.cost:.3f})"
    )
    print(
        f"  baseline plain-Python heapq A*:                 {py_ms:7.1f} ms  "
        f"(cost {ref_cost:.3f})  ratio {py_ms / ours:.0f}x (plain A*: {py_ms / astar_ms:.0f}x)"
    )
    print(
        f"  A* with the default keep-away cost:      median {keep_ms:7.2f} ms (CPU {keep_cpu:.2f})"
    )

    # no path: wall off the goal's room; the answer must come before any search
    closed = grid.cells.copy()
    r, c = goal
    closed[max(r - 30, 0) : r + 30, max(c - 30, 0) : c + 30] = 127
    closed[max(r - 28, 0) : r + 28, max(c - 28, 0) : c + 28] = -127
    walled = compute_cspace(replace(grid, cells=closed), CFG)

    def no_path() -> None:
        try:
            plan(walled, s_xy, g_xy, CFG)
        except NoPathFound:
            return
        raise AssertionError("expected no path")

    none_ms = median_ms(no_path, 21)
    t0 = time.perf_counter()
    assert math.isinf(python_astar(walled, start, goal))
    py_none_ms = (time.perf_counter() - t0) * 1e3
    print(
        f"  no-path answer (components):             median {none_ms:7.3f} ms  "
        f"plain-Python A* {py_none_ms:7.1f} ms  ratio {py_none_ms / none_ms:.0f}x"
    )


def bench_cspace() -> None:
    grid = slam_like(maze_grid())
    compute_cspace(grid, CFG_KEEP_AWAY)
    ours, ours_cpu = medians_ms(lambda: compute_cspace(grid, CFG_KEEP_AWAY), 21)
    radius_cells = CFG.inflation_radius_m / CELL_M
    walls = wall_mask(grid.cells, CFG.occupied_threshold)
    seed = median_ms(lambda: inflate_convolve(walls, radius_cells), 5)
    print(f"\n[C-space] SLAM-like {SIZE}x{SIZE} log-odds map, radius {CFG.inflation_radius_m} m")
    print(
        f"  compute_cspace (EDT mask + keep-away + components): median {ours:6.2f} ms"
        f" (CPU {ours_cpu:.2f})\n"
        f"  seed convolve2d mask only:                          median {seed:6.2f} ms"
        f"  ratio {seed / ours:5.1f}x"
    )


def floor_route(
    seed: int, side_m: float, cfg: PlannerConfig
) -> tuple[Floor, OccupancyGrid, CSpace, tuple[float, float], PlanResult]:
    """A generated `side_m` floor (its true map and C-space), a goal 30-40 m from its start
    (drawn with `seed` among cells 0.3 m clear) and the shortest route there."""
    from bot.floors import FloorSpec, generate_floor

    floor = generate_floor(FloorSpec(seed=seed, width_m=side_m, height_m=side_m))
    res = floor.spec.resolution_m
    truth = OccupancyGrid(np.where(floor.occupied, 127, -127).astype(np.int8), 0.0, 0.0, res)
    space = compute_cspace(truth, cfg)
    start = floor.start_xy_m
    rng = np.random.default_rng(seed)
    free = np.argwhere(space.clearance_m >= 0.3)
    while True:
        r, c = free[int(rng.integers(0, len(free)))]
        goal = grid_to_world(space, int(r), int(c))
        if 30.0 <= math.dist(start, goal) <= 40.0:
            try:
                return floor, truth, space, goal, plan(space, start, goal, cfg)
            except NoPathFound:
                continue


def live_floor_grid(
    seed: int = 0, side_m: float = 100.0, seen_m: float = 12.0
) -> tuple[OccupancyGrid, list[tuple[float, float]], tuple[float, float]]:
    """A 2000 x 2000-cell live map: a generated 100 m floor (0.05 m cells) known only within
    `seen_m` of the first half of the route from its start to a goal about 40 m away (the
    rest unknown, as while driving there), SLAM-like log-odds. Returns the grid, the robot's
    poses along the route's first half (where replans happen) and the goal."""
    from scipy import ndimage

    cfg = replace(CFG, inflation_radius_m=0.12)
    floor, truth, space, goal, route = floor_route(seed, side_m, cfg)
    res = floor.spec.resolution_m
    cells = route.cells[: len(route.cells) // 2]
    seen = np.zeros(floor.occupied.shape, dtype=bool)
    seen[cells[:, 0], cells[:, 1]] = True
    seen = ndimage.distance_transform_edt(~seen) * res <= seen_m
    live = np.where(seen, truth.cells, 0).astype(np.int8)
    poses = [grid_to_world(space, int(r), int(c)) for r, c in cells[:: max(1, len(cells) // 40)]]
    return slam_like(replace(truth, cells=live), unknown_band=False), poses, goal


def bench_live() -> None:
    """Replans on a 2000 x 2000 live map with the node's default costs (keep-away + unknown),
    and with unknown space costing as free (`unknown_weight=0`, the default before it)."""
    grid, poses, goal = live_floor_grid()
    base = replace(CFG_KEEP_AWAY, inflation_radius_m=0.12)
    for cfg, what in (
        (base, "keep-away + unknown cost (the node's), heuristic with the unknown cost"),
        (
            replace(base, unknown_heuristic=False),
            "keep-away + unknown cost, plain octile heuristic (before)",
        ),
        (replace(base, unknown_weight=0.0), "keep-away, unknown costs as free (unknown_weight 0)"),
    ):
        _bench_live_case(grid, poses, goal, cfg, what)


def _bench_live_case(
    grid: OccupancyGrid,
    poses: list[tuple[float, float]],
    goal: tuple[float, float],
    cfg: PlannerConfig,
    what: str,
) -> None:
    space = compute_cspace(grid, cfg)
    plan(space, poses[0], goal, cfg)
    wall, cpu, expansions = [], [], []
    for pose in poses:
        t0, c0 = time.perf_counter(), time.thread_time()
        result = plan(space, pose, goal, cfg)
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.thread_time() - c0) * 1e3)
        expansions.append(result.expansions)
    p95 = float(np.percentile(wall, 95))
    print(
        f"\n[live floor] {grid.cells.shape[1]}x{grid.cells.shape[0]} cells at 0.05 m (a generated "
        f"100 m floor, known 12 m around the way driven), {len(poses)} replans from the way "
        f"to a goal {math.dist(poses[0], goal):.0f} m off, {what}"
    )
    print(
        f"  replan: median {statistics.median(wall):.1f} ms, p95 {p95:.1f} ms (CPU median "
        f"{statistics.median(cpu):.1f}, p95 {float(np.percentile(cpu, 95)):.1f}); median "
        f"{statistics.median(expansions):.0f} expansions; target p95 <= 10 ms: "
        f"{'met' if p95 <= 10.0 else 'NOT met'}"
    )


Step = tuple[tuple[float, float], list[CellWindow]]


def growing_floor(
    seed: int = 0, side_m: float = 100.0, sensor_m: float = 6.0
) -> tuple[PlannerConfig, OccupancyGrid, Iterator[Step], tuple[float, float]]:
    """The 2000 x 2000-cell live map growing as the robot drives: a generated 100 m floor
    (0.05 m cells), SLAM-like log-odds (each cell's value drawn once), known at first only
    within `sensor_m` of the start. The robot moves 0.5 m at a time along the shortest route to
    a goal 30-40 m off (two thirds of the way); each step reveals the floor within `sensor_m`
    of the new pose, in 32 x 32-cell tiles (as SLAM_MAP_TILES brings them).

    Returns the settings (the node's costs), the live map (its cells are updated in place by
    the steps), the steps (each: the new pose and the windows of the tiles that changed) and
    the goal."""
    cfg = replace(CFG_KEEP_AWAY, inflation_radius_m=0.12)
    floor, truth, space, goal, route = floor_route(seed, side_m, cfg)
    res = floor.spec.resolution_m
    noisy = slam_like(truth, unknown_band=False).cells
    way = route.cells[: 2 * len(route.cells) // 3 : max(1, round(0.5 / res))]
    h, w = truth.cells.shape
    known = np.zeros((h, w), dtype=bool)
    live = replace(truth, cells=np.zeros((h, w), dtype=np.int8))
    k = int(sensor_m / res)

    def reveal(pr: int, pc: int) -> list[CellWindow]:
        r0, r1, c0, c1 = max(pr - k, 0), min(pr + k + 1, h), max(pc - k, 0), min(pc + k + 1, w)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        new = ((rr - pr) ** 2 + (cc - pc) ** 2 <= k * k) & ~known[r0:r1, c0:c1]
        known[r0:r1, c0:c1] |= new
        live.cells[r0:r1, c0:c1][new] = noisy[r0:r1, c0:c1][new]
        tiles = {(int(a) // 32, int(b) // 32) for a, b in np.argwhere(new) + np.array([r0, c0])}
        return [(tr * 32, tc * 32, tr * 32 + 32, tc * 32 + 32) for tr, tc in sorted(tiles)]

    reveal(int(way[0, 0]), int(way[0, 1]))

    def steps() -> Iterator[Step]:
        for r, c in way[1:]:
            windows = reveal(int(r), int(c))
            yield grid_to_world(space, int(r), int(c)), windows

    return cfg, live, steps(), goal


def bench_growing() -> None:
    """Replans on the growing 2000 x 2000 live map (`growing_floor`), each after its map
    update (`update_cspace` on the changed tiles, timed apart), in the same run: the replan as
    before (the connected components labelled and the goal ball searched first: a map update
    reset both), `plan` now (searching first, the goal ball carried through the update), and
    D* Lite (`server.planning.dstar`, fed the changed tiles); the costs must agree."""
    cfg, live, steps, goal = growing_floor()
    space = compute_cspace(live, cfg)
    dstar = DStarLite()
    rows: dict[str, tuple[list[float], list[float]]] = {}
    update_ms: list[float] = []
    changed, dists, worst, expansions = 0, [], 0.0, []

    def timed(what: str, fn: Callable[..., PlanResult], *args: object) -> PlanResult:
        t0, c0 = time.perf_counter(), time.thread_time()
        result = fn(*args)
        wall, cpu = rows.setdefault(what, ([], []))
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.thread_time() - c0) * 1e3)
        return result

    def labelled_first(space: CSpace, pose: tuple[float, float]) -> PlanResult:
        assert space.labels is not None
        return plan(space, pose, goal, cfg)

    first = True
    for pose, windows in steps:
        dists.append(math.dist(pose, goal))
        t0 = time.perf_counter()
        space = update_cspace(space, live.cells, windows, cfg)
        update_ms.append((time.perf_counter() - t0) * 1e3)
        changed += len(windows)
        # each sees the map just updated (no components yet); "before" also without the goal
        # ball kept from the last C-space (as main before this: both computed afresh)
        before = timed(
            "before: components, goal ball, then A*",
            labelled_first,
            replace(space, _labels=[], _balls={}),
            pose,
        )
        now = timed("plan now: A* first, goal ball kept", plan, space, pose, goal, cfg)
        incremental = timed(
            "D* Lite (incremental)", dstar.plan, space, pose, goal, cfg, None if first else windows
        )
        first = False
        expansions.append((before.expansions, now.expansions, incremental.expansions))
        assert before.cost == now.cost
        worst = max(worst, abs(incremental.cost - now.cost) / now.cost)
    print(
        f"\n[growing live floor] {live.cells.shape[1]}x{live.cells.shape[0]} cells at 0.05 m, "
        f"{len(update_ms)} replans 0.5 m apart on the way to a goal "
        f"{min(dists):.0f}-{max(dists):.0f} m off, each after a map update revealing 6 m around "
        f"the robot ({changed / len(update_ms):.0f} tiles of 32 x 32 a step), the node's costs "
        f"(keep-away + unknown); D* Lite's first search (a new goal) is counted"
    )
    _print_stats("C-space update (update_cspace)", update_ms)
    for what, (wall, cpu) in rows.items():
        _print_stats(what, wall, cpu)
    med = np.median(np.array(expansions), axis=0)
    print(
        f"  expansions (median): {med[0]:.0f} / {med[1]:.0f} / {med[2]:.0f}; D* Lite's cost vs "
        f"A*'s: worst relative difference {worst:.1e} (restarts {dstar.restarts}, fallbacks "
        f"{dstar.fallbacks})"
    )


def _print_stats(what: str, wall: list[float], cpu: list[float] | None = None) -> None:
    p50, p95 = statistics.median(wall), float(np.percentile(wall, 95))
    line = f"  {what + ':':48s} median {p50:5.1f} ms, p95 {p95:5.1f} ms"
    if cpu is not None:
        line += (
            f" (CPU median {statistics.median(cpu):.1f}, p95 {float(np.percentile(cpu, 95)):.1f})"
        )
    print(line)


def main() -> None:
    load = os.getloadavg()[0]
    print(f"load average {load:.1f} on {os.cpu_count()} CPUs (wall-clock medians suffer above 1)")
    t0 = time.perf_counter()
    warm = compute_cspace(maze_grid(), CFG)
    plan(warm, grid_to_world(warm, 10, 10), grid_to_world(warm, 11, 11), CFG)
    print(f"numba warm-up (compile or cache load): {(time.perf_counter() - t0) * 1e3:.0f} ms")
    if "--growing" in sys.argv[1:]:
        bench_growing()
        return
    if "--live" in sys.argv[1:]:
        bench_live()
        bench_growing()
        return
    bench_cspace()
    bench_grid("maze, 15 % of walls opened (loops)", maze_grid())
    bench_grid("perfect maze (worst case: the path visits most of the maze)", maze_grid(0.0))
    bench_grid("cluttered", cluttered_grid())
    bench_live()
    bench_growing()
    print("\ntargets: A* <= 10 ms, no-path <= 3 ms, C-space <= 20 ms, live replan p95 <= 10 ms")


if __name__ == "__main__":
    main()
