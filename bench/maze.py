"""Autonomy benchmark: time to cross the maze with SLAM + planner + guidance, vs the oracle.

Each run starts the whole stack as separate processes on a private LCM URL (ttl=0):
`botlab sim --world W --speed K`, `botlab node slam`, `botlab node planner`,
`botlab node guidance` (and `botlab node explorer` for exploration). The robot knows no map.
A PATH_REQUEST sends it across the world; the run ends when GUIDANCE_STATUS says REACHED
(or FAILED, or the sim-time budget runs out). Measured from ground truth (TRUE_POSE): the final
position and heading error, the sim time taken, collisions (the sim's own count, from its log),
the closest approach to a wall, replans and recoveries.

The oracle is the shortest path in the TRUE map (the planner's A* on the world's occupancy grid,
the same C-space inflation, no keep-away cost), driven at the speed limit: length / max speed.
The ratio run time / oracle time is the figure of merit (target ≤ 1.3, issue 18).

Usage: `python bench/maze.py [--runs 3] [--speed 4] [--world maze] [--explore]`.
The functions here are also what `tests/autonomy/` runs.
"""

from __future__ import annotations

import argparse
import itertools
import math
import os
import re
import signal
import statistics
import subprocess
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from bot.sim.physics import PlantConfig, clearance_map
from bot.world import World, load_world
from botlab import codec
from botlab.bus import Bus
from botlab.channels import (
    CONTROLLER_PATH,
    EXPLORATION_CMD,
    EXPLORATION_STATUS,
    GUIDANCE_STATUS,
    MBOT_VEL_CMD,
    PATH_REQUEST,
    PLANNER_STATUS,
    SIM_STATUS,
    SLAM_MAP,
    SLAM_POSE,
    TRUE_POSE,
)
from botlab.cli import command
from botlab.codec import (
    grid_from_lcm,
    pose_from_lcm,
    pose_to_lcm,
    s_to_us,
    twist_from_lcm,
)
from botlab.types import OccupancyGrid, Pose2D, wrap_angle
from lcmtypes import (
    exploration_cmd_t,
    exploration_status_t,
    guidance_status_t,
    occupancy_grid_t,
    path2D_t,
    planner_request_t,
    planner_status_t,
    pose2D_t,
    sim_status_t,
    twist2D_t,
)
from server.exploration.frontier import known_free_fraction
from server.guidance.config import GuidanceConfig
from server.planning import astar
from server.planning.config import PlannerConfig
from server.planning.cspace import compute_cspace
from server.planning.frames import world_to_cells

ROOT = Path(__file__).resolve().parents[1]
Sample = TypeVar("Sample", bound=tuple[Any, ...])
INFLATION_M = 0.12
"""C-space inflation of the runs, m: the planner's 0.09 m default leaves the robot's edge
3.5 cm from a wall on the C-space boundary, and the optimistic plans through unknown space
often run there."""
NODE_ARGS: dict[str, list[str]] = {
    "planner": ["--inflation-radius-m", str(INFLATION_M)],
    "explorer": ["--inflation-radius-m", str(INFLATION_M)],
}
PLANNED_CODES = (planner_status_t.PLANNED, planner_status_t.GOAL_ADJUSTED)

GOALS: dict[str, Pose2D] = {
    # across the maze: from the start cell (bottom left) to the top-right cell
    "maze": Pose2D(4.725, 4.725, math.pi / 2),
    # across the yard, among the trees: to the far corner
    "yard": Pose2D(6.9, 6.9, 0.0),
}


def free_url() -> str:
    """A private LCM URL (ttl=0) on a random port."""
    port = np.random.default_rng(os.getpid() + time.monotonic_ns()).integers(20000, 60000)
    return f"udpm://239.255.76.67:{int(port)}?ttl=0"


def oracle(world: World, goal: Pose2D, max_speed_m_s: float) -> tuple[float, float]:
    """Shortest path length in the true map (m) and its time at the speed limit (s)."""
    length_m, _ = oracle_path(world, goal)
    return length_m, length_m / max_speed_m_s


def oracle_path(world: World, goal: Pose2D) -> tuple[float, float]:
    """Shortest path in the true map: its length (m) and the sum of its turns (rad), counting
    the turn from the start heading onto it and onto the goal heading at its end."""
    cfg = PlannerConfig(clearance_weight=0.0, inflation_radius_m=INFLATION_M)
    space = compute_cspace(world.to_occupancy_grid(), cfg)
    result = astar.plan(space, (world.start.x, world.start.y), (goal.x, goal.y), cfg)
    xy = result.waypoints_xy_m
    headings = [world.start.theta]
    headings += [math.atan2(b[1] - a[1], b[0] - a[0]) for a, b in itertools.pairwise(xy)]
    headings.append(goal.theta)
    turns = sum(abs(wrap_angle(b - a)) for a, b in itertools.pairwise(headings))
    return result.length_m, turns


