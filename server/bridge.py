"""LCM → state → websocket fan-out. Each message is decoded once (by `Bus`), stored, broadcast.

Immediate frames (scan, map, path, goal, pid, motion) go out from the LCM thread as they arrive.
Throttled ones go out from `run_ticker` on the event loop: `pose` per source at most
`ws_pose_rate_hz`, `wheels` batches at `ws_wheels_rate_hz`, `status` at most
`ws_status_rate_hz` and only on change, `rates` every `ws_rates_period_s`.
Malformed LCM bytes and failing handlers are dropped and counted by `Bus` (`bus.stats`).
"""

from __future__ import annotations

import asyncio
import logging
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from botlab import channels as ch
from botlab import codec
from botlab.bus import RATE_WINDOW_S, Bus
from botlab.codec import pose_from_lcm, scan_from_lcm, twist_from_lcm, us_to_s
from botlab.messages import PidGains, WheelGains
from botlab.types import OccupancyGrid, Pose2D
from lcmtypes import (
    exploration_status_t,
    guidance_status_t,
    lidar_t,
    mbot_encoders_t,
    mbot_imu_t,
    mbot_motor_pwm_t,
    mbot_motor_vel_t,
    motion_status_t,
    odometry_status_t,
    path2D_t,
    pid_gains_t,
    planner_request_t,
    planner_status_t,
    pose2D_t,
    sim_status_t,
    slam_status_t,
    timestamp_t,
    twist2D_t,
    wheel_telemetry_t,
)
from server.alignment import TruthAlignment
from server.config import Settings
from server.frames import (
    POSE_SOURCES,
    PoseSource,
    finite,
    goal_frame,
    json_frame,
    path_frame,
    pose_dict,
    pose_frame,
    scan_frame,
    trajectory_frame,
    wheels_frame,
)
from server.hub import Hub
from server.missions import ExplorationEvent, GuidanceEvent, MissionRunner, PlannerEvent
from server.outbox import Outbox
from server.overlay import CSpaceOverlay, CSpaceParams
from server.state import GroundState

log = logging.getLogger(__name__)

POSE_CHANNELS: dict[str, PoseSource] = {
    ch.MBOT_ODOMETRY: "odometry",
    ch.SLAM_POSE: "slam",
    ch.TRUE_POSE: "truth",
}
GUIDANCE_STATES: tuple[str, ...] = (
    "idle",
    "following",
    "turning",
    "reached",
    "waiting_pose",
    "recovering",
    "failed",
)
PLANNER_RESULTS = ("idle", "planned", "no_path", "goal_outside_map", "goal_adjusted", "no_map")
MOTION_KINDS = ("stop", "forward", "turn")
MOTION_STATES = ("idle", "active", "done", "aborted")
EXPLORE_STATES = ("initializing", "exploring_map", "returning_home", "completed", "failed")
EXPLORE_STATUS = ("in_progress", "complete", "failed")
SLAM_MODES = ("mapping_only", "action_only", "localization_only", "full_slam")


def _f32(value: float) -> float:
    """A float32 from LCM, rounded to the digits it really has."""
    return float(f"{float(value):.7g}")


def _rate_hz(arrivals: tuple[float, ...], now: float) -> float:
    """Messages per second over the last RATE_WINDOW_S (as `ChannelStats.rate_hz`).

    Takes a snapshot of the arrival times: `tuple(deque)` copies atomically under the GIL,
    whereas iterating the live deque while the LCM thread appends to it can raise.
    """
    recent = [t for t in arrivals if now - t <= RATE_WINDOW_S]
    if len(recent) < 2:
        return 0.0
    return (len(recent) - 1) / max(now - recent[0], 1e-6)


def _ignore(_msg: Any) -> None:
    """A handler for channels that are only counted."""


def _name(names: tuple[str, ...], value: int) -> str:
    return names[value] if 0 <= value < len(names) else f"unknown({value})"


class CSpaceWorker:
    """Computes the C-space overlay off the LCM thread; only the newest map waits its turn."""

    def __init__(self, compute: Callable[[OccupancyGrid], None]) -> None:
        self._compute = compute
        self._pending: OccupancyGrid | None = None
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def submit(self, grid: OccupancyGrid) -> None:
        with self._lock:
            self._pending = grid
        self._wake.set()

    def start(self) -> None:
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="cspace", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait()
            self._wake.clear()
            with self._lock:
                grid, self._pending = self._pending, None
            if grid is not None and not self._stop.is_set():
                try:
                    self._compute(grid)
                except Exception:
                    log.exception("C-space overlay failed")


