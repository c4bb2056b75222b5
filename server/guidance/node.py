"""`botlab node guidance`: follow CONTROLLER_PATH with the SLAM pose, publish MBOT_VEL_CMD.

Subscribes CONTROLLER_PATH (path2D_t; empty = stop), SLAM_POSE (pose2D_t), MBOT_ODOMETRY
(pose2D_t, to carry the pose forward between SLAM fixes), LIDAR (lidar_t, for the collision
monitor) and PLANNER_STATUS (a path it announces that does not arrive within a second is asked
for again). Publishes MBOT_VEL_CMD (twist2D_t) at `--rate-hz` while following (and a few zero
twists when it stops, then nothing, so teleop is not overridden), GUIDANCE_STATUS
(guidance_status_t) at `--status-hz`, and PATH_REQUEST (planner_request_t, same goal) when the
tracker wants a replan.

Time: the node runs on the bot's clock (`botlab.clock.BotClock`), not on the wall clock. "Now"
is the newest utime seen on MBOT_ODOMETRY, SLAM_POSE or LIDAR; when no stamp has come for 0.1 s
of wall time, it runs on at wall rate (1×), so a clock that stops (a dead sim or bot) still
makes the pose stale. A bot restart (its clock back at zero) is followed after a few stamps; a
stamp far off the clock (the year 2100) is dropped and counted. The tracker steps every
1/rate_hz of that clock, so under `botlab sim --speed K` the node ticks K× faster in wall time
and the control loop sees the same 20 Hz in sim time, whatever K is; pose staleness is judged
in sim seconds too.

Pose: the last SLAM fix carried forward by odometry. When SLAM falls silent the tracker drives
on that carried pose, slowly, for a bounded time and odometry distance (`carry_max_s`,
`carry_max_m`), then stops and waits. A new fix whose correction moves the robot
(a SLAM loop closure) is passed to the tracker as a pose jump; odometry that jumps (reset, bot
restart) is started afresh (the pose is the SLAM fix alone until the next one).
"""

from __future__ import annotations

import argparse
import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
import numpy.typing as npt

from botlab import codec
from botlab.bus import Bus
from botlab.channels import (
    CONTROLLER_PATH,
    DEFAULT_LCM_URL,
    GUIDANCE_STATUS,
    LIDAR,
    MBOT_ODOMETRY,
    MBOT_VEL_CMD,
    PATH_REQUEST,
    PLANNER_STATUS,
    SLAM_POSE,
)
from botlab.clock import WALL, BotClock, Clock
from botlab.codes import PlanCode
from botlab.messages import GuidanceStatus, Path2D, PlannerRequest, PlannerStatus
from botlab.nodes import add_time_options, node_clock, run_node
from botlab.types import LidarScan, Pose2D, Twist2D
from server.guidance.config import PRESETS, GuidanceConfig
from server.guidance.follow import (
    ACTIVE_MODES,
    GuidanceInputs,
    GuidanceOutput,
    GuidanceState,
    step,
)
from server.guidance.localize import (
    OdometryHistory,
    carry_forward,
    continues,
    correction_change,
    map_from_odom,
)
from server.guidance.monitor import ObstacleMemory, scan_points

log = logging.getLogger(__name__)

STOP_REPEATS = 5
"""Zero twists sent after the tracker stops commanding (in case one is lost)."""
LOST_PATH_S = 1.0
"""A path announced in PLANNER_STATUS but not received within this (bot clock, s) is asked
for again (same goal: the planner replans and publishes it again)."""
LOST_PATH_RETRIES = 3
MAX_DRAIN = 500
"""Most messages handled between two looks at the clock (a backlog of a few seconds)."""
ODOMETRY_MAX_TURN_RAD_S = 20.0
"""Odometry turning faster than this between two poses was reset (so was any moving faster
than ten times the speed limit)."""


