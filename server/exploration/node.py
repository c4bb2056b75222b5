"""`botlab node explorer`: frontier exploration over LCM.

Idle until an EXPLORATION_CMD (exploration_cmd_t) START. Then it watches SLAM_MAP, SLAM_POSE,
PLANNER_STATUS and GUIDANCE_STATUS, sends PATH_REQUESTs (planner_request_t) for frontier goals
until no reachable frontier is left, then one for the start pose (if `return_home`), and
publishes EXPLORATION_STATUS (exploration_status_t, the MBot's states) and EXPLORATION_PROGRESS
(exploration_progress_t: known area, frontiers left, distance to the goal) at `--status-hz` from
the first command on. STOP (or a failure) publishes an empty CONTROLLER_PATH, which stops the
tracker.

Time is the bot's clock (SLAM_POSE / MBOT_ODOMETRY stamps), as in the guidance node.
"""

from __future__ import annotations

import argparse
import logging
import threading
import time
from dataclasses import dataclass, field, replace

from botlab import codec
from botlab.bus import Bus
from botlab.channels import (
    CONTROLLER_PATH,
    DEFAULT_LCM_URL,
    EXPLORATION_CMD,
    EXPLORATION_PROGRESS,
    EXPLORATION_STATUS,
    GUIDANCE_STATUS,
    MBOT_ODOMETRY,
    PATH_REQUEST,
    PLANNER_STATUS,
    SLAM_MAP,
    SLAM_POSE,
)
from botlab.codec import grid_from_lcm, pose_from_lcm, pose_to_lcm, s_to_us
from botlab.messages import Path2D
from botlab.nodes import stop_on_signals
from botlab.types import OccupancyGrid, Pose2D
from lcmtypes import (
    exploration_cmd_t,
    exploration_status_t,
    guidance_status_t,
    occupancy_grid_t,
    planner_request_t,
    planner_status_t,
    pose2D_t,
)
from server.exploration.explore import (
    ExplorerCommand,
    ExplorerConfig,
    ExplorerInputs,
    ExplorerOutput,
    ExplorerState,
    GuidanceFeedback,
    Phase,
    PlannerFeedback,
    step,
)
from server.exploration.progress import exploration_progress
from server.guidance.node import BotClock
from server.planning.config import PlannerConfig

log = logging.getLogger(__name__)


