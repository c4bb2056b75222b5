"""`botlab node guidance`: follow CONTROLLER_PATH with the SLAM pose, publish MBOT_VEL_CMD.

Subscribes CONTROLLER_PATH (path2D_t; empty = stop), SLAM_POSE (pose2D_t), MBOT_ODOMETRY
(pose2D_t, to carry the pose forward between SLAM fixes) and PLANNER_STATUS (a path it
announces that does not arrive within a second is asked for again). Publishes MBOT_VEL_CMD
(twist2D_t) at `--rate-hz` while following (and a few zero twists when it stops, then nothing,
so teleop is not overridden), GUIDANCE_STATUS (guidance_status_t) at `--status-hz`, and
PATH_REQUEST (planner_request_t, same goal) when the tracker wants a replan.

Time: the node runs on the bot's clock, not on the wall clock. "Now" is the newest utime seen
on MBOT_ODOMETRY or SLAM_POSE; when no stamp has come for 0.1 s of wall time, it runs on at
wall rate (1×), so a clock that stops (a dead sim or bot) still makes the pose stale. The
tracker steps every 1/rate_hz of that clock, so under `botlab sim --speed K` the node ticks
K× faster in wall time and the control loop sees the same 20 Hz in sim time, whatever K is;
pose staleness is judged in sim seconds too.
"""

from __future__ import annotations

import argparse
import logging
import math
import threading
import time
from dataclasses import dataclass, field, replace

from botlab import codec
from botlab.bus import Bus
from botlab.channels import (
    CONTROLLER_PATH,
    DEFAULT_LCM_URL,
    GUIDANCE_STATUS,
    MBOT_ODOMETRY,
    MBOT_VEL_CMD,
    PATH_REQUEST,
    PLANNER_STATUS,
    SLAM_POSE,
)
from botlab.codes import PlanCode
from botlab.messages import GuidanceStatus, Path2D, PlannerRequest, PlannerStatus
from botlab.nodes import run_node
from botlab.types import Pose2D, Twist2D
from server.guidance.config import PRESETS, GuidanceConfig
from server.guidance.follow import (
    ACTIVE_MODES,
    GuidanceInputs,
    GuidanceOutput,
    GuidanceState,
    step,
)
from server.guidance.localize import OdometryHistory, fused_pose, map_from_odom

log = logging.getLogger(__name__)

STOP_REPEATS = 5
"""Zero twists sent after the tracker stops commanding (in case one is lost)."""
LOST_PATH_S = 1.0
"""A path announced in PLANNER_STATUS but not received within this (bot clock, s) is asked
for again (same goal: the planner replans and publishes it again)."""
LOST_PATH_RETRIES = 3


@dataclass
class BotClock:
    """The bot's clock as seen through message stamps.

    It reads the newest stamp while stamps keep coming; when none has arrived for `hold_s` of
    wall time (a dead bot or sim), it runs on at wall rate from there, so poses go stale.
    """

    last_s: float | None = None
    wall_at_last_s: float = 0.0
    hold_s: float = 0.1

    def observe(self, t_s: float, wall_s: float) -> None:
        # Snap to the newest stamp even if the extrapolation ran ahead (a sim slower than real
        # time), so poses do not look stale just because the machine is busy.
        if self.last_s is None or t_s >= self.last_s:
            self.last_s, self.wall_at_last_s = t_s, wall_s

    def now(self, wall_s: float) -> float | None:
        if self.last_s is None:
            return None
        return self.last_s + max(wall_s - self.wall_at_last_s - self.hold_s, 0.0)


@dataclass
class NodeCounters:
    """What the node did (for tests and the status message)."""

    ticks: int = 0
    commands: int = 0
    statuses: int = 0
    path_requests: int = 0
    paths: int = 0