def next_slot(last_s: float, period_s: float, now_s: float) -> float:
    """The time slot a periodic action due at `now_s` takes, s: one period after the last
    (so the rate holds when the loop wakes on a coarser grid: a 20 Hz tick on 20 ms sim steps
    would run at 16.7 Hz taking `now_s`), or `now_s` after a stall or before the first (no burst
    to catch up)."""
    slot_s = last_s + period_s
    return slot_s if now_s - slot_s < period_s else now_s


def monitor_reach_m(cfg: GuidanceConfig) -> float:
    """Points farther than this from the robot's centre never cap its speed, m: the stopping
    distance from the speed limit, the blocked distance and the grown footprint, plus 0.2 m."""
    m = cfg.monitor
    v = cfg.max_speed_m_s
    stop_m = v * m.latency_s + v * v / (2.0 * m.decel_m_s2) + m.blocked_distance_m
    return stop_m + m.footprint_radius_m + m.collision_margin_m + 0.2


@dataclass
class NodeCounters:
    """What the node did (for tests and the status message)."""

    ticks: int = 0
    commands: int = 0
    statuses: int = 0
    path_requests: int = 0
    paths: int = 0
    scans: int = 0
    odometry_resets: int = 0
    """Odometry that jumped (reset or restarted) and was started afresh."""
    pose_jumps: int = 0
    """SLAM fixes whose correction moved the pose by the tracker's replan threshold or more."""
    before_clock: int = 0
    """Stamped messages dropped because the node's clock had not started (`--sim-time` before
    the first SIM_CLOCK)."""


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
    time_source: Clock = WALL
    """The clock the node runs on: wall by default, the sim's under `--sim-time`."""
    _lock: threading.Lock = field(default_factory=threading.Lock)
    _slam: Pose2D | None = None
    _correction: Pose2D | None = None
    _odom: OdometryHistory = field(default_factory=OdometryHistory)
    _travel_m: float = 0.0
    """Odometry distance run since the odometry (re)started, m."""
    _travel_at_fix_m: float = 0.0
    """`_travel_m` when the last SLAM fix came."""
    _slam_track: OdometryHistory = field(default_factory=OdometryHistory)
    """Recent SLAM poses: the monitor's frame when odometry is not used."""
    _obstacles: ObstacleMemory = field(default_factory=ObstacleMemory)
    _jump: tuple[float, float] = (0.0, 0.0)
    """The largest pose jump (m, rad) since the last tick."""
    _switches: int = 0
    """Clock switches (restarts, jumps) already acted on."""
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
        if self.cfg.monitor.enabled:
            self.bus.subscribe(LIDAR, codec.SCAN, self.on_scan)

    # --- handlers (called from Bus.handle) ---
    def on_path(self, path: Path2D) -> None:
        for pose in path.poses:
            _check_finite(pose, "CONTROLLER_PATH")
        with self._lock:
            self._new_path = path.poses
            self.counters.paths += 1
            if not path.poses:  # a stop or a cancel: a path announced before it is not wanted
                self._announced, self._path_retries = None, 0
        self.tick(self.time_source.now_s(), force=True)

    def on_planner_status(self, status: PlannerStatus) -> None:
        planned = status.result in (PlanCode.PLANNED, PlanCode.GOAL_ADJUSTED)
        with self._lock:
            now_s = self.clock.now(self.time_source.now_s())
            if planned and status.num_waypoints > 0 and now_s is not None:
                self._announced = (status.goal, now_s)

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
        _check_finite(pose, "SLAM_POSE")
        with self._lock:
            t_s = self._observe(pose.t)
            if t_s is None:
                return
            pose = replace(pose, t=t_s)
            self._slam = pose
            self._travel_at_fix_m = self._travel_m
            self._slam_track = self._slam_track.add(pose)
            odom = self._odom.at(pose.t)
            correction = None if odom is None else map_from_odom(pose, odom)
            odom_now = self._odom.poses[-1] if self._odom.poses else None
            if self._correction is not None and correction is not None and odom_now is not None:
                moved_m, turned_rad = correction_change(self._correction, correction, odom_now)
                self._jump = (max(self._jump[0], moved_m), max(self._jump[1], turned_rad))
            self._correction = correction

    def on_odometry(self, pose: Pose2D) -> None:
        _check_finite(pose, "MBOT_ODOMETRY")
        with self._lock:
            t_s = self._observe(pose.t)
            if t_s is None:
                return
            pose = replace(pose, t=t_s)
            last = self._odom.poses[-1] if self._odom.poses else None
            fast = 10.0 * self.cfg.max_speed_m_s
            if last is not None and not continues(last, pose, fast, ODOMETRY_MAX_TURN_RAD_S):
                log.warning("odometry jumped (reset or restart): starting it afresh")
                self.counters.odometry_resets += 1
                self._forget_motion()
            elif last is not None and pose.t > last.t:
                self._travel_m += math.hypot(pose.x - last.x, pose.y - last.y)
            self._odom = self._odom.add(pose)

    def on_scan(self, scan: LidarScan) -> None:
        with self._lock:
            t_s = self._observe(scan.t)
            if t_s is None:
                return
            frame = self._odom if self.use_odometry else self._slam_track
            times_s = np.where(np.isfinite(scan.times_s), scan.times_s, scan.t) + (t_s - scan.t)
            beam_poses = frame.poses_at(np.clip(times_s, t_s - 1.0, t_s))
            robot = frame.at(t_s) or (frame.poses[-1] if frame.poses else None)
            if beam_poses is None or robot is None:
                return
            m = self.cfg.monitor
            sensor = robot.compose(Pose2D(m.lidar_mount_x_m, m.lidar_mount_y_m, 0.0))
            points = scan_points(scan.ranges_m, scan.thetas_rad, beam_poses, self.cfg.monitor)
            self._obstacles = self._obstacles.add(points, t_s, sensor, self.cfg.monitor)
            self.counters.scans += 1

    def _observe(self, stamp_s: float) -> float | None:
        """A stamp in local time (None: drop the message); a clock switch (bot restart)
        forgets the odometry, whose poses and times started again."""
        if not self.time_source.started:  # a sim clock before its first stamp reads 0: paired
            self.counters.before_clock += 1  # with it, the stamp looks like 1.7e9 s of silence
            return None
        t_s = self.clock.observe(stamp_s, self.time_source.now_s())
        if t_s is None and math.log10(self.clock.dropped).is_integer():  # 1st, 10th, 100th...
            log.warning("dropped a message stamped %.3f s: off the bot's clock", stamp_s)
        switches = self.clock.restarts + self.clock.jumps
        if switches != self._switches:
            self._switches = switches
            log.warning("the bot's clock restarted or jumped: following its new time line")
            self._forget_motion()
        return t_s

    def _forget_motion(self) -> None:
        self._odom = OdometryHistory()
        self._correction = None
        self._obstacles = ObstacleMemory()

    def obstacles(self) -> npt.NDArray[np.float64] | None:
        """The remembered LIDAR points near the robot, in its body frame now (None before any
        scan or without the monitor)."""
        if not self.counters.scans or not self.cfg.monitor.enabled:
            return None
        frame = self._odom if self.use_odometry else self._slam_track
        if not frame.poses:
            return None
        return self._obstacles.in_body(frame.poses[-1], monitor_reach_m(self.cfg))

    # --- the loop ---
    def current_pose(self) -> Pose2D | None:
        """The SLAM pose carried forward by odometry (stamped with the SLAM fix's time)."""
        return self._carried()[0]

    def _carried(self) -> tuple[Pose2D | None, float | None, float]:
        """The carried pose, the time of the odometry it was carried to (None: not carried)
        and the odometry distance since the fix, m."""
        if self._slam is None:
            return None, None, 0.0
        odom_now = self._odom.poses[-1] if self._odom.poses else None
        pose, odometry_s = carry_forward(self._slam, self._correction, odom_now)
        return pose, odometry_s, max(self._travel_m - self._travel_at_fix_m, 0.0)

    def tick(self, wall_s: float, force: bool = False) -> GuidanceOutput | None:
        """Step the tracker if a control period of bot time has passed (or `force`)."""
        with self._lock:
            now_s = self.clock.now(wall_s)
            if now_s is None:  # no stamp seen yet: only a new path (to wait on, or stop) steps
                if not force:
                    return None
                now_s = max(self._last_tick_s, 0.0)
            period_s = 1.0 / self.rate_hz
            due = now_s - self._last_tick_s >= period_s - 1e-6
            if not (force or due):
                return None
            if due:
                self._last_tick_s = next_slot(self._last_tick_s, period_s, now_s)
            # An idle tracker given no path steps without looking at the obstacles.
            tracking = self.state.mode in ACTIVE_MODES or self._new_path is not None
            pose, odometry_s, carried_m = self._carried()
            inputs = GuidanceInputs(
                pose,
                self._new_path,
                obstacles=self.obstacles() if tracking else None,
                pose_jump_m=self._jump[0],
                pose_jump_rad=self._jump[1],
                odometry_s=odometry_s,
                carried_m=carried_m,
            )
            self._new_path, self._jump = None, (0.0, 0.0)
            jumps_before = self.state.pose_jumps
            was_active = self.state.mode in ACTIVE_MODES
            self.state, out = step(self.state, inputs, self.cfg, now_s)
            self.counters.ticks += 1
            self.counters.pose_jumps += self.state.pose_jumps - jumps_before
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
            cmd = out.cmd if active else Twist2D()
            self.bus.send(MBOT_VEL_CMD, codec.TWIST, replace(cmd, t=self.clock.to_bot(now_s)))
            self.counters.commands += 1
            if not active:
                self._stops_left -= 1
        for event in out.events:
            log.info("guidance %s: %s", event.kind, event.reason)
            if event.kind == "replan" and self.state.goal is not None:
                self._request_path(self.state.goal, now_s)
        period_s = 1.0 / self.status_hz
        due = now_s - self._last_status_s >= period_s - 1e-6
        if out.events or due:
            if due:
                self._last_status_s = next_slot(self._last_status_s, period_s, now_s)
            self.bus.send(GUIDANCE_STATUS, codec.GUIDANCE_STATUS, self.status_message(now_s))
            self.counters.statuses += 1

    def _request_path(self, goal: Pose2D, now_s: float) -> None:
        stamp_s = self.clock.to_bot(now_s)
        request = PlannerRequest(replace(goal, t=stamp_s), require_plan=True, t=stamp_s)
        self.bus.send(PATH_REQUEST, codec.PLANNER_REQUEST, request)
        self.counters.path_requests += 1

    def status_message(self, now_s: float) -> GuidanceStatus:
        """The GUIDANCE_STATUS of the tracker's state, stamped `now_s` (bot clock, s)."""
        st = self.state
        stamp_s = self.clock.to_bot(now_s)
        goal = st.goal if st.goal is not None else Pose2D(math.nan, math.nan, math.nan)
        return GuidanceStatus(
            state=st.mode.wire_state,
            goal=replace(goal, t=stamp_s),
            distance_to_goal_m=st.distance_to_goal_m if st.goal is not None else math.nan,
            cross_track_m=st.cross_track_m,
            replan_requests=st.replan_requests,
            recoveries=st.recoveries,
            message=st.message,
            t=stamp_s,
        )

    def spin_once(self) -> bool:
        """Handle every waiting message (up to `MAX_DRAIN`), then tick.

        After the process was held up (a busy machine), the command is the one for the newest
        pose and scan, not one of a string computed for the backlog while the robot drives on.
        """
        handled = 0
        wait_s = self.wait_s(self.time_source.now_s())
        while handled < MAX_DRAIN and self.bus.handle(wait_s if not handled else 0.0):
            handled += 1
        self.tick(self.time_source.now_s())
        return True

    def wait_s(self, wall_s: float) -> float:
        """How long to wait at `wall_s` for a message before the next tick, s: until the bot
        clock could make a tick due without a new stamp (it stands still for `hold_s` after
        each), at most a control period; a quarter period before the first stamp. Waking sooner
        would find nothing to do: the clock only moves with stamps, which come with messages."""
        period_s = 1.0 / self.rate_hz
        with self._lock:
            due_wall_s = self.clock.wall_when(self._last_tick_s + period_s - 1e-6, wall_s)
        if due_wall_s is None:
            return period_s / 4.0
        # whole milliseconds, rounded up: LCM waits in those, and a wait cut short would spin
        return min(math.ceil(max(due_wall_s - wall_s, 0.0) * 1000.0) / 1000.0, period_s)

    def report(self) -> str:
        c = self.counters
        return (
            f"guidance {self.state.mode.name}: {c.ticks} ticks, {c.commands} commands, "
            f"{c.statuses} statuses, {c.paths} paths, {c.path_requests} path requests"
        )

    def close(self) -> None:
        """A last zero twist, so the robot does not drive on the previous command."""
        self.bus.send(MBOT_VEL_CMD, codec.TWIST, Twist2D())