@dataclass
class ExplorerNode:
    """The adapter: collect inputs, step the pure mission, publish requests and status."""

    bus: Bus
    cfg: ExplorerConfig = field(default_factory=ExplorerConfig)
    step_interval_s: float = 0.5
    status_hz: float = 1.0
    state: ExplorerState = field(default_factory=ExplorerState)
    clock: BotClock = field(default_factory=BotClock)
    requests: int = 0
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _pose: Pose2D | None = None
    _grid: OccupancyGrid | None = None
    _grid_is_new: bool = False
    _command: ExplorerCommand | None = None
    _planner: list[PlannerFeedback] = field(default_factory=list)
    _guidance: GuidanceFeedback | None = None
    _last_step_s: float = float("-inf")
    _last_status_s: float = float("-inf")
    _commanded: bool = False

    def __post_init__(self) -> None:
        self.bus.subscribe(EXPLORATION_CMD, exploration_cmd_t, self.on_command)
        self.bus.subscribe(SLAM_POSE, pose2D_t, self.on_pose)
        self.bus.subscribe(MBOT_ODOMETRY, pose2D_t, self.on_odometry)
        self.bus.subscribe(SLAM_MAP, occupancy_grid_t, self.on_map)
        self.bus.subscribe(PLANNER_STATUS, planner_status_t, self.on_planner)
        self.bus.subscribe(GUIDANCE_STATUS, guidance_status_t, self.on_guidance)

    def on_command(self, msg: exploration_cmd_t) -> None:
        if msg.command not in (exploration_cmd_t.START, exploration_cmd_t.STOP):
            raise ValueError(f"unknown exploration command {msg.command}")
        with self._lock:
            start = msg.command == exploration_cmd_t.START
            self._command = ExplorerCommand(start, bool(msg.return_home))
            self._commanded = True
        self.tick(time.monotonic(), force=True)

    def on_pose(self, msg: pose2D_t) -> None:
        pose = pose_from_lcm(msg)
        with self._lock:
            self._pose = pose
            self.clock.observe(pose.t, time.monotonic())

    def on_odometry(self, msg: pose2D_t) -> None:
        with self._lock:
            self.clock.observe(pose_from_lcm(msg).t, time.monotonic())

    def on_map(self, msg: occupancy_grid_t) -> None:
        grid = grid_from_lcm(msg)
        if grid.cell_size_m <= 0 or grid.width == 0 or grid.height == 0:
            raise ValueError("SLAM_MAP with no cells or a bad cell size")
        with self._lock:
            self._grid, self._grid_is_new = grid, True

    def on_planner(self, msg: planner_status_t) -> None:
        with self._lock:
            self._planner.append(PlannerFeedback(int(msg.result), (msg.goal.x, msg.goal.y)))

    def on_guidance(self, msg: guidance_status_t) -> None:
        with self._lock:
            self._guidance = GuidanceFeedback(int(msg.state), (msg.goal.x, msg.goal.y))

    def tick(self, wall_s: float, force: bool = False) -> ExplorerOutput | None:
        """Step the mission when something arrived or `step_interval_s` of bot time passed."""
        with self._lock:
            now_s = self.clock.now(wall_s)
            if now_s is None:
                now_s = 0.0
            fresh = self._command is not None or self._planner or self._grid_is_new
            if not (force or fresh) and now_s - self._last_step_s < self.step_interval_s:
                return None
            inputs = ExplorerInputs(
                pose=self._pose,
                grid=self._grid,
                grid_is_new=self._grid_is_new,
                command=self._command,
                planner=tuple(self._planner),
                guidance=self._guidance,
            )
            self._command, self._grid_is_new, self._guidance = None, False, None
            self._planner.clear()
            self._last_step_s = now_s
            before = self.state.phase
            self.state, out = step(self.state, inputs, self.cfg, now_s)
            self._publish(out, now_s, before)
            return out

    def _publish(self, out: ExplorerOutput, now_s: float, before: Phase) -> None:
        if out.note:
            log.info("explorer: %s", out.note)
        if out.stop:
            self.bus.publish(CONTROLLER_PATH, codec.PATH.to_lcm(Path2D((), now_s)))
        if out.request is not None:
            msg = planner_request_t()
            msg.utime = s_to_us(now_s)
            msg.goal = pose_to_lcm(replace(out.request, t=now_s))
            msg.require_plan = True
            self.bus.publish(PATH_REQUEST, msg)
            self.requests += 1
        changed = self.state.phase is not before
        if self._commanded and (changed or now_s - self._last_status_s >= 1.0 / self.status_hz):
            self.publish_status(now_s)

    def publish_status(self, now_s: float) -> None:
        self._last_status_s = now_s
        msg = exploration_status_t()
        msg.utime = s_to_us(now_s)
        phase = self.state.phase
        if phase is Phase.IDLE:  # stopped by request: not an MBot state; it did not complete
            msg.state = int(Phase.FAILED_EXPLORATION)
            msg.status = exploration_status_t.STATUS_FAILED
        else:
            msg.state, msg.status = int(phase), int(self.state.status)
        self.bus.publish(EXPLORATION_STATUS, msg)
        progress = exploration_progress(self.state, self._grid, self._pose, self.cfg.planner, now_s)
        self.bus.send(EXPLORATION_PROGRESS, codec.EXPLORATION_PROGRESS, progress)

    def spin(self, stop: threading.Event) -> None:
        while not stop.is_set():
            try:
                self.bus.handle(0.05)
            except OSError:  # the wait was interrupted (a signal); the loop checks `stop`
                continue
            self.tick(time.monotonic())


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help="LCM URL (default %(default)s)")
    parser.add_argument(
        "--status-hz", type=float, default=1.0, help="EXPLORATION_STATUS rate, bot-clock Hz"
    )
    d = PlannerConfig()
    parser.add_argument(
        "--inflation-radius-m",
        type=float,
        default=d.inflation_radius_m,
        help="wall growth, m (use the planner node's value)",
    )
    parser.add_argument(
        "--occupied-threshold",
        type=int,
        default=d.occupied_threshold,
        help="log-odds > this is a wall (use the planner node's value)",
    )


def run(args: argparse.Namespace) -> int:
    try:
        planner = PlannerConfig(
            inflation_radius_m=args.inflation_radius_m,
            occupied_threshold=args.occupied_threshold,
        )
    except ValueError as exc:
        log.error("bad explorer settings: %s", exc)
        return 2
    cfg = ExplorerConfig(planner=planner)
    node = ExplorerNode(Bus(args.lcm_url), cfg, status_hz=args.status_hz)
    log.info("explorer node on %s", args.lcm_url)
    with stop_on_signals() as stop:
        node.spin(stop)
    return 0


def main() -> int:
    """`python -m` entry (the same as `botlab node ...`)."""
    parser = argparse.ArgumentParser(description=__doc__)
    configure(parser)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    return run(parser.parse_args())


if __name__ == "__main__":
    raise SystemExit(main())
