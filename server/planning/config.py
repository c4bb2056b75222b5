"""Planner settings: one frozen dataclass, every field with its unit and reason."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

Heuristic = Literal["octile", "euclidean", "chebyshev"]
StepCosts = Literal["true", "uniform"]


@dataclass(frozen=True)
class PlannerConfig:
    """Settings of the C-space and the grid planner.

    Attributes:
        occupied_threshold: Cells whose int8 log-odds is strictly greater than this are walls.
            The seed thresholded BreezySLAM's 0-255 map (about 128 unknown, 0 occupied) at 120,
            i.e. "a little more occupied than unknown"; our SLAM's export
            ``(32768 - v) * 127 / 32768`` puts that at log-odds +7.9, hence 8.
        free_threshold: Cells whose log-odds is strictly below this are known free; cells in
            ``[free_threshold, occupied_threshold]`` are unknown.
        robot_radius_m: The MaeBot's radius, m (its body is about 0.11 m across).
        inflation_radius_m: Walls are grown by a disc of this radius, m: cells whose centre lies
            within this distance of a wall cell's centre are C-space obstacles. The robot radius
            (0.055 m) plus 6.5 cm for SLAM and tracking error (at 0.09 m, 3.5 cm: the
            autonomy runs touched walls where optimistic plans through unknown space ran along
            the C-space boundary); the sim maze's 0.45 m corridors keep a 0.2 m free lane.
        unknown_as_free: True (optimistic, the default): unknown cells are traversable and the
            path is replanned as the map fills in. False: unknown cells are blocked (not grown).
        clearance_distance_m: Keep-away zone: cells closer than this to a wall (centre to wall
            centre, m) cost extra to enter, so paths run down the middle of corridors. Set it
            at or below `inflation_radius_m` to switch the keep-away cost off.
        clearance_weight: Extra cost of a step into a cell at the inflation boundary, as a
            multiple of the step's length; it falls quadratically to 0 at
            `clearance_distance_m`. 0 gives the plain shortest path. On the sim maze (0.45 m
            corridors) 1.0 makes the crossing about 9 % longer and keeps the path's centre at
            least 0.15 m from wall centres (0.10 m at 0).
        unknown_weight: Extra cost of a step into an unknown cell (with `unknown_as_free`), as a
            multiple of its length: at equal length a route through known free space beats one
            through unknown space, and a route to a goal in unknown space stays in known space
            until the frontier nearest the goal along it (it enters the unknown sooner only where
            that saves more than this share of the unknown part). 0: unknown costs as free.
        unknown_heuristic: With the octile heuristic and true step costs, add the unknown cost
            of the last stretch to a goal in unknown space (`astar.goal_ball`: within the
            distance to the nearest cheaper cell, every step costs `unknown_weight` more): still
            consistent, so still optimal, and fewer expansions. False: the plain octile.
        heuristic: A* heuristic. All three are admissible for the true 1 / sqrt(2) step costs,
            so all give optimal paths; octile is the tightest (fewest expansions).
        step_costs: "true": a step costs its length (1 straight, sqrt(2) diagonal). "uniform":
            every move costs 1 (the seed's A*, Chebyshev distance: paths up to about 11 %
            longer, zigzags as short as straight lines); needs the chebyshev heuristic (the
            others overestimate such costs) and plain A* (jump point search assumes true costs).
        jump_points: Search with jump point search (`server.planning.jps`) when the C-space has no
            keep-away cost (clearance_weight 0): the same optimal paths, an order of magnitude
            fewer heap operations. With a keep-away cost, plain A* runs.
        simplify: Replace the cell path by line-of-sight shortcuts (few waypoints). A shortcut
            never enters a cell with a larger keep-away cost than the cells it replaces.
        dynamic_thresholding: When no path exists at `occupied_threshold`, retry with each
            threshold of `dynamic_thresholds` in turn (the seed's idea: faint walls, e.g. a
            few stray LIDAR hits, stop blocking). Off by default.
        dynamic_thresholds: Relaxed occupied thresholds tried in order, log-odds.
        goal_search_radius_m: A goal inside a C-space obstacle moves to the nearest reachable
            free cell within this distance, m; farther than that it is an error.
        start_search_radius_m: A start inside a C-space obstacle (the robot grazed a wall, or
            the map moved) moves to the nearest free cell within this distance, m (the seed's
            BFS fix).
        max_goal_beyond_m: A goal outside the map is planned to through unknown space (when
            `unknown_as_free`) if it lies at most this far beyond the known map, m; farther
            is refused (GOAL_OUTSIDE_MAP).
        beyond_margin_m: Unknown space added around the start and such a goal, m.
        max_plan_cells: Most cells a search beyond the map covers: a larger area is searched
            with cells merged (2 x 2, 3 x 3, ...) to stay within it, which bounds its time and
            memory (about 30 bytes a cell).
        corner_cut_m: The node's path (`PlannerSession`) has its corners rounded
            (`server.planning.smooth.round_corners`): cut this far before and after each
            corner where the cut stays in free space, then half as far, twice more; 0: off, m.
    """

    occupied_threshold: int = 8
    free_threshold: int = 0
    robot_radius_m: float = 0.055
    inflation_radius_m: float = 0.12
    unknown_as_free: bool = True
    clearance_distance_m: float = 0.2
    clearance_weight: float = 1.0
    unknown_weight: float = 0.3
    unknown_heuristic: bool = True
    heuristic: Heuristic = "octile"
    step_costs: StepCosts = "true"
    jump_points: bool = True
    simplify: bool = True
    dynamic_thresholding: bool = False
    dynamic_thresholds: tuple[int, ...] = field(default=(40, 80, 120))
    goal_search_radius_m: float = 0.5
    start_search_radius_m: float = 0.3
    max_goal_beyond_m: float = 50.0
    beyond_margin_m: float = 1.0
    max_plan_cells: int = 4_000_000
    corner_cut_m: float = 0.15

    def __post_init__(self) -> None:
        if not -128 <= self.occupied_threshold <= 127:
            raise ValueError("occupied_threshold must be an int8 log-odds value")
        if self.free_threshold > self.occupied_threshold + 1:
            raise ValueError("free_threshold must not exceed occupied_threshold + 1")
        if self.inflation_radius_m < 0 or self.robot_radius_m < 0:
            raise ValueError("radii must be >= 0 m")
        if not self.unknown_weight >= 0:
            raise ValueError(f"unknown_weight must be >= 0, got {self.unknown_weight}")
        if self.clearance_weight < 0:
            raise ValueError("clearance_weight must be >= 0")
        if self.heuristic not in ("octile", "euclidean", "chebyshev"):
            raise ValueError(f"unknown heuristic {self.heuristic!r}")
        if self.step_costs not in ("true", "uniform"):
            raise ValueError(f"step_costs must be true or uniform, not {self.step_costs!r}")
        if self.step_costs == "uniform" and self.heuristic != "chebyshev":
            raise ValueError("uniform step costs need the chebyshev heuristic")
        if self.goal_search_radius_m < 0 or self.start_search_radius_m < 0:
            raise ValueError("search radii must be >= 0 m")
        if self.max_goal_beyond_m < 0 or self.beyond_margin_m < 0:
            raise ValueError("max_goal_beyond_m and beyond_margin_m must be >= 0 m")
        if self.max_plan_cells < 1024:
            raise ValueError("max_plan_cells must be >= 1024")
        if not self.corner_cut_m >= 0:
            raise ValueError(f"corner_cut_m must be >= 0 m, got {self.corner_cut_m}")


SEED = PlannerConfig(
    step_costs="uniform",
    heuristic="chebyshev",
    clearance_weight=0.0,
    unknown_weight=0.0,
    jump_points=False,
    corner_cut_m=0.0,
)
"""The seed's A*: 8-connected, every move costing 1 (Chebyshev), no keep-away cost near walls.
Its C-space (walls above VALID_THRESHOLD 120 of BreezySLAM's 8-bit map, grown by a disc) is
the default's: the threshold is the same (log-odds 8), and the distance-transform mask equals
the seed's convolution (tests/planning/test_cspace.py)."""

PRESETS: dict[str, PlannerConfig] = {"default": PlannerConfig(), "seed": SEED}
"""Named planner settings (`botlab node planner --preset NAME`)."""