@dataclass
class Observer:
    """Listens to the stack's outputs during a run."""

    bus: Bus
    truth: list[Pose2D] = field(default_factory=list)
    slam: Pose2D | None = None
    slam_count: int = 0
    grid: OccupancyGrid | None = None
    map_count: int = 0
    guidance: guidance_status_t | None = None
    planner: list[planner_status_t] = field(default_factory=list)
    exploration: exploration_status_t | None = None
    max_replans: int = 0
    max_recoveries: int = 0
    pairs: list[tuple[Pose2D, Pose2D]] = field(default_factory=list)
    """(SLAM pose, latest true pose) at each SLAM pose."""
    cmds: list[tuple[float, float, float, float]] = field(default_factory=list)
    """(sim time at arrival s, vx m/s, wz rad/s, its stamp s) of each MBOT_VEL_CMD: arrival
    minus stamp is how far guidance lags the sim."""
    paths: list[tuple[float, list[Pose2D]]] = field(default_factory=list)
    """(sim time at arrival s, waypoints in the map frame) of each CONTROLLER_PATH."""
    modes: list[tuple[float, int, str]] = field(default_factory=list)
    """(sim time at arrival s, state, message) of each GUIDANCE_STATUS."""
    collision_counts: list[tuple[float, int]] = field(default_factory=list)
    """(sim time s, count) of each SIM_STATUS: a count going up is a wall contact in between."""

    def __post_init__(self) -> None:
        self.bus.subscribe(TRUE_POSE, pose2D_t, self._on_truth)
        self.bus.subscribe(SLAM_POSE, pose2D_t, self._on_slam)
        self.bus.subscribe(SLAM_MAP, occupancy_grid_t, self._on_map)
        self.bus.subscribe(GUIDANCE_STATUS, guidance_status_t, self._on_guidance)
        self.bus.subscribe(PLANNER_STATUS, planner_status_t, self.planner.append)
        self.bus.subscribe(EXPLORATION_STATUS, exploration_status_t, self._on_exploration)
        self.bus.subscribe(MBOT_VEL_CMD, twist2D_t, self._on_cmd)
        self.bus.subscribe(CONTROLLER_PATH, path2D_t, self._on_path)
        self.bus.subscribe(SIM_STATUS, sim_status_t, self._on_sim_status)

    def _on_cmd(self, msg: twist2D_t) -> None:
        cmd = twist_from_lcm(msg)
        self.cmds.append((self.sim_now_s, cmd.vx, cmd.wz, cmd.t))

    def _on_path(self, msg: path2D_t) -> None:
        self.paths.append((self.sim_now_s, list(codec.PATH.from_lcm(msg).poses)))

    def _on_sim_status(self, msg: sim_status_t) -> None:
        self.collision_counts.append((msg.utime / 1e6, int(msg.collisions)))

    def _on_truth(self, msg: pose2D_t) -> None:
        self.truth.append(pose_from_lcm(msg))

    def _on_slam(self, msg: pose2D_t) -> None:
        self.slam = pose_from_lcm(msg)
        self.slam_count += 1
        if self.truth:
            self.pairs.append((self.slam, self.truth[-1]))

    def _on_map(self, msg: occupancy_grid_t) -> None:
        self.grid = grid_from_lcm(msg)
        self.map_count += 1

    def _on_guidance(self, msg: guidance_status_t) -> None:
        self.guidance = msg
        self.modes.append((self.sim_now_s, int(msg.state), msg.message))
        self.max_replans = max(self.max_replans, int(msg.replan_requests))
        self.max_recoveries = max(self.max_recoveries, int(msg.recoveries))

    def _on_exploration(self, msg: exploration_status_t) -> None:
        self.exploration = msg

    def pump(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.bus.handle(0.02)

    @property
    def sim_now_s(self) -> float:
        return self.truth[-1].t if self.truth else 0.0


@dataclass
class RunResult:
    """One run's figures (all from ground truth unless said otherwise)."""

    world: str
    outcome: str
    error_m: float = math.nan
    slam_goal_error_m: float = math.nan
    """Distance from SLAM's last pose estimate (in the world frame) to the goal, m: where the
    goal checker thinks the robot is; `error_m` is where it is."""
    heading_error_deg: float = math.nan
    sim_time_s: float = math.nan
    first_plan_s: float = math.nan
    driven_m: float = math.nan
    wall_time_s: float = math.nan
    collisions: int = -1
    min_clearance_m: float = math.nan
    replans: int = 0
    recoveries: int = 0
    planner_replans: int = 0
    coverage: float = math.nan
    """Share of the true free cells the SLAM map has seen (free or drawn as wall)."""
    coverage_free: float = math.nan
    """Share of the true free cells the SLAM map knows as free."""
    home_error_m: float = math.nan
    slam_error_max_m: float = math.nan
    slam_error_end_m: float = math.nan
    logs: Path | None = None
    contacts: list[Pose2D] = field(default_factory=list)
    contact_notes: list[str] = field(default_factory=list)
    """What happened at each wall contact the sim counted (`contact_notes`)."""
    cpu_s: dict[str, float] = field(default_factory=dict)
    """CPU time each process used in the run, s."""
    drive_cpu_s: dict[str, float] = field(default_factory=dict)
    """CPU time each process used from the goal request to the end (driving there), s."""
    drive_wall_s: float = math.nan
    """Wall time from the goal request to the end, s."""
    final_pose: Pose2D | None = None
    """The last true pose (lockstep runs: the same to the bit from run to run)."""

    def line(self) -> str:
        parts = [
            f"{self.world}: {self.outcome}",
            f"error {self.error_m * 100:.1f} cm (SLAM's estimate {self.slam_goal_error_m * 100:.1f}"
            f" cm), heading {self.heading_error_deg:.1f}°",
            f"{self.sim_time_s:.1f} s sim from the first plan (+{self.first_plan_s:.1f} s to it;"
            f" {self.wall_time_s:.0f} s wall)",
            f"driven {self.driven_m:.2f} m",
            f"collisions {self.collisions}, min clearance {self.min_clearance_m * 100:.1f} cm",
            f"replans {self.replans} (planner {self.planner_replans}), "
            f"recoveries {self.recoveries}",
            f"SLAM error max {self.slam_error_max_m * 100:.1f} cm / end "
            f"{self.slam_error_end_m * 100:.1f} cm",
        ]
        if self.cpu_s:
            parts.append("CPU " + " ".join(f"{k} {v:.1f} s" for k, v in self.cpu_s.items()))
        if self.drive_cpu_s and self.drive_wall_s > 0:
            share = {k: v / self.drive_wall_s * 100 for k, v in self.drive_cpu_s.items()}
            parts.append(
                f"while driving ({self.drive_wall_s:.0f} s wall): "
                + " ".join(f"{k} {v:.1f} s ({share[k]:.1f} %)" for k, v in self.drive_cpu_s.items())
            )
        if math.isfinite(self.coverage):
            parts.append(
                f"coverage {self.coverage * 100:.1f} % seen, {self.coverage_free * 100:.1f} % "
                "known free"
            )
        if math.isfinite(self.home_error_m):
            parts.append(f"home error {self.home_error_m * 100:.1f} cm")
        return "; ".join([", ".join(parts), *self.contact_notes])


class Stack:
    """The processes of one run (sim and nodes), their logs in `log_dir`."""

    def __init__(
        self,
        world: str,
        speed: float,
        seed: int,
        url: str,
        log_dir: Path,
        nodes: tuple[str, ...],
        extra: dict[str, list[str]] | None = None,
    ) -> None:
        self.log_dir = log_dir
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        argv = {"sim": command("sim", "--world", world, "--speed", str(speed), "--seed", str(seed))}
        for name in nodes:
            argv[name] = command("node", name)
        for name, more in (extra or {}).items():
            if name in argv:
                argv[name] = [*argv[name], *more]
        for name, args in argv.items():
            log = open(log_dir / f"{name}.log", "wb")  # noqa: SIM115 - closed with the process
            self.procs[name] = subprocess.Popen(
                [*args, "--lcm-url", url], stdout=log, stderr=subprocess.STDOUT, cwd=ROOT
            )

    def dead(self) -> list[str]:
        return [n for n, p in self.procs.items() if p.poll() is not None]

    def cpu_s(self) -> dict[str, float]:
        """CPU time (user + system) each process has used so far, s (Linux /proc; NaN
        elsewhere or once a process is gone)."""
        out = {}
        tick_s = 1.0 / os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else math.nan
        for name, p in self.procs.items():
            try:
                fields = Path(f"/proc/{p.pid}/stat").read_text().rsplit(")", 1)[1].split()
                out[name] = (int(fields[11]) + int(fields[12])) * tick_s
            except (OSError, IndexError, ValueError):
                out[name] = math.nan
        return out

    def stop(self) -> None:
        for p in self.procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        deadline = time.monotonic() + 10.0
        for p in self.procs.values():
            try:
                p.wait(timeout=max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()

    def sim_collisions(self) -> int:
        """The sim's collision count, from its last progress line (-1 if none)."""
        found = re.findall(r"(\d+) collisions", (self.log_dir / "sim.log").read_text("utf-8"))
        return int(found[-1]) if found else -1


def _wait_ready(obs: Observer, stack: Stack, timeout_s: float) -> str | None:
    """Wait until SLAM publishes poses and a map and guidance its status (a path published
    before guidance subscribed would be lost); an error message if they do not."""
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        obs.pump(0.2)
        if stack.dead():
            return f"process died: {stack.dead()}"
        slam = obs.slam_count >= 3 and obs.map_count >= 1 and obs.truth
        if slam and obs.guidance is not None:
            return None
    return "SLAM or guidance did not start (no SLAM_POSE / SLAM_MAP / GUIDANCE_STATUS)"


def _map_from_world(obs: Observer) -> Pose2D:
    """The world frame in the SLAM map frame, from the robot standing still at its start."""
    assert obs.slam is not None and obs.truth
    return obs.slam.compose(obs.truth[-1].inverse())


def _edge_clearance(world: World, truth: list[Pose2D]) -> npt.NDArray[np.float64]:
    """Distance from the robot's edge to the nearest wall at each true pose, m (cell-centre
    accuracy: ±half a cell)."""
    clear = clearance_map(world)
    xy = np.array([(p.x, p.y) for p in truth]).reshape(-1, 2)
    rc = world_to_cells(world.to_occupancy_grid(), xy)
    rows = np.clip(rc[:, 0], 0, world.height - 1)
    cols = np.clip(rc[:, 1], 0, world.width - 1)
    edge: npt.NDArray[np.float64] = clear[rows, cols] - PlantConfig().footprint_radius_m
    return edge


def _clearance(world: World, truth: list[Pose2D]) -> float:
    """Smallest distance from the robot's edge to a wall along the true trajectory, m."""
    return float(_edge_clearance(world, truth).min()) if truth else math.nan


def _driven(truth: list[Pose2D]) -> float:
    """Length of the true trajectory, m."""
    xy = np.array([(p.x, p.y) for p in truth]).reshape(-1, 2)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0


def contacts(world: World, truth: list[Pose2D], within_m: float = 0.015) -> list[Pose2D]:
    """True poses where the robot first came within `within_m` of a wall (one per approach)."""
    if not truth:
        return []
    close = _edge_clearance(world, truth) < within_m
    starts = np.flatnonzero(close & ~np.concatenate([[False], close[:-1]]))
    return [truth[int(i)] for i in starts]


def _at(samples: list[Sample], t_s: float) -> Sample | None:
    """The last sample (its first element the time, s) at or before t_s, or None."""
    before = [s for s in samples if s[0] <= t_s]
    return before[-1] if before else None


def contact_notes(world: World, obs: Observer, m_w: Pose2D) -> list[str]:
    """One line per wall contact the sim counted: when, where (the closest true pose in the
    SIM_STATUS second that counted it), what guidance was doing and commanding, and how far the
    contact lay from the path then being followed and from the SLAM pose."""
    notes: list[str] = []
    w_m = m_w.inverse()
    times = np.array([p.t for p in obs.truth])
    counts = obs.collision_counts
    for (t0, c0), (t1, c1) in itertools.pairwise(counts):
        if c1 <= c0 or not len(times):
            continue
        window = np.flatnonzero((times > t0 - 0.1) & (times <= t1))
        if not len(window):
            continue
        edge = _edge_clearance(world, [obs.truth[int(i)] for i in window])
        k = int(window[int(np.argmin(edge))])
        at = obs.truth[k]
        cmd = _at(obs.cmds, at.t)
        mode = _at(obs.modes, at.t)
        path = _at(obs.paths, at.t)
        parts = [
            f"contact {c1} at t={at.t:.2f} s ({at.x:.3f}, {at.y:.3f}, "
            f"{math.degrees(at.theta):.0f}°), edge {edge.min() * 100:.1f} cm"
        ]
        if cmd is not None:
            parts.append(f"cmd vx {cmd[1]:.2f} m/s wz {cmd[2]:.2f} rad/s")
        if mode is not None:
            parts.append(f"guidance {mode[1]} '{mode[2]}'")
        if path is not None:
            xy = [w_m.compose(p) for p in path[1]]
            off = _path_distance([(p.x, p.y) for p in xy], (at.x, at.y))
            parts.append(f"path {at.t - path[0]:.2f} s old, {off * 100:.1f} cm from it")
        slam = [s for s, _ in obs.pairs if s.t <= at.t]
        if slam:
            p = w_m.compose(slam[-1])
            parts.append(f"SLAM {math.hypot(p.x - at.x, p.y - at.y) * 100:.1f} cm off")
        notes.append(", ".join(parts))
    return notes


def _path_distance(xy: list[tuple[float, float]], p: tuple[float, float]) -> float:
    """Distance from p to the polyline xy, m (inf for an empty one)."""
    if len(xy) == 1:
        return math.hypot(p[0] - xy[0][0], p[1] - xy[0][1])
    best = math.inf
    for (ax, ay), (bx, by) in itertools.pairwise(xy):
        dx, dy = bx - ax, by - ay
        length2 = dx * dx + dy * dy
        f = 0.0 if length2 == 0 else ((p[0] - ax) * dx + (p[1] - ay) * dy) / length2
        f = min(max(f, 0.0), 1.0)
        best = min(best, math.hypot(p[0] - ax - f * dx, p[1] - ay - f * dy))
    return best


def save_trace(obs: Observer, m_w: Pose2D, path: Path) -> None:
    """The run's record for a post-mortem (`np.load`): true poses, SLAM poses (map frame),
    commands (with their stamps), paths (flattened: t, index, x, y, theta; map frame), guidance
    states, collision counts, and the map-from-world transform."""
    flat = [(t, i, p.x, p.y, p.theta) for t, poses in obs.paths for i, p in enumerate(poses)]
    np.savez_compressed(
        path,
        truth=np.array([(p.t, p.x, p.y, p.theta) for p in obs.truth]).reshape(-1, 4),
        slam=np.array([(p.t, p.x, p.y, p.theta) for p, _ in obs.pairs]).reshape(-1, 4),
        cmds=np.array(obs.cmds).reshape(-1, 4),
        paths=np.array(flat).reshape(-1, 5),
        modes=np.array([(t, s) for t, s, _ in obs.modes]).reshape(-1, 2),
        collisions=np.array(obs.collision_counts).reshape(-1, 2),
        map_from_world=(m_w.x, m_w.y, m_w.theta),
    )


def _slam_errors(obs: Observer, m_w: Pose2D) -> tuple[float, float]:
    """Largest and last distance between the SLAM pose (in the world frame) and the true pose
    at the same utime, m."""
    if not obs.pairs or not obs.truth:
        return math.nan, math.nan
    w_m = m_w.inverse()
    times = np.array([p.t for p in obs.truth])
    errors = []
    for slam, _ in obs.pairs:
        k = int(np.clip(np.searchsorted(times, slam.t), 0, len(times) - 1))
        truth = obs.truth[k]
        if abs(truth.t - slam.t) > 0.05:
            continue
        p = w_m.compose(slam)
        errors.append(math.hypot(p.x - truth.x, p.y - truth.y))
    return (max(errors), errors[-1]) if errors else (math.nan, math.nan)


def _slam_goal_error(obs: Observer, m_w: Pose2D, goal: Pose2D) -> float:
    """Distance from the last SLAM pose (taken to the world frame) to the goal, m."""
    if obs.slam is None:
        return math.nan
    p = m_w.inverse().compose(obs.slam)
    return math.hypot(p.x - goal.x, p.y - goal.y)


def _request(obs: Observer, goal_map: Pose2D) -> None:
    msg = planner_request_t()
    msg.utime = s_to_us(obs.sim_now_s)
    msg.goal = pose_to_lcm(replace(goal_map, t=obs.sim_now_s))
    msg.require_plan = True
    obs.bus.publish(PATH_REQUEST, msg)


def drive_to_goal(
    world_name: str = "maze",
    *,
    goal: Pose2D | None = None,
    speed: float = 3.0,
    seed: int = 0,
    budget_sim_s: float = 240.0,
    log_dir: Path | None = None,
    url: str | None = None,
) -> RunResult:
    """One run: the stack drives the robot to `goal` (world frame) in an unknown world."""
    world = load_world(world_name)
    goal = goal or GOALS[world_name]
    log_dir = log_dir or Path(tempfile.mkdtemp(prefix=f"botlab-{Path(world_name).stem}-"))
    url = url or free_url()
    bus = Bus(url)
    obs = Observer(bus)
    wall0 = time.monotonic()
    nodes = ("slam", "planner", "guidance")
    stack = Stack(world_name, speed, seed, url, log_dir, nodes, NODE_ARGS)
    result = RunResult(world_name, "not started", logs=log_dir)
    try:
        error = _wait_ready(obs, stack, 90.0)
        if error:
            result.outcome = error
            return result
        obs.pump(1.0)
        m_w = _map_from_world(obs)
        goal_map = m_w.compose(goal)
        t0 = obs.sim_now_s
        cpu0, drive0 = stack.cpu_s(), time.monotonic()
        _request(obs, goal_map)
        result.outcome = "timed out"
        last_request = time.monotonic()
        while obs.sim_now_s - t0 < budget_sim_s and time.monotonic() - wall0 < budget_sim_s * 3:
            obs.pump(0.1)
            if stack.dead():
                result.outcome = f"process died: {stack.dead()}"
                break
            g = obs.guidance
            if g is None or math.isnan(g.goal.x):
                if not obs.planner and time.monotonic() - last_request > 3.0:
                    _request(obs, goal_map)  # the planner may have started late
                    last_request = time.monotonic()
                continue
            near = math.hypot(g.goal.x - goal_map.x, g.goal.y - goal_map.y) < 0.3
            if near and g.state == guidance_status_t.REACHED:
                result.outcome = "reached"
                break
            if near and g.state == guidance_status_t.FAILED:
                result.outcome = f"guidance failed: {g.message}"
                break
        end = obs.truth[-1]
        # timed from the first plan: the planner's first call compiles its numba kernels
        planned = [s.utime / 1e6 for s in obs.planner if s.result in PLANNED_CODES]
        result.first_plan_s = planned[0] - t0 if planned else math.nan
        result.sim_time_s = end.t - (planned[0] if planned else t0)
        result.error_m = math.hypot(end.x - goal.x, end.y - goal.y)
        result.slam_goal_error_m = _slam_goal_error(obs, m_w, goal)
        result.heading_error_deg = abs(math.degrees(wrap_angle(end.theta - goal.theta)))
        result.replans = obs.max_replans
        result.recoveries = obs.max_recoveries
        result.planner_replans = max((int(s.replans) for s in obs.planner), default=0)
        result.min_clearance_m = _clearance(world, obs.truth)
        result.contacts = contacts(world, obs.truth)
        result.contact_notes = contact_notes(world, obs, m_w)
        save_trace(obs, m_w, log_dir / "trace.npz")
        result.driven_m = _driven(obs.truth)
        result.slam_error_max_m, result.slam_error_end_m = _slam_errors(obs, m_w)
        result.drive_wall_s = time.monotonic() - drive0
        cpu1 = stack.cpu_s()
        result.drive_cpu_s = {k: cpu1[k] - cpu0[k] for k in cpu1 if k in cpu0}
    finally:
        result.cpu_s = stack.cpu_s()
        stack.stop()
        bus.stop()
        result.wall_time_s = time.monotonic() - wall0
        result.collisions = stack.sim_collisions()
    return result


def drive_to_goal_lockstep(
    world_name: str = "maze",
    *,
    goal: Pose2D | None = None,
    seed: int = 0,
    budget_sim_s: float = 240.0,
    log_dir: Path | None = None,
) -> RunResult:
    """`drive_to_goal` in lockstep (`server.lockstep`): the sim and the nodes in this process,
    stepped together on sim time, so the run is the same whatever the machine's load. The
    request goes out at a fixed sim time (the stack's readiness is a matter of steps)."""
    from bot.node import SimNodeConfig
    from server.lockstep import Lockstep

    world = load_world(world_name)
    goal = goal or GOALS[world_name]
    log_dir = log_dir or Path(tempfile.mkdtemp(prefix=f"botlab-lockstep-{Path(world_name).stem}-"))
    log_dir.mkdir(parents=True, exist_ok=True)
    wall0 = time.monotonic()
    stack = Lockstep(SimNodeConfig(world=world_name, seed=seed), node_args=NODE_ARGS)
    obs = Observer(stack.bus)
    result = RunResult(world_name, "not started", logs=log_dir)
    try:
        stack.run_for(2.0)  # SLAM's first poses and map, the robot at rest
        if not (obs.slam_count >= 3 and obs.map_count >= 1 and obs.guidance is not None):
            result.outcome = (
                "SLAM or guidance did not start (no SLAM_POSE / SLAM_MAP / GUIDANCE_STATUS)"
            )
            return result
        m_w = _map_from_world(obs)
        goal_map = m_w.compose(goal)
        t0 = obs.sim_now_s
        _request(obs, goal_map)
        result.outcome = "timed out"

        def settled() -> bool:
            g = obs.guidance
            if g is None or math.isnan(g.goal.x):
                return False
            near = math.hypot(g.goal.x - goal_map.x, g.goal.y - goal_map.y) < 0.3
            return near and g.state in (guidance_status_t.REACHED, guidance_status_t.FAILED)

        if stack.run_for(budget_sim_s, settled):
            g = obs.guidance
            assert g is not None
            reached = g.state == guidance_status_t.REACHED
            result.outcome = "reached" if reached else f"guidance failed: {g.message}"
        end = obs.truth[-1]
        planned = [s.utime / 1e6 for s in obs.planner if s.result in PLANNED_CODES]
        result.first_plan_s = planned[0] - t0 if planned else math.nan
        result.sim_time_s = end.t - (planned[0] if planned else t0)
        result.error_m = math.hypot(end.x - goal.x, end.y - goal.y)
        result.slam_goal_error_m = _slam_goal_error(obs, m_w, goal)
        result.heading_error_deg = abs(math.degrees(wrap_angle(end.theta - goal.theta)))
        result.replans = obs.max_replans
        result.recoveries = obs.max_recoveries
        result.planner_replans = max((int(s.replans) for s in obs.planner), default=0)
        result.min_clearance_m = _clearance(world, obs.truth)
        result.contacts = contacts(world, obs.truth)
        result.contact_notes = contact_notes(world, obs, m_w)
        save_trace(obs, m_w, log_dir / "trace.npz")
        result.driven_m = _driven(obs.truth)
        result.slam_error_max_m, result.slam_error_end_m = _slam_errors(obs, m_w)
        result.final_pose = end
    finally:
        result.collisions = int(stack.sim.bot.collisions)
        stack.close()
        result.wall_time_s = time.monotonic() - wall0
    return result


def explore(
    world_name: str = "maze",
    *,
    speed: float = 3.0,
    seed: int = 0,
    budget_sim_s: float = 600.0,
    log_dir: Path | None = None,
    url: str | None = None,
) -> RunResult:
    """One exploration run: START, until COMPLETED/FAILED; coverage of the true free area."""
    world = load_world(world_name)
    log_dir = log_dir or Path(tempfile.mkdtemp(prefix=f"botlab-explore-{Path(world_name).stem}-"))
    url = url or free_url()
    bus = Bus(url)
    obs = Observer(bus)
    wall0 = time.monotonic()
    nodes = ("slam", "planner", "guidance", "explorer")
    stack = Stack(world_name, speed, seed, url, log_dir, nodes, NODE_ARGS)
    result = RunResult(world_name, "not started", logs=log_dir)
    try:
        error = _wait_ready(obs, stack, 90.0)
        if error:
            result.outcome = error
            return result
        obs.pump(1.0)
        m_w = _map_from_world(obs)
        home = obs.truth[-1]
        t0 = obs.sim_now_s
        cmd = exploration_cmd_t()
        cmd.utime = s_to_us(t0)
        cmd.command, cmd.return_home = exploration_cmd_t.START, True
        bus.publish(EXPLORATION_CMD, cmd)
        sent = time.monotonic()
        result.outcome = "timed out"
        while obs.sim_now_s - t0 < budget_sim_s and time.monotonic() - wall0 < budget_sim_s * 3:
            obs.pump(0.2)
            if stack.dead():
                result.outcome = f"process died: {stack.dead()}"
                break
            e = obs.exploration
            if e is None and time.monotonic() - sent > 3.0:
                # no status: the explorer was not subscribed yet (it starts slower than SLAM
                # on a busy machine) and the START was lost; a START it did get answers at once
                bus.publish(EXPLORATION_CMD, cmd)
                sent = time.monotonic()
            if e is not None and e.state == exploration_status_t.STATE_COMPLETED_EXPLORATION:
                result.outcome = "completed"
                break
            if e is not None and e.state == exploration_status_t.STATE_FAILED_EXPLORATION:
                result.outcome = "failed"
                break
        obs.pump(1.5)  # the last map
        end = obs.truth[-1]
        result.sim_time_s = end.t - t0
        result.home_error_m = math.hypot(end.x - home.x, end.y - home.y)
        result.replans = obs.max_replans
        result.recoveries = obs.max_recoveries
        result.min_clearance_m = _clearance(world, obs.truth)
        result.contacts = contacts(world, obs.truth)
        result.contact_notes = contact_notes(world, obs, m_w)
        save_trace(obs, m_w, log_dir / "trace.npz")
        result.driven_m = _driven(obs.truth)
        result.slam_error_max_m, result.slam_error_end_m = _slam_errors(obs, m_w)
        if obs.grid is not None:
            g = obs.grid
            np.savez_compressed(
                log_dir / "slam_map.npz",
                cells=g.cells,
                origin=(g.origin_x_m, g.origin_y_m),
                cell_size_m=g.cell_size_m,
                map_from_world=(m_w.x, m_w.y, m_w.theta),
            )
            world_free = ~world.occupied & ~world.unknown
            planner_cfg = PlannerConfig(inflation_radius_m=INFLATION_M)
            frame = world.to_occupancy_grid()
            result.coverage = known_free_fraction(
                obs.grid, world_free, frame, planner_cfg, map_from_world=m_w, observed=True
            )
            result.coverage_free = known_free_fraction(
                obs.grid, world_free, frame, planner_cfg, map_from_world=m_w
            )
    finally:
        result.cpu_s = stack.cpu_s()
        stack.stop()
        bus.stop()
        result.wall_time_s = time.monotonic() - wall0
        result.collisions = stack.sim_collisions()
    return result


FAR_GOAL_M = (25.0, 40.0)
"""Goals on floors are this far from the start along the shortest path in the true map, m."""


def far_goal(world: World, seed: int, span_m: tuple[float, float] = FAR_GOAL_M) -> Pose2D:
    """A goal `span_m` away from the world's start along the true map's shortest path, drawn
    with `seed` among free cells with 0.3 m of clearance (the robot knows none of the way)."""
    cfg = PlannerConfig(clearance_weight=0.0, unknown_weight=0.0, inflation_radius_m=INFLATION_M)
    space = compute_cspace(world.to_occupancy_grid(), cfg)
    rng = np.random.default_rng(seed)
    roomy = np.argwhere(space.clearance_m >= 0.3)
    start = (world.start.x, world.start.y)
    for _ in range(400):
        r, c = roomy[int(rng.integers(0, len(roomy)))]
        x = world.origin_x_m + (c + 0.5) * world.resolution_m
        y = world.origin_y_m + (r + 0.5) * world.resolution_m
        if not 0.5 * span_m[0] <= math.dist(start, (x, y)) <= span_m[1]:
            continue  # (the path is at least the straight line: no search for these)
        try:
            length_m = astar.plan(space, start, (x, y), cfg).length_m
        except astar.PlanningError:
            continue
        if span_m[0] <= length_m <= span_m[1]:
            return Pose2D(x, y, float(rng.uniform(-math.pi, math.pi)))
    raise RuntimeError(f"no goal {span_m} m from the start of {world.name}")


def wedged_floor(
    seed: int, out_dir: Path, *, size_m: float = 20.0, gap_m: float = 0.015
) -> tuple[Path, Pose2D]:
    """A generated floor (`size_m` square) whose start pose is wedged: the robot's edge `gap_m`
    from a wall (within the LIDAR's minimum range: it does not see it), facing it, at the
    place nearest to the floor's start (beyond 1 m) where that holds; and a goal 8–15 m away
    along the true map's shortest path. Returns the world YAML's path and the goal."""
    import yaml
    from scipy import ndimage

    from bot.floors import FloorSpec, generate_floor, write_floor

    path = out_dir / f"wedged-{seed}.yaml"
    floor = generate_floor(FloorSpec(seed=seed, width_m=size_m, height_m=size_m))
    write_floor(floor, path)
    world = load_world(path)
    clear = clearance_map(world)
    rows, cols = np.nonzero(np.abs(clear - (PlantConfig().footprint_radius_m + gap_m)) < 0.013)
    xs = world.origin_x_m + (cols + 0.5) * world.resolution_m
    ys = world.origin_y_m + (rows + 0.5) * world.resolution_m
    d = np.hypot(xs - floor.start_xy_m[0], ys - floor.start_xy_m[1])
    k = int(np.argmin(np.where(d > 1.0, d, np.inf)))
    _, nearest = ndimage.distance_transform_edt(~world.occupied, return_indices=True)
    wall_r, wall_c = nearest[0][rows[k], cols[k]], nearest[1][rows[k], cols[k]]
    theta = math.atan2(wall_r - rows[k], wall_c - cols[k])
    meta = yaml.safe_load(path.read_text())
    meta["start_pose"] = [float(xs[k]), float(ys[k]), theta]
    path.write_text(yaml.safe_dump(meta, sort_keys=False))
    return path, far_goal(load_world(path), seed, (8.0, 15.0))


def floor_runs(
    seeds: list[int],
    *,
    size: str,
    speed: float,
    office: bool,
    out_dir: Path,
    lockstep: bool = False,
) -> list[tuple[str, RunResult, float]]:
    """Goals 25–40 m through unknown space on generated floors (and the office world): each run
    with its oracle time, computed in this run from the true map."""
    from bot.floors import FloorSpec, generate_floor, parse_size, write_floor

    width_m, height_m = parse_size(size)
    worlds: list[tuple[str, int]] = []
    for seed in seeds:
        path = out_dir / f"floor-{seed}.yaml"
        write_floor(generate_floor(FloorSpec(seed=seed, width_m=width_m, height_m=height_m)), path)
        worlds.append((str(path), seed))
    if office:
        worlds.append(("office", 0))
    max_speed = GuidanceConfig().max_speed_m_s
    out = []
    for name, seed in worlds:
        world = load_world(name)
        goal = far_goal(world, seed)
        length_m, oracle_s = oracle(world, goal, max_speed)
        budget_s = max(240.0, 4.0 * oracle_s)
        label = Path(name).stem
        print(
            f"{label}: goal ({goal.x:.2f}, {goal.y:.2f}) from ({world.start.x:.2f}, "
            f"{world.start.y:.2f}), oracle {length_m:.1f} m = {oracle_s:.1f} s",
            flush=True,
        )
        if lockstep:
            r = drive_to_goal_lockstep(name, goal=goal, seed=seed, budget_sim_s=budget_s)
        else:
            r = drive_to_goal(name, goal=goal, speed=speed, seed=seed, budget_sim_s=budget_s)
        print(f"  {r.line()}  [logs {r.logs}]; ratio {r.sim_time_s / oracle_s:.2f}", flush=True)
        out.append((label, r, oracle_s))
    return out


def summarize_floors(runs: list[tuple[str, RunResult, float]]) -> str:
    """Reached count, median and worst ratio to the oracle, collisions."""
    ok = [(r, o) for _, r, o in runs if r.outcome == "reached" and r.error_m <= 0.10]
    ratios = sorted(r.sim_time_s / o for r, o in ok)
    collisions = sum(max(r.collisions, 0) for _, r, _ in runs)
    line = f"reached within 0.10 m: {len(ok)}/{len(runs)}; collisions {collisions}"
    if ratios:
        line += (
            f"; time / oracle median {statistics.median(ratios):.2f} (target <= 2.0), worst "
            f"{ratios[-1]:.2f} (target <= 3) of those reached"
        )
    return line


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--world", default="maze", choices=sorted(GOALS))
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--speed", type=float, default=3.0, help="sim speed-up (2 cores: 2-4)")
    parser.add_argument("--explore", action="store_true", help="also one exploration run")
    parser.add_argument(
        "--floors",
        type=int,
        default=0,
        help="instead: goals 25-40 m away on this many generated floors (seeds from --first-seed)",
    )
    parser.add_argument("--first-seed", type=int, default=100, help="first floor seed")
    parser.add_argument("--size", default="60x60", help="floor size, m (default 60x60)")
    parser.add_argument("--office", action="store_true", help="with --floors: also the office")
    parser.add_argument(
        "--lockstep",
        action="store_true",
        help="with --floors: run in lockstep (server.lockstep: sim and nodes in this process on "
        "sim time; the same figures whatever the load; --speed unused)",
    )
    parser.add_argument(
        "--explore-floor",
        type=int,
        default=None,
        metavar="SEED",
        help="instead: explore the generated floor of this seed (--size) and come home",
    )
    parser.add_argument(
        "--budget-s", type=float, default=3600.0, help="exploration budget, sim s (default 3600)"
    )
    parser.add_argument(
        "--no-carry",
        action="store_true",
        help="guidance stops on a stale SLAM pose (`--carry-max-s 0`: no driving on odometry)",
    )
    parser.add_argument(
        "--ab-corner-cut",
        action="store_true",
        help="maze crossings: each run also without corner rounding (`--corner-cut-m 0`), "
        "alternating, for a baseline measured in the same session",
    )
    parser.add_argument(
        "--no-corner-cut",
        action="store_true",
        help="the planner's paths as planned, corners not rounded (`--corner-cut-m 0`)",
    )
    args = parser.parse_args()
    if args.no_corner_cut:
        NODE_ARGS["planner"] = [*NODE_ARGS["planner"], "--corner-cut-m", "0"]
    if args.no_carry:
        NODE_ARGS["guidance"] = ["--carry-max-s", "0"]
    if args.explore_floor is not None:
        from bot.floors import FloorSpec, generate_floor, parse_size, write_floor

        width_m, height_m = parse_size(args.size)
        floor = generate_floor(
            FloorSpec(seed=args.explore_floor, width_m=width_m, height_m=height_m)
        )
        path = Path(tempfile.mkdtemp(prefix="botlab-floors-")) / f"floor-{args.explore_floor}.yaml"
        write_floor(floor, path)
        print(
            f"floor {args.explore_floor} ({args.size} m): {floor.free_area_m2:.0f} m2 free, "
            f"{floor.rooms} rooms",
            flush=True,
        )
        e = explore(str(path), speed=args.speed, budget_sim_s=args.budget_s)
        print(f"exploration: {e.line()}  [logs {e.logs}]")
        seen_m2 = e.coverage * floor.free_area_m2 if math.isfinite(e.coverage) else math.nan
        print(
            f"{e.sim_time_s:.0f} s sim: {seen_m2:.0f} of {floor.free_area_m2:.0f} m2 seen, "
            f"{seen_m2 / max(e.sim_time_s, 1e-9):.2f} m2/s; driven {e.driven_m:.0f} m"
        )
        return 0 if e.outcome == "completed" and e.coverage >= 0.95 else 1
    if args.floors or args.office:
        seeds = list(range(args.first_seed, args.first_seed + args.floors))
        out_dir = Path(tempfile.mkdtemp(prefix="botlab-floors-"))
        runs = floor_runs(
            seeds,
            size=args.size,
            speed=args.speed,
            office=args.office,
            out_dir=out_dir,
            lockstep=args.lockstep,
        )
        print(summarize_floors(runs))
        return 0 if all(r.outcome == "reached" for _, r, _ in runs) else 1
    max_speed = GuidanceConfig().max_speed_m_s
    world = load_world(args.world)
    length_m, oracle_s = oracle(world, GOALS[args.world], max_speed)
    _, turns_rad = oracle_path(world, GOALS[args.world])
    turn_s = turns_rad / GuidanceConfig().max_angular_speed_rad_s
    print(
        f"oracle with its turns in place at {GuidanceConfig().max_angular_speed_rad_s} rad/s "
        f"({math.degrees(turns_rad):.0f}° in all): {oracle_s + turn_s:.1f} s"
    )
    print(
        f"oracle: {length_m:.2f} m shortest path in the true map at {max_speed} m/s "
        f"= {oracle_s:.1f} s"
    )
    results = []
    baseline: list[RunResult] = []
    for i in range(args.runs):
        r = drive_to_goal(args.world, speed=args.speed, seed=i)
        results.append(r)
        print(f"run {i}: {r.line()}  [logs {r.logs}]", flush=True)
        if args.ab_corner_cut:
            planner = NODE_ARGS["planner"]
            NODE_ARGS["planner"] = [*planner, "--corner-cut-m", "0"]
            try:
                b = drive_to_goal(args.world, speed=args.speed, seed=i)
            finally:
                NODE_ARGS["planner"] = planner
            baseline.append(b)
            print(f"run {i} without corner rounding: {b.line()}  [logs {b.logs}]", flush=True)
    done = [b for b in baseline if b.outcome == "reached"]
    if done:
        med = statistics.median(b.sim_time_s for b in done)
        print(
            f"without corner rounding (same session): median time {med:.1f} s, ratio "
            f"{med / oracle_s:.2f}; reached {len(done)}/{len(baseline)}; collisions "
            f"{sum(max(b.collisions, 0) for b in baseline)}; min clearance "
            f"{min(b.min_clearance_m for b in baseline) * 100:.1f} cm"
        )
    reached = [r for r in results if r.outcome == "reached"]
    if reached:
        med = statistics.median(r.sim_time_s for r in reached)
        print(
            f"median time {med:.1f} s vs oracle {oracle_s:.1f} s: ratio {med / oracle_s:.2f} "
            f"(target ≤ 1.3); {med / (oracle_s + turn_s):.2f} vs the oracle with turns; "
            f"median distance driven {statistics.median(r.driven_m for r in reached):.2f} m "
            f"({statistics.median(r.driven_m for r in reached) / length_m:.2f}× the shortest); "
            f"reached {len(reached)}/{len(results)}; median error "
            f"{statistics.median(r.error_m for r in reached) * 100:.1f} cm; collisions "
            f"{sum(max(r.collisions, 0) for r in results)}; min clearance "
            f"{min(r.min_clearance_m for r in results) * 100:.1f} cm; median replans "
            f"{statistics.median(r.replans for r in results):.0f}"
        )
    else:
        print("no run reached the goal")
    if args.explore:
        e = explore(args.world, speed=args.speed)
        print(f"exploration: {e.line()}  [logs {e.logs}]")
    return 0 if reached else 1


if __name__ == "__main__":
    raise SystemExit(main())