class Bridge:
    """Subscribes the bus, keeps `state`, feeds `hub` and the mission runner.

    Args:
        bus: The server's LCM bus (started and stopped by the app).
        state: Where the current picture is kept.
        hub: The websocket fan-out.
        missions: Fed with planner / guidance / exploration status and odometry.
        settings: Rates and C-space parameters.
        on_mission_commands: Called with the commands a mission event produced.
    """

    def __init__(
        self,
        bus: Bus,
        state: GroundState,
        hub: Hub,
        missions: MissionRunner,
        settings: Settings,
        on_mission_commands: Callable[[list[Any]], None] | None = None,
    ) -> None:
        self.bus, self.state, self.hub, self.missions = bus, state, hub, missions
        self.settings = settings
        self.on_mission_commands = on_mission_commands
        self.on_planner_answer: Callable[[int, Pose2D], None] | None = None
        self._pose_dirty: set[PoseSource] = set()
        self._wheels_pending: list[tuple[float, ...]] = []
        self._status_dirty = True
        self._last_status = ""
        self.cspace_params = CSpaceParams.from_settings(settings)
        self.cspace_overlay = CSpaceOverlay(self.cspace_params)
        self.cspace_worker = CSpaceWorker(self._update_cspace)
        self.truth_alignment = TruthAlignment()

    def start(self) -> None:
        """Start the C-space worker (the bus thread is the app's)."""
        self.cspace_worker.start()

    def stop(self) -> None:
        self.cspace_worker.stop()

    def subscribe(self) -> None:
        """Subscribe every channel the ground station shows."""
        sub = self.bus.subscribe
        for channel in POSE_CHANNELS:
            sub(channel, pose2D_t, self._pose_handler(channel))
        sub(ch.LIDAR, lidar_t, self._on_lidar)
        sub(ch.SLAM_MAP, codec.GRID, self._on_map)
        sub(ch.CONTROLLER_PATH, path2D_t, self._on_path)
        sub(ch.MBOT_VEL, twist2D_t, self._on_velocity)
        sub(ch.WHEEL_TELEMETRY, wheel_telemetry_t, self._on_wheels)
        sub(ch.PID_GAINS, pid_gains_t, self._on_pid)
        sub(ch.MOTION_STATUS, motion_status_t, self._on_motion)
        sub(ch.ODOMETRY_STATUS, odometry_status_t, self._on_odometry_status)
        sub(ch.SLAM_STATUS, slam_status_t, self._on_slam_status)
        sub(ch.PLANNER_STATUS, planner_status_t, self._on_planner_status)
        sub(ch.GUIDANCE_STATUS, guidance_status_t, self._on_guidance_status)
        sub(ch.EXPLORATION_STATUS, exploration_status_t, self._on_exploration_status)
        sub(ch.PATH_REQUEST, planner_request_t, self._on_path_request)
        sub(ch.SIM_STATUS, sim_status_t, self._on_sim_status)
        # Counted for the rates display only; raw encoder ticks are never interpreted, and
        # MBOT_TIMESYNC is only listened to (publishing it would reset the bot's clock).
        for channel, msg_type in (
            (ch.MBOT_ENCODERS, mbot_encoders_t),
            (ch.MBOT_IMU, mbot_imu_t),
            (ch.MBOT_MOTOR_VEL, mbot_motor_vel_t),
            (ch.MBOT_MOTOR_PWM, mbot_motor_pwm_t),
            (ch.MBOT_TIMESYNC, timestamp_t),
        ):
            sub(channel, msg_type, _ignore)

    # -- handlers (LCM thread) ---------------------------------------------------------------

    def _pose_handler(self, channel: str) -> Callable[[Any], None]:
        source = POSE_CHANNELS[channel]

        def handle(msg: Any) -> None:
            pose = pose_from_lcm(msg)
            if not all(np.isfinite([pose.x, pose.y, pose.theta])):
                raise ValueError(f"non-finite pose on {channel}")
            with self.state.lock:
                if source == "truth":
                    pose = self.truth_alignment.on_truth(pose)
                elif self.truth_alignment.on_reference(pose, source):
                    self.state.clear_trajectory("truth")
                    self.hub.broadcast(trajectory_frame("truth", []))
                self.state.set_pose(source, pose)
                self._pose_dirty.add(source)
                self.state.notify("pose")
            if source == "odometry":
                self.missions.on_pose(pose)

        return handle

    def _on_lidar(self, msg: Any) -> None:
        scan = scan_from_lcm(msg)
        with self.state.lock:
            best = self.state.best_pose()
            pose = best[1] if best is not None else None
            self.state.scan, self.state.scan_pose = scan, pose
            self.hub.broadcast(scan_frame(scan, pose), "scan", sticky=True)
            self.state.notify("scan")

    def _on_map(self, grid: OccupancyGrid) -> None:
        with self.state.lock:
            previous = self.state.map.version if self.state.map is not None else 0
            layer = self.state.set_map(grid)
            if layer.version != previous:
                self.hub.broadcast_map(layer, "map")
                self.state.notify("map")
                self.cspace_worker.submit(grid)

    def _update_cspace(self, grid: OccupancyGrid) -> None:
        cells = self.cspace_overlay.update(grid)
        with self.state.lock:
            previous = self.state.cspace.version if self.state.cspace is not None else 0
            layer = self.state.set_cspace(cells, grid)
            if layer.version != previous:
                self.hub.broadcast_map(layer, "cspace")
                self.state.notify("cspace")

    def _on_path(self, msg: Any) -> None:
        path = codec.PATH.from_lcm(msg)
        poses, t = list(path.poses), path.t
        with self.state.lock:
            self.state.path, self.state.path_t = poses, t
            self.hub.broadcast(path_frame(t, poses), "path", sticky=True)
            self.state.notify("path")

    def _on_path_request(self, msg: Any) -> None:
        """A goal sent by anyone (this server, the explorer, another ground station)."""
        goal = pose_from_lcm(msg.goal)
        if not all(np.isfinite([goal.x, goal.y, goal.theta])):
            raise ValueError("non-finite goal on PATH_REQUEST")
        with self.state.lock:
            old = self.state.goal
            same = old is not None and all(
                abs(a - b) < 1e-4
                for a, b in ((old.x, goal.x), (old.y, goal.y), (old.theta, goal.theta))
            )
            if not same:  # our own requests come back as float32: the same goal
                self.set_goal(goal)

    def _on_velocity(self, msg: Any) -> None:
        with self.state.lock:
            self.state.velocity = twist_from_lcm(msg)
            self.state.notify("velocity")

    def _on_wheels(self, msg: Any) -> None:
        sample = (
            us_to_s(msg.utime),
            float(msg.setpoint_m_s[0]),
            float(msg.setpoint_m_s[1]),
            float(msg.measured_m_s[0]),
            float(msg.measured_m_s[1]),
            float(msg.command[0]),
            float(msg.command[1]),
        )
        with self.state.lock:
            self.state.wheels.append(sample)
            self._wheels_pending.append(sample)
            self.state.notify("wheels")

    def _on_pid(self, msg: Any) -> None:
        wheels = [
            WheelGains(
                _f32(msg.kp[i]),
                _f32(msg.ki[i]),
                _f32(msg.kd[i]),
                _f32(msg.trim[i]),
                _f32(msg.integral_limit[i]),
            )
            for i in (0, 1)
        ]
        gains = PidGains(wheels[0], wheels[1], us_to_s(msg.utime))
        with self.state.lock:
            changed = self.state.pid is None or (self.state.pid.left, self.state.pid.right) != (
                gains.left,
                gains.right,
            )
            self.state.pid = gains
            if changed:
                self.hub.broadcast(pid_frame(gains), "pid", sticky=True)
                self.state.notify("pid")

    def _on_motion(self, msg: Any) -> None:
        motion = {
            "id": int(msg.id),
            "kind": _name(MOTION_KINDS, int(msg.kind)),
            "state": _name(MOTION_STATES, int(msg.state)),
            "progress": round(float(msg.progress), 4),
            "remaining": round(float(msg.remaining), 4),
        }
        motion = finite(motion)
        with self.state.lock:
            changed = motion != self.state.motion
            self.state.motion = motion
            if changed:
                self.hub.broadcast(json_frame("motion", **motion), "motion", sticky=True)
                self.state.notify("motion")

    def _on_odometry_status(self, msg: Any) -> None:
        status = {
            "gyrodometry_enabled": bool(msg.gyrodometry_enabled),
            "gyro_used": bool(msg.gyro_used),
            "gyro_switch_count": int(msg.gyro_switch_count),
            "gyro_bias_rad_s": float(msg.gyro_bias_rad_s),
            "bias_calibrated": bool(msg.bias_calibrated),
            "c_left": float(msg.c_left),
            "c_right": float(msg.c_right),
            "track_m": float(msg.track_m),
            "gyro_threshold_rad": float(msg.gyro_threshold_rad),
        }
        self._set_status("odometry_status", status)

    def _on_slam_status(self, msg: Any) -> None:
        mode = int(msg.slam_mode)
        status = {"mode": _name(SLAM_MODES, mode), "mode_id": mode, "map_path": msg.map_path}
        self._set_status("slam_status", status)

    def _on_planner_status(self, msg: Any) -> None:
        goal = pose_from_lcm(msg.goal)
        status = {
            "result": _name(PLANNER_RESULTS, int(msg.result)),
            "goal": pose_dict(goal),
            "num_waypoints": int(msg.num_waypoints),
            "path_length_m": round(float(msg.path_length_m), 4),
            "plan_time_ms": round(float(msg.plan_time_ms), 3),
            "replans": int(msg.replans),
            "message": msg.message,
        }
        self._set_status("planner_status", status)
        event = PlannerEvent(int(msg.result), goal, msg.message)
        if self.on_planner_answer is not None:
            self.on_planner_answer(int(msg.result), goal)
        self._mission_commands(self.missions.on_planner(event, time.time()))

    def _on_guidance_status(self, msg: Any) -> None:
        goal = pose_from_lcm(msg.goal)
        status = {
            "state": _name(GUIDANCE_STATES, int(msg.state)),
            "goal": pose_dict(goal),
            "distance_to_goal_m": round(float(msg.distance_to_goal_m), 4),
            "cross_track_m": round(float(msg.cross_track_m), 4),
            "replan_requests": int(msg.replan_requests),
            "recoveries": int(msg.recoveries),
            "message": msg.message,
        }
        self._set_status("guidance_status", status)
        event = GuidanceEvent(int(msg.state), goal, int(msg.recoveries), msg.message)
        self._mission_commands(self.missions.on_guidance(event, time.time()))

    def _on_exploration_status(self, msg: Any) -> None:
        status = {
            "state": _name(EXPLORE_STATES, int(msg.state)),
            "status": _name(EXPLORE_STATUS, int(msg.status)),
        }
        self._set_status("exploration_status", status)
        event = ExplorationEvent(int(msg.state), int(msg.status))
        self._mission_commands(self.missions.on_exploration(event, time.time()))

    def _on_sim_status(self, msg: Any) -> None:
        status = {
            "world": msg.world,
            "start": pose_dict(pose_from_lcm(msg.start)),
            "collisions": int(msg.collisions),
            "speed_factor": round(float(msg.speed_factor), 3),
        }
        self._set_status("sim_status", status)
        self.missions.on_collisions(int(msg.collisions))

    def _set_status(self, attr: str, value: dict[str, Any]) -> None:
        value = finite(value)  # NaN from a node is "unknown": null in JSON
        with self.state.lock:
            if getattr(self.state, attr) != value:
                setattr(self.state, attr, value)
                self._status_dirty = True
                self.state.notify("status")

    def _mission_commands(self, commands: list[Any]) -> None:
        self.mark_status_dirty()
        if commands and self.on_mission_commands is not None:
            self.on_mission_commands(commands)

    # -- changes made by the server itself ---------------------------------------------------

    def set_goal(self, goal: Pose2D | None) -> None:
        """Record and broadcast the goal the user set (None: cleared)."""
        with self.state.lock:
            self.state.goal = goal
            self.hub.broadcast(goal_frame(goal), "goal", sticky=True)
            self.state.notify("goal")

    def reset_trajectories(self) -> None:
        """Forget the trajectories, and tell the clients (an empty `trajectory` per source)."""
        with self.state.lock:
            self.state.clear_trajectories()
            self.truth_alignment.reset()
            for source in POSE_SOURCES:
                self.hub.broadcast(trajectory_frame(source, []))

    def mark_status_dirty(self) -> None:
        with self.state.lock:
            self._status_dirty = True

    def broadcast_nodes(self, nodes: list[dict[str, Any]]) -> None:
        """Called by the supervisor on every node state change."""
        self.hub.broadcast(json_frame("nodes", nodes=nodes), "nodes", sticky=True)

    # -- throttled frames (event loop) -------------------------------------------------------

    def status_body(self) -> dict[str, Any]:
        """The `status` frame's fields."""
        mission = self.missions.latest()
        with self.state.lock:
            body = {
                "mission": self.missions.describe(mission),
                "exploration": self.state.exploration_status,
                "slam": self.state.slam_status,
                "odometry": self.state.odometry_status,
                "planner": self.state.planner_status,
                "guidance": self.state.guidance_status,
                "sim": self.state.sim_status,
            }
        cleaned: dict[str, Any] = finite(body)
        return cleaned

    def rates(self) -> tuple[dict[str, float], dict[str, int]]:
        """Per-channel receive rate (Hz) and dropped (malformed or failed) message counts."""
        now = time.monotonic()
        stats = dict(self.bus.stats)
        rates = {name: round(_rate_hz(tuple(s.arrivals), now), 2) for name, s in stats.items()}
        dropped = {name: s.dropped for name, s in stats.items()}
        return rates, dropped

    def flush_poses(self) -> None:
        with self.state.lock:
            dirty, self._pose_dirty = self._pose_dirty, set()
            for source in dirty:
                pose = self.state.poses[source]
                self.hub.broadcast(pose_frame(source, pose), f"pose:{source}", sticky=True)

    def flush_wheels(self) -> None:
        with self.state.lock:
            pending, self._wheels_pending = self._wheels_pending, []
            if pending:
                self.hub.broadcast(wheels_frame(pending))

    def flush_status(self) -> None:
        with self.state.lock:
            if not self._status_dirty:
                return
            self._status_dirty = False
        frame = json_frame("status", **self.status_body())
        if frame != self._last_status:
            self._last_status = frame
            self.hub.broadcast(frame, "status", sticky=True)

    def flush_rates(self) -> None:
        rates, dropped = self.rates()

        def build(outbox: Outbox) -> str:
            return json_frame("rates", channels=rates, dropped=dropped, ws_dropped=outbox.dropped)

        self.hub.broadcast_each(build, "rates")

    async def run_ticker(self, mission_tick: Callable[[], None] | None = None) -> None:
        """Send the throttled frames forever (cancel the task to stop)."""
        s = self.settings
        periods = {
            "pose": 1.0 / s.ws_pose_rate_hz,
            "wheels": 1.0 / s.ws_wheels_rate_hz,
            "status": 1.0 / s.ws_status_rate_hz,
            "rates": s.ws_rates_period_s,
        }
        actions: dict[str, Callable[[], None]] = {
            "pose": self.flush_poses,
            "wheels": self.flush_wheels,
            "status": self.flush_status,
            "rates": self.flush_rates,
        }
        due = dict.fromkeys(periods, 0.0)
        step = min(periods.values())
        while True:
            now = time.monotonic()
            for kind, period in periods.items():
                if now >= due[kind]:
                    due[kind] = now + period
                    try:
                        actions[kind]()
                    except Exception:
                        log.exception("sending %s frames failed", kind)
            if mission_tick is not None and now >= due.get("mission", 0.0):
                due["mission"] = now + 1.0
                mission_tick()
            await asyncio.sleep(step)


def pid_frame(gains: PidGains) -> str:
    """`pid` frame of both wheels' gains."""
    return json_frame("pid", gains=pid_dict(gains))


def pid_dict(gains: PidGains) -> dict[str, dict[str, float]]:
    def wheel(w: WheelGains) -> dict[str, float]:
        return {
            "kp": w.kp,
            "ki": w.ki,
            "kd": w.kd,
            "trim": w.trim,
            "integral_limit": w.integral_limit,
        }

    return {"left": wheel(gains.left), "right": wheel(gains.right)}