@dataclass
class GuidanceNode:
    """The adapter: decode, step the pure tracker, encode, publish."""

    bus: Bus
    cfg: GuidanceConfig = field(default_factory=GuidanceConfig)
    rate_hz: float = 20.0
    status_hz: float = 10.0
    use_odometry: bool = True
    state: GuidanceState = field(default_factory=GuidanceState)
    counters: NodeCounters = field(default_factory=NodeCounters)
    clock: BotClock = field(default_factory=BotClock)
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _slam: Pose2D | None = None
    _correction: Pose2D | None = None
    _odom: OdometryHistory = field(default_factory=OdometryHistory)
    _new_path: tuple[Pose2D, ...] | None = None
    _last_tick_s: float = -math.inf
    _last_status_s: float = -math.inf
    _stops_left: int = 0
    _announced: tuple[Pose2D, float] | None = None
    """A goal the planner said it published a path to, and when (bot clock, s)."""
    _path_retries: int = 0

    def __post_init__(self) -> None:
        self.bus.subscribe(CONTROLLER_PATH, codec.PATH, self.on_path)
        self.bus.subscribe(PLANNER_STATUS, codec.PLANNER_STATUS, self.on_planner_status)
        self.bus.subscribe(SLAM_POSE, codec.POSE, self.on_slam_pose)
        if self.use_odometry:
            self.bus.subscribe(MBOT_ODOMETRY, codec.POSE, self.on_odometry)

    # --- handlers (called from Bus.handle) ---
    def on_path(self, path: Path2D) -> None:
        with self._lock:
            self._new_path = path.poses
            self.counters.paths += 1
        self.tick(time.monotonic(), force=True)

    def on_planner_status(self, status: PlannerStatus) -> None:
        planned = status.result in (PlanCode.PLANNED, PlanCode.GOAL_ADJUSTED)
        with self._lock:
            if planned and status.num_waypoints > 0:
                self._announced = (status.goal, status.t)

    def _check_lost_path(self, now_s: float) -> None:
        """A path the planner announced but that never arrived (a lost packet): ask again."""
        if self._announced is None:
            return
        goal, t_s = self._announced
        current = self.state.goal
        if current is not None and math.hypot(current.x - goal.x, current.y - goal.y) < 0.02:
            self._announced, self._path_retries = None, 0
            return
        if now_s - t_s < LOST_PATH_S:
            return
        if self._path_retries >= LOST_PATH_RETRIES:
            self._announced, self._path_retries = None, 0
            return
        log.warning(
            "planner announced a path to (%.2f, %.2f) that never came: asking again", goal.x, goal.y
        )
        self._path_retries += 1
        self._announced = (goal, now_s)
        self._request_path(goal, now_s)

    def on_slam_pose(self, pose: Pose2D) -> None:
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)):
            raise ValueError("SLAM_POSE with a non-finite value")
        with self._lock:
            self._slam = pose
            odom = self._odom.at(pose.t)
            self._correction = None if odom is None else map_from_odom(pose, odom)
            self.clock.observe(pose.t, time.monotonic())

    def on_odometry(self, pose: Pose2D) -> None:
        if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)):
            raise ValueError("MBOT_ODOMETRY with a non-finite value")
        with self._lock:
            self._odom = self._odom.add(pose)
            self.clock.observe(pose.t, time.monotonic())

    # --- the loop ---
    def current_pose(self) -> Pose2D | None:
        """The SLAM pose carried forward by odometry (stamped with the SLAM fix's time)."""
        if self._slam is None:
            return None
        odom_now = self._odom.poses[-1] if self._odom.poses else None
        return fused_pose(self._slam, self._correction, odom_now)

    def tick(self, wall_s: float, force: bool = False) -> GuidanceOutput | None:
        """Step the tracker if a control period of bot time has passed (or `force`)."""
        with self._lock:
            now_s = self.clock.now(wall_s)
            if now_s is None:  # no stamp seen yet: only a new path (to wait on, or stop) steps
                if not force:
                    return None
                now_s = max(self._last_tick_s, 0.0)
            if not force and now_s - self._last_tick_s < 1.0 / self.rate_hz - 1e-6:
                return None
            self._last_tick_s = now_s
            inputs = GuidanceInputs(self.current_pose(), self._new_path)
            self._new_path = None
            was_active = self.state.mode in ACTIVE_MODES
            self.state, out = step(self.state, inputs, self.cfg, now_s)
            self.counters.ticks += 1
            if self.state.mode in ACTIVE_MODES:
                self._stops_left = STOP_REPEATS
            elif was_active or force:
                self._stops_left = max(self._stops_left, STOP_REPEATS)
            self._publish(out, now_s)
            self._check_lost_path(now_s)
            return out

    def _publish(self, out: GuidanceOutput, now_s: float) -> None:
        active = self.state.mode in ACTIVE_MODES
        if active or self._stops_left > 0:
            cmd = out.cmd if active else Twist2D(t=now_s)
            self.bus.send(MBOT_VEL_CMD, codec.TWIST, replace(cmd, t=now_s))
            self.counters.commands += 1
            if not active:
                self._stops_left -= 1
        for event in out.events:
            log.info("guidance %s: %s", event.kind, event.reason)
            if event.kind == "replan" and self.state.goal is not None:
                self._request_path(self.state.goal, now_s)
        if out.events or now_s - self._last_status_s >= 1.0 / self.status_hz:
            self._last_status_s = now_s
            self.bus.send(GUIDANCE_STATUS, codec.GUIDANCE_STATUS, self.status_message(now_s))
            self.counters.statuses += 1

    def _request_path(self, goal: Pose2D, now_s: float) -> None:
        request = PlannerRequest(replace(goal, t=now_s), require_plan=True, t=now_s)
        self.bus.send(PATH_REQUEST, codec.PLANNER_REQUEST, request)
        self.counters.path_requests += 1

    def status_message(self, now_s: float) -> GuidanceStatus:
        """The GUIDANCE_STATUS of the tracker's state, stamped `now_s` (bot clock, s)."""
        st = self.state
        goal = st.goal if st.goal is not None else Pose2D(math.nan, math.nan, math.nan)
        return GuidanceStatus(
            state=st.mode.wire_state,
            goal=replace(goal, t=now_s),
            distance_to_goal_m=st.distance_to_goal_m if st.goal is not None else math.nan,
            cross_track_m=st.cross_track_m,
            replan_requests=st.replan_requests,
            recoveries=st.recoveries,
            message=st.message,
            t=now_s,
        )

    def spin_once(self) -> bool:
        """Handle what arrives within a quarter of a control period, then tick."""
        self.bus.handle(1.0 / (4.0 * self.rate_hz))
        self.tick(time.monotonic())
        return True

    def report(self) -> str:
        c = self.counters
        return (
            f"guidance {self.state.mode.name}: {c.ticks} ticks, {c.commands} commands, "
            f"{c.statuses} statuses, {c.paths} paths, {c.path_requests} path requests"
        )

    def close(self) -> None:
        """A last zero twist, so the robot does not drive on the previous command."""
        self.bus.send(MBOT_VEL_CMD, codec.TWIST, Twist2D())


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of `botlab node guidance` (tracker settings not given come from the preset)."""
    parser.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help="LCM URL (default %(default)s)")
    parser.add_argument("--rate-hz", type=float, default=20.0, help="control rate, bot-clock Hz")
    parser.add_argument("--status-hz", type=float, default=10.0, help="GUIDANCE_STATUS rate, Hz")
    parser.add_argument(
        "--preset",
        choices=sorted(PRESETS),
        default="default",
        help="named settings: default, or seed (turn to 1°, 5 cm steps)",
    )
    parser.add_argument("--max-speed", type=float, help="m/s")
    parser.add_argument("--max-angular-speed", type=float, help="rad/s")
    parser.add_argument("--max-accel", type=float, help="m/s²")
    parser.add_argument("--goal-tolerance", type=float, help="m")
    parser.add_argument("--goal-heading-tolerance-deg", type=float, help="degrees")
    parser.add_argument("--stale-pose-timeout", type=float, help="bot-clock s")
    parser.add_argument(
        "--turn-in-place-deg",
        type=float,
        help="path corners sharper than this are taken by stopping and turning in place, degrees",
    )
    parser.add_argument(
        "--bend-deg",
        type=float,
        help="the lookahead stops at (and the robot slows for) bends sharper than this, degrees",
    )
    parser.add_argument(
        "--no-odometry",
        action="store_true",
        help="steer on SLAM_POSE alone (do not carry it forward with MBOT_ODOMETRY)",
    )


def config_from_args(args: argparse.Namespace) -> GuidanceConfig:
    """The preset's tracker settings with those the command line gives."""

    def rad(deg: float | None) -> float | None:
        return None if deg is None else math.radians(deg)

    given: dict[str, float | None] = {
        "max_speed_m_s": args.max_speed,
        "max_angular_speed_rad_s": args.max_angular_speed,
        "max_accel_m_s2": args.max_accel,
        "goal_tolerance_m": args.goal_tolerance,
        "goal_heading_tolerance_rad": rad(args.goal_heading_tolerance_deg),
        "stale_pose_timeout_s": args.stale_pose_timeout,
        "turn_in_place_angle_rad": rad(args.turn_in_place_deg),
        "bend_angle_rad": rad(args.bend_deg),
    }
    changes = {k: v for k, v in given.items() if v is not None}
    return replace(PRESETS[args.preset], **changes)  # type: ignore[arg-type]


def run(args: argparse.Namespace) -> int:
    def build(bus: Bus) -> GuidanceNode:
        return GuidanceNode(
            bus,
            config_from_args(args),
            rate_hz=args.rate_hz,
            status_hz=args.status_hz,
            use_odometry=not args.no_odometry,
        )

    return run_node("guidance", args.lcm_url, build)