MAX_COORD_M = 1e6
"""No pose or path point of a ground robot is a thousand kilometres out: beyond it a message is
refused (its distances would not fit the float32 fields of GUIDANCE_STATUS)."""


def _check_finite(pose: Pose2D, channel: str) -> None:
    """ValueError (the bus counts the message as dropped) for a pose that is not finite or
    lies beyond ±MAX_COORD_M."""
    if not all(math.isfinite(v) for v in (pose.x, pose.y, pose.theta)):
        raise ValueError(f"{channel} with a non-finite value")
    if abs(pose.x) > MAX_COORD_M or abs(pose.y) > MAX_COORD_M:
        raise ValueError(f"{channel} beyond ±{MAX_COORD_M:g} m")


def configure(parser: argparse.ArgumentParser) -> None:
    """Options of `botlab node guidance` (tracker settings not given come from the preset)."""
    parser.add_argument("--lcm-url", default=DEFAULT_LCM_URL, help="LCM URL (default %(default)s)")
    parser.add_argument("--rate-hz", type=float, default=20.0, help="control rate, bot-clock Hz")
    parser.add_argument("--status-hz", type=float, default=10.0, help="GUIDANCE_STATUS rate, Hz")
    add_time_options(parser)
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
        "--carry-max-s",
        type=float,
        help="drive on odometry alone (slowly) until the SLAM fix is this old, bot-clock s",
    )
    parser.add_argument(
        "--carry-max-m", type=float, help="... or the odometry has run this far since it, m"
    )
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
    parser.add_argument(
        "--no-collision-monitor",
        action="store_true",
        help="do not check commands against the LIDAR (do not subscribe LIDAR)",
    )
    parser.add_argument(
        "--collision-margin",
        type=float,
        help="the monitor's footprint is the robot's disc grown by this, m (default: the preset's)",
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
        "carry_max_s": args.carry_max_s,
        "carry_max_m": args.carry_max_m,
        "turn_in_place_angle_rad": rad(args.turn_in_place_deg),
        "bend_angle_rad": rad(args.bend_deg),
    }
    changes = {k: v for k, v in given.items() if v is not None}
    preset = PRESETS[args.preset]
    monitor = replace(preset.monitor, enabled=not args.no_collision_monitor)
    if args.collision_margin is not None:
        monitor = replace(monitor, collision_margin_m=args.collision_margin)
    return replace(preset, **changes, monitor=monitor)  # type: ignore[arg-type]


def build_node(args: argparse.Namespace) -> Callable[[Bus], GuidanceNode]:
    """What builds this node on a bus from its command line (for `run` and node groups)."""

    def build(bus: Bus) -> GuidanceNode:
        return GuidanceNode(
            bus,
            config_from_args(args),
            rate_hz=args.rate_hz,
            status_hz=args.status_hz,
            use_odometry=not args.no_odometry,
            time_source=node_clock(args, bus),
        )

    return build


def run(args: argparse.Namespace) -> int:
    return run_node("guidance", args.lcm_url, build_node(args))
