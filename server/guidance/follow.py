"""Path following: pure pursuit with speed and acceleration limits, turning in place at corners.

The tracker drives a differential robot along a polyline of `Pose2D` waypoints (the last one
carries the goal heading; NaN means "any heading"). It steers at a lookahead point on the path
(pure pursuit, R. C. Coulter, "Implementation of the Pure Pursuit Path Tracking Algorithm",
CMU-RI-TR-92-01, 1992), except that the lookahead never passes a sharp corner: the robot brakes
to the corner, turns in place and goes on. At the goal it stops within the position tolerance and
turns to the goal heading.

It never drives on a stale pose (it stops and waits), asks for a replan when the robot strays
from the path, and when it makes no progress it recovers: back off, turn towards the path, ask
for a replan. Every command passes the LIDAR collision monitor (`server.guidance.monitor`) last:
slower when something is close along its arc, turning only when the sweep is blocked (and a
replan is asked for). When the pose jumps (a SLAM loop closure corrects it), it finds its place
on the path again and asks for a new path from the corrected pose; after a large jump it stops
until that path comes.

Everything is pure: `step(state, inputs, cfg, now_s) -> (state, output)`; time is passed in.
"""

from __future__ import annotations

import enum
import itertools
import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
import numpy.typing as npt

from botlab import codes
from botlab.types import Pose2D, Twist2D, wrap_angle
from server.guidance.config import GuidanceConfig
from server.guidance.localize import pose_freshness
from server.guidance.monitor import guard, sweep_free_m


class Mode(enum.IntEnum):
    """Tracker modes: the GUIDANCE_STATUS states (`botlab.codes.GuidanceState`) and ALIGNING."""

    IDLE = codes.GuidanceState.IDLE.value
    FOLLOWING = codes.GuidanceState.FOLLOWING.value
    TURNING = codes.GuidanceState.TURNING.value
    REACHED = codes.GuidanceState.REACHED.value
    WAITING_POSE = codes.GuidanceState.WAITING_POSE.value
    RECOVERING = codes.GuidanceState.RECOVERING.value
    FAILED = codes.GuidanceState.FAILED.value
    ALIGNING = max(codes.GuidanceState) + 1
    """Turning in place onto a new path; not on the wire (reported as TURNING)."""

    @property
    def wire_state(self) -> codes.GuidanceState:
        """The GUIDANCE_STATUS state this mode is reported as."""
        if self is Mode.ALIGNING:
            return codes.GuidanceState.TURNING
        return codes.GuidanceState(self.value)


ACTIVE_MODES = frozenset(
    {Mode.FOLLOWING, Mode.TURNING, Mode.ALIGNING, Mode.WAITING_POSE, Mode.RECOVERING}
)
"""Modes in which the tracker commands the motors (and must keep sending commands)."""

EventKind = Literal["reached", "replan", "stuck", "failed"]

_CARRIED_NOTE = "; on odometry"
"""Added to the message while the pose is carried by odometry (an old SLAM fix)."""
_ANGLE_EPS = 1e-6
"""Grid paths turn by exact multiples of 45°: round-off must not make some of them corners."""


@dataclass(frozen=True)
class TrackerEvent:
    """Something the tracker raises and the node acts on: `replan` → PATH_REQUEST, same goal.

    Attributes:
        kind: reached (goal reached), replan (a new path is wanted), stuck (a recovery began),
            failed (the goal was given up).
        reason: Human-readable cause.
    """

    kind: EventKind
    reason: str = ""


@dataclass(frozen=True)
class GuidanceInputs:
    """What the tracker sees at one step.

    Attributes:
        pose: The latest pose estimate (map frame), its `t` the time it is valid at, s; None if
            there is none yet.
        new_path: A path received since the last step, or None. An empty tuple means stop.
        obstacles: (N, 2) LIDAR points near the robot in its body frame now, m, for the
            collision monitor; None: no LIDAR (commands go out unchecked).
        pose_jump_m: How far a pose correction since the last step moved the pose, m (0: none;
            smooth odometry motion is not a jump).
        pose_jump_rad: How much it turned it, rad.
        odometry_s: Time of the odometry pose `pose` was carried forward to from its SLAM fix,
            s; None: not carried (the fix alone). A fix older than `stale_pose_timeout_s` is
            still driven on, slowly, while carried by fresh odometry (`carry_max_s`).
        carried_m: Odometry distance run since the SLAM fix, m.
    """

    pose: Pose2D | None
    new_path: tuple[Pose2D, ...] | None = None
    obstacles: npt.NDArray[np.float64] | None = None
    pose_jump_m: float = 0.0
    pose_jump_rad: float = 0.0
    odometry_s: float | None = None
    carried_m: float = 0.0


@dataclass(frozen=True)
class GuidanceOutput:
    """The command of one step and what happened.

    Attributes:
        cmd: Body velocity to send (vx m/s, wz rad/s, t = now).
        events: Events raised at this step.
    """

    cmd: Twist2D
    events: tuple[TrackerEvent, ...] = ()


@dataclass(frozen=True)
class Recovery:
    """An unsticking manoeuvre in progress.

    Attributes:
        phase: backoff (straight back, or forward when backing up is blocked) then rotate
            (turn towards the path).
        start: Pose at the start of the phase.
        start_s: Time the phase began, s.
        direction: The back-off's direction: -1 reverse (the default), +1 forward (when the
            LIDAR shows the way back blocked and the way ahead freer).
    """

    phase: Literal["backoff", "rotate"]
    start: Pose2D
    start_s: float
    direction: float = -1.0


@dataclass(frozen=True)
class GuidanceState:
    """Everything the tracker remembers between steps.

    Attributes:
        mode: Current mode.
        path: The path being followed (duplicates removed).
        segment: Index i of the current segment path[i] → path[i+1].
        last_cmd: The previous command (for the acceleration limits).
        last_step_s: Time of the previous step, s; None before the first.
        resume_mode: Mode to go back to when a fresh pose arrives (after WAITING_POSE).
        progress_pose: Pose at the last sign of progress (stuck detection).
        progress_s: Time of the last sign of progress, s.
        commanded_m: Distance commanded (|vx|·dt of the commands sent) since then, m.
        recovery: The recovery in progress, if any.
        replan_requests: Replans asked for the current goal.
        recoveries: Recoveries made for the current goal.
        last_replan_s: Time of the last replan request, s.
        cross_track_m: Distance from the path at the last step, m.
        distance_to_goal_m: Straight-line distance to the goal at the last step, m.
        joining: A new path has just come and the robot has not yet set off along it (it turns in
            place onto it above `new_path_turn_rad`).
        hold_until_s: After a large pose jump the robot stands until a new path comes or this
            time passes, s; None: no hold.
        pose_jumps: Pose jumps large enough to replan for, since the start.
        message: Human-readable state.
    """

    mode: Mode = Mode.IDLE
    path: tuple[Pose2D, ...] = ()
    segment: int = 0
    last_cmd: Twist2D = field(default_factory=Twist2D)
    last_step_s: float | None = None
    resume_mode: Mode = Mode.FOLLOWING
    progress_pose: Pose2D | None = None
    progress_s: float = 0.0
    commanded_m: float = 0.0
    recovery: Recovery | None = None
    replan_requests: int = 0
    recoveries: int = 0
    last_replan_s: float = -math.inf
    cross_track_m: float = 0.0
    distance_to_goal_m: float = 0.0
    joining: bool = False
    hold_until_s: float | None = None
    pose_jumps: int = 0
    message: str = "idle"

    @property
    def goal(self) -> Pose2D | None:
        """The final pose of the path, or None without a path."""
        return self.path[-1] if self.path else None


@dataclass(frozen=True)
class _Track:
    """Where the robot is relative to the path at one step."""

    segment: int
    cross_track_m: float
    lookahead: tuple[float, float]
    speed_cap_m_s: float
    goal_distance_m: float


def step(
    state: GuidanceState, inputs: GuidanceInputs, cfg: GuidanceConfig, now_s: float
) -> tuple[GuidanceState, GuidanceOutput]:
    """Advance the tracker by one tick.

    Args:
        state: The state after the previous step (start with `GuidanceState()`).
        inputs: Latest pose and any new path.
        cfg: Limits and thresholds.
        now_s: Current time on the same clock as the pose stamps, s.

    Returns:
        The new state and the command (with events) to send now.
    """
    events: list[TrackerEvent] = []
    if inputs.new_path is not None:
        state = accept_path(state, inputs.new_path, inputs.pose, now_s)
    dt_s = _dt(state, cfg, now_s)
    state = replace(state, last_step_s=now_s)
    if state.mode not in ACTIVE_MODES:
        return _emit(replace(state, last_cmd=Twist2D(t=now_s)), Twist2D(t=now_s), events)
    pose = inputs.pose
    freshness = pose_freshness(
        None if pose is None else pose.t,
        inputs.odometry_s,
        inputs.carried_m,
        now_s,
        stale_s=cfg.stale_pose_timeout_s,
        carry_max_s=cfg.carry_max_s,
        carry_max_m=cfg.carry_max_m,
    )
    if pose is None or freshness == "stale":
        return _wait_for_pose(state, now_s, events, pose)
    if state.mode is Mode.WAITING_POSE:
        state = replace(state, mode=state.resume_mode, progress_pose=pose, progress_s=now_s)
    if len(state.path) == 1:
        state = replace(state, path=(replace(pose, t=state.path[0].t), state.path[0]))
    state = _on_pose_jump(state, inputs, pose, cfg, now_s, events)
    track = _locate(state, pose, cfg)
    state = replace(
        state,
        segment=track.segment,
        cross_track_m=track.cross_track_m,
        distance_to_goal_m=track.goal_distance_m,
    )
    if state.mode is Mode.RECOVERING:
        state, desired = _recover(state, pose, track, cfg, now_s, events)
    else:
        state = _check_stray(state, cfg, now_s, events)
        state = _check_stuck(state, pose, cfg, now_s, dt_s, events)
        if state.mode is Mode.RECOVERING and state.recovery is not None:
            away = _backoff_direction(inputs.obstacles, cfg)
            state = replace(state, recovery=replace(state.recovery, direction=away))
            desired = Twist2D(away * _backoff_speed(away, cfg), 0.0, now_s)
        elif state.mode is Mode.FAILED or _holding(state, now_s):
            desired = Twist2D(t=now_s)
        else:
            state, desired = _drive(state, pose, track, cfg, now_s, events)
    if freshness == "carried":
        cap = cfg.carry_speed_m_s
        desired = replace(desired, vx=min(max(desired.vx, -cap), cap))
        age_s = now_s - pose.t
        base = state.message.split(_CARRIED_NOTE)[0]
        state = replace(state, message=f"{base}{_CARRIED_NOTE}, SLAM {age_s:.1f} s old")
    elif _CARRIED_NOTE in state.message:
        state = replace(state, message=state.message.split(_CARRIED_NOTE)[0])
    if state.mode not in ACTIVE_MODES:
        return _emit(replace(state, last_cmd=Twist2D(t=now_s)), Twist2D(t=now_s), events)
    cmd = _limit(desired, state.last_cmd, cfg, dt_s, now_s)
    state, cmd = _monitor(state, cmd, inputs, cfg, now_s, events)
    return _emit(replace(state, last_cmd=cmd), cmd, events)


def accept_path(
    state: GuidanceState, path: tuple[Pose2D, ...], pose: Pose2D | None, now_s: float
) -> GuidanceState:
    """Start following `path` (empty: stop). A path to the same goal keeps the goal's counters.

    Args:
        state: Current state.
        path: New waypoints, first near the robot, last the goal.
        pose: Current pose, used as the start of a one-waypoint path.
        now_s: Current time, s.
    """
    cleaned = _dedupe(path)
    if not cleaned:
        return replace(
            state,
            mode=Mode.IDLE,
            path=(),
            segment=0,
            recovery=None,
            hold_until_s=None,
            message="stopped",
        )
    if state.mode is not Mode.IDLE and _same_path(cleaned, state.path):
        return state  # the same path sent again (while following it, or done): nothing changes
    same_goal = state.goal is not None and _same_goal(state.goal, cleaned[-1])
    if len(cleaned) == 1 and pose is not None:
        cleaned = (replace(pose, t=cleaned[0].t), cleaned[0])
    keep_recovery = same_goal and state.mode is Mode.RECOVERING
    mode = Mode.RECOVERING if keep_recovery else Mode.FOLLOWING
    if state.mode is Mode.WAITING_POSE:
        return replace(
            state,
            path=cleaned,
            segment=0,
            joining=True,
            hold_until_s=None,
            resume_mode=mode,
            replan_requests=state.replan_requests if same_goal else 0,
            recoveries=state.recoveries if same_goal else 0,
            message="new path; waiting for a pose",
        )
    return replace(
        state,
        mode=mode,
        path=cleaned,
        segment=0,
        joining=True,
        hold_until_s=None,
        recovery=state.recovery if keep_recovery else None,
        progress_pose=pose,
        progress_s=now_s,
        commanded_m=0.0,
        replan_requests=state.replan_requests if same_goal else 0,
        recoveries=state.recoveries if same_goal else 0,
        message="following",
    )


def _emit(
    state: GuidanceState, cmd: Twist2D, events: list[TrackerEvent]
) -> tuple[GuidanceState, GuidanceOutput]:
    return state, GuidanceOutput(cmd, tuple(events))


def _dt(state: GuidanceState, cfg: GuidanceConfig, now_s: float) -> float:
    if state.last_step_s is None:
        return 0.05
    return min(max(now_s - state.last_step_s, 0.0), cfg.max_dt_s)


def _same_goal(a: Pose2D, b: Pose2D) -> bool:
    return math.hypot(a.x - b.x, a.y - b.y) < 0.02


def _same_path(a: tuple[Pose2D, ...], b: tuple[Pose2D, ...]) -> bool:
    """Same waypoints (within 1 mm; headings within 1 mrad, NaN equal to NaN)."""

    def close(p: Pose2D, q: Pose2D) -> bool:
        both_nan = math.isnan(p.theta) and math.isnan(q.theta)
        turn = 0.0 if both_nan else abs(wrap_angle(p.theta - q.theta))
        return math.hypot(p.x - q.x, p.y - q.y) < 1e-3 and turn < 1e-3

    return len(a) == len(b) and all(close(p, q) for p, q in zip(a, b, strict=True))


def _dedupe(path: tuple[Pose2D, ...]) -> tuple[Pose2D, ...]:
    out: list[Pose2D] = []
    for p in path:
        if not (math.isfinite(p.x) and math.isfinite(p.y)):
            continue
        if out and math.hypot(p.x - out[-1].x, p.y - out[-1].y) < 1e-6:
            out[-1] = p
        else:
            out.append(p)
    return tuple(out)


def _wait_for_pose(
    state: GuidanceState, now_s: float, events: list[TrackerEvent], pose: Pose2D | None
) -> tuple[GuidanceState, GuidanceOutput]:
    resume = state.resume_mode if state.mode is Mode.WAITING_POSE else state.mode
    if resume in (Mode.TURNING, Mode.ALIGNING):
        resume = Mode.FOLLOWING
    age = "no pose yet" if pose is None else f"pose {now_s - pose.t:.2f} s old"
    stopped = Twist2D(t=now_s)
    new = replace(
        state,
        mode=Mode.WAITING_POSE,
        resume_mode=resume,
        last_cmd=stopped,
        progress_s=now_s,
        message=f"waiting for a fresh pose ({age})",
    )
    return _emit(new, stopped, events)


def _segment_distance(
    p: tuple[float, float], a: Pose2D, b: Pose2D
) -> tuple[float, float, tuple[float, float]]:
    """Distance from p to segment ab, the projection parameter t in [0, 1] and the closest point."""
    dx, dy = b.x - a.x, b.y - a.y
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0.0 else ((p[0] - a.x) * dx + (p[1] - a.y) * dy) / length2
    tc = min(max(t, 0.0), 1.0)
    q = (a.x + tc * dx, a.y + tc * dy)
    return math.hypot(p[0] - q[0], p[1] - q[1]), t, q


def is_sharp(path: tuple[Pose2D, ...], k: int, cfg: GuidanceConfig) -> bool:
    """True if interior vertex k turns more than the turn-in-place angle."""
    if k <= 0 or k >= len(path) - 1:
        return False
    a, b, c = path[k - 1], path[k], path[k + 1]
    turn = wrap_angle(math.atan2(c.y - b.y, c.x - b.x) - math.atan2(b.y - a.y, b.x - a.x))
    return abs(turn) > cfg.turn_in_place_angle_rad + _ANGLE_EPS


def _advance_segment(state: GuidanceState, p: tuple[float, float], cfg: GuidanceConfig) -> int:
    path, i = state.path, min(state.segment, len(state.path) - 2)
    while i < len(path) - 2:
        dist, t, _ = _segment_distance(p, path[i], path[i + 1])
        end = path[i + 1]
        if is_sharp(path, i + 1, cfg):
            passed = t >= 1.0 or math.hypot(p[0] - end.x, p[1] - end.y) < cfg.corner_reach_m
        else:
            next_dist = _segment_distance(p, path[i + 1], path[i + 2])[0]
            passed = t >= 1.0 or next_dist < dist
        if not passed:
            break
        i += 1
    return i


def turn_angle(path: tuple[Pose2D, ...], k: int) -> float:
    """Absolute heading change at interior vertex k (0 at the ends), rad."""
    if k <= 0 or k >= len(path) - 1:
        return 0.0
    a, b, c = path[k - 1], path[k], path[k + 1]
    return abs(wrap_angle(math.atan2(c.y - b.y, c.x - b.x) - math.atan2(b.y - a.y, b.x - a.x)))


def _locate(state: GuidanceState, pose: Pose2D, cfg: GuidanceConfig) -> _Track:
    """Closest segment, cross-track error, lookahead point and speed cap at this pose.

    The lookahead point never passes a bend (so the robot does not cut the inside of a corner,
    where the walls are) nor a sharp corner (where it stops and turns in place). The speed cap
    brakes for the goal, sharp corners and bends ahead (slower the sharper the bend).
    """
    path = state.path
    p = (pose.x, pose.y)
    i = _advance_segment(state, p, cfg)
    cross, _, q = _segment_distance(p, path[i], path[i + 1])
    for j in range(i + 1, min(i + cfg.search_window, len(path) - 1)):
        cross = min(cross, _segment_distance(p, path[j], path[j + 1])[0])
    speed = abs(state.last_cmd.vx)
    lookahead_m = min(cfg.lookahead_min_m + cfg.lookahead_time_s * speed, cfg.lookahead_max_m)
    brake = 0.8 * cfg.max_accel_m_s2
    horizon_m = cfg.max_speed_m_s**2 / (2.0 * brake) + lookahead_m
    look: tuple[float, float] | None = None
    # `near`: the point lookahead_min_m ahead through bends; it replaces a bend vertex as the
    # aim when that vertex is closer than this (pure pursuit's curvature blows up near its aim)
    near: tuple[float, float] | None = None
    at_bend = False
    cap, walked, pos = cfg.max_speed_m_s, 0.0, q
    for k in range(i + 1, len(path)):
        end = (path[k].x, path[k].y)
        seg = math.hypot(end[0] - pos[0], end[1] - pos[1])
        if look is None and walked + seg >= lookahead_m:
            f = (lookahead_m - walked) / seg if seg > 0 else 0.0
            look = (pos[0] + f * (end[0] - pos[0]), pos[1] + f * (end[1] - pos[1]))
        if near is None and walked + seg >= cfg.lookahead_min_m:
            f = (cfg.lookahead_min_m - walked) / seg if seg > 0 else 0.0
            near = (pos[0] + f * (end[0] - pos[0]), pos[1] + f * (end[1] - pos[1]))
        walked += seg
        pos = end
        turn = turn_angle(path, k)
        if k == len(path) - 1:
            cap = min(cap, math.sqrt(2.0 * brake * walked), cfg.approach_gain_per_s * walked)
        elif turn > cfg.turn_in_place_angle_rad + _ANGLE_EPS:
            d = max(walked - cfg.corner_reach_m, 0.0)
            v_end = cfg.corner_speed_m_s
            cap = min(
                cap, math.sqrt(v_end**2 + 2.0 * brake * d), v_end + cfg.approach_gain_per_s * d
            )
        elif turn > cfg.bend_angle_rad:
            if look is None:
                look, at_bend = end, True
            share = 1.0 - (turn / cfg.turn_in_place_angle_rad) ** 2
            v_end = max(cfg.corner_speed_m_s, cfg.max_speed_m_s * share)
            cap = min(cap, math.sqrt(v_end**2 + 2.0 * brake * walked))
            continue
        else:
            if walked > horizon_m and look is not None:
                break
            continue
        look = end if look is None else look
        near = end if near is None else near
        break
    close = look is not None and math.hypot(look[0] - p[0], look[1] - p[1]) < cfg.lookahead_min_m
    if at_bend and close and near is not None:
        look = near
    goal = path[-1]
    return _Track(
        segment=i,
        cross_track_m=cross,
        lookahead=look if look is not None else (path[-1].x, path[-1].y),
        speed_cap_m_s=cap,
        goal_distance_m=math.hypot(goal.x - pose.x, goal.y - pose.y),
    )


def _on_pose_jump(
    state: GuidanceState,
    inputs: GuidanceInputs,
    pose: Pose2D,
    cfg: GuidanceConfig,
    now_s: float,
    events: list[TrackerEvent],
) -> GuidanceState:
    """A pose correction that moved the robot: find its place on the path again, ask for a new
    path from the corrected pose, and after a large one stand until it comes."""
    small = inputs.pose_jump_m < cfg.pose_jump_replan_m
    if small and inputs.pose_jump_rad < cfg.pose_jump_replan_rad:
        return state
    jump = f"pose jumped {inputs.pose_jump_m:.2f} m / {math.degrees(inputs.pose_jump_rad):.0f}°"
    state = replace(
        state,
        segment=_nearest_segment(state.path, (pose.x, pose.y)),
        pose_jumps=state.pose_jumps + 1,
        progress_pose=pose,
        progress_s=now_s,
    )
    state = _request_replan(
        state, f"{jump}: a path from the corrected pose", cfg, now_s, events, True
    )
    large = inputs.pose_jump_m >= cfg.pose_jump_stop_m
    if large or inputs.pose_jump_rad >= cfg.pose_jump_stop_rad:
        hold = now_s + cfg.pose_jump_hold_s
        return replace(state, hold_until_s=hold, joining=True, message=f"{jump}: stopped")
    return state


def _holding(state: GuidanceState, now_s: float) -> bool:
    """Standing after a large pose jump, waiting for the new path."""
    return state.hold_until_s is not None and now_s < state.hold_until_s


def _nearest_segment(path: tuple[Pose2D, ...], p: tuple[float, float]) -> int:
    """Index of the segment of `path` nearest to p."""
    distances = [_segment_distance(p, a, b)[0] for a, b in itertools.pairwise(path)]
    return int(np.argmin(distances)) if distances else 0


def _monitor(
    state: GuidanceState,
    cmd: Twist2D,
    inputs: GuidanceInputs,
    cfg: GuidanceConfig,
    now_s: float,
    events: list[TrackerEvent],
) -> tuple[GuidanceState, Twist2D]:
    """The collision monitor has the last word; a blocked sweep while following asks for a new
    path (the map may not show yet what the LIDAR sees)."""
    out = guard(cmd, inputs.obstacles, cfg.monitor)
    if out.blocked and state.mode is Mode.FOLLOWING:
        reason = f"blocked: {out.free_m * 100:.0f} cm free ahead on the LIDAR"
        state = _request_replan(state, reason, cfg, now_s, events)
        state = replace(state, message=f"following; {reason}")
    return state, out.cmd


def _request_replan(
    state: GuidanceState,
    reason: str,
    cfg: GuidanceConfig,
    now_s: float,
    events: list[TrackerEvent],
    force: bool = False,
) -> GuidanceState:
    if not force and now_s - state.last_replan_s < cfg.replan_min_interval_s:
        return state
    events.append(TrackerEvent("replan", reason))
    return replace(state, replan_requests=state.replan_requests + 1, last_replan_s=now_s)


def _check_stray(
    state: GuidanceState, cfg: GuidanceConfig, now_s: float, events: list[TrackerEvent]
) -> GuidanceState:
    if state.cross_track_m <= cfg.stray_distance_m:
        return state
    reason = f"strayed {state.cross_track_m:.2f} m from the path"
    return _request_replan(state, reason, cfg, now_s, events)


def _check_stuck(
    state: GuidanceState,
    pose: Pose2D,
    cfg: GuidanceConfig,
    now_s: float,
    dt_s: float,
    events: list[TrackerEvent],
) -> GuidanceState:
    ref = state.progress_pose
    commanded_m = state.commanded_m + abs(state.last_cmd.vx) * dt_s
    # Progress is translation (as Nav2's progress checker has it), except while turning to the
    # goal heading: a robot whose front is against a wall turns (its arcs lose their forward
    # part, the monitor keeps only the turn of a blocked command), its heading error grows
    # past the turn-in-place angle, it turns back, pushes again: with turning as progress
    # this went on for 14 s beside a wall end on a generated floor without a recovery. A
    # turn in place at a corner takes under 2 s, well within `stuck_time_s`.
    turning = state.mode is Mode.ALIGNING
    if ref is None or _moved(ref, pose, cfg, turning, commanded_m):
        return replace(state, progress_pose=pose, progress_s=now_s, commanded_m=0.0)
    if now_s - state.progress_s < cfg.stuck_time_s:
        return replace(state, commanded_m=commanded_m)
    if state.recoveries >= cfg.max_recoveries:
        events.append(TrackerEvent("failed", f"stuck after {state.recoveries} recoveries"))
        return replace(state, mode=Mode.FAILED, recovery=None, message="failed: stuck")
    events.append(TrackerEvent("stuck", f"no progress for {now_s - state.progress_s:.1f} s"))
    return replace(
        state,
        mode=Mode.RECOVERING,
        recovery=Recovery("backoff", pose, now_s),
        recoveries=state.recoveries + 1,
        message="recovering: backing off",
    )


def _moved(
    ref: Pose2D, pose: Pose2D, cfg: GuidanceConfig, turning: bool, commanded_m: float
) -> bool:
    need_m = max(cfg.stuck_distance_m, cfg.stuck_progress_share * commanded_m)
    far = math.hypot(pose.x - ref.x, pose.y - ref.y) >= need_m
    turned = abs(wrap_angle(pose.theta - ref.theta)) >= cfg.stuck_angle_rad
    return far or (turning and turned)


def _backoff_direction(obstacles: npt.NDArray[np.float64] | None, cfg: GuidanceConfig) -> float:
    """-1: back up (Nav2's backup recovery), unless the LIDAR shows less than the back-off
    distance free behind and more ahead: then +1, forward (the robot is wedged with its back
    to something). Ahead may hold a wall within the LIDAR's minimum range the robot never saw,
    so forward is only the way out when backing up is not."""
    if obstacles is None or not len(obstacles):
        return -1.0
    speed = cfg.max_reverse_speed_m_s
    back_m = sweep_free_m(obstacles, Twist2D(-speed, 0.0), cfg.monitor)
    ahead_m = sweep_free_m(obstacles, Twist2D(speed, 0.0), cfg.monitor)
    return 1.0 if back_m < cfg.backoff_distance_m and ahead_m > back_m else -1.0


def _backoff_speed(direction: float, cfg: GuidanceConfig) -> float:
    """The back-off's speed, m/s: the reverse limit, or the same forward."""
    if direction < 0.0:
        return cfg.max_reverse_speed_m_s
    return min(cfg.max_reverse_speed_m_s, cfg.max_speed_m_s)


def _heading_to(pose: Pose2D, point: tuple[float, float]) -> float:
    return wrap_angle(math.atan2(point[1] - pose.y, point[0] - pose.x) - pose.theta)


def _turn_rate(error_rad: float, cfg: GuidanceConfig) -> float:
    rate = min(cfg.turn_gain_per_s * abs(error_rad), cfg.max_angular_speed_rad_s)
    return math.copysign(max(rate, cfg.min_angular_speed_rad_s), error_rad)


def _recover(
    state: GuidanceState,
    pose: Pose2D,
    track: _Track,
    cfg: GuidanceConfig,
    now_s: float,
    events: list[TrackerEvent],
) -> tuple[GuidanceState, Twist2D]:
    rec = state.recovery or Recovery("backoff", pose, now_s)
    if rec.phase == "backoff":
        backed = math.hypot(pose.x - rec.start.x, pose.y - rec.start.y)
        if backed < cfg.backoff_distance_m and now_s - rec.start_s < cfg.backoff_timeout_s:
            speed = rec.direction * _backoff_speed(rec.direction, cfg)
            return replace(state, recovery=rec), Twist2D(speed, 0.0, now_s)
        rec = Recovery("rotate", pose, now_s)
        state = replace(state, recovery=rec, message="recovering: turning to the path")
    error = _heading_to(pose, track.lookahead)
    if abs(error) > cfg.turn_exit_angle_rad and now_s - rec.start_s < cfg.recovery_rotate_timeout_s:
        return state, Twist2D(0.0, _turn_rate(error, cfg), now_s)
    state = _request_replan(state, "recovered from being stuck", cfg, now_s, events, force=True)
    state = replace(
        state,
        mode=Mode.FOLLOWING,
        recovery=None,
        progress_pose=pose,
        progress_s=now_s,
        commanded_m=0.0,
        message="following",
    )
    return state, Twist2D(t=now_s)


def _drive(
    state: GuidanceState,
    pose: Pose2D,
    track: _Track,
    cfg: GuidanceConfig,
    now_s: float,
    events: list[TrackerEvent],
) -> tuple[GuidanceState, Twist2D]:
    goal = state.path[-1]
    if _at_goal(state, pose, track, cfg):
        return _align(state, pose, goal, cfg, now_s, events)
    error = _heading_to(pose, track.lookahead)
    turning = state.mode is Mode.TURNING
    limit = cfg.new_path_turn_rad if state.joining else cfg.heading_error_turn_rad
    limit = cfg.turn_exit_angle_rad if turning else limit
    if abs(error) > limit:
        new = replace(state, mode=Mode.TURNING, joining=False, message="turning in place")
        return new, Twist2D(0.0, _turn_rate(error, cfg), now_s)
    state = replace(state, mode=Mode.FOLLOWING, joining=False, message="following")
    return state, _pursue(pose, track, error, cfg, now_s)


def _at_goal(state: GuidanceState, pose: Pose2D, track: _Track, cfg: GuidanceConfig) -> bool:
    """Within tolerance, and (to stop near the centre) no more than a quarter of it to go."""
    if track.segment != len(state.path) - 2:
        return False
    if state.mode is Mode.ALIGNING:
        return track.goal_distance_m <= cfg.goal_leave_factor * cfg.goal_tolerance_m
    if track.goal_distance_m > cfg.goal_tolerance_m:
        return False
    a, b = state.path[-2], state.path[-1]
    length = max(math.hypot(b.x - a.x, b.y - a.y), 1e-9)
    to_go_m = ((b.x - pose.x) * (b.x - a.x) + (b.y - pose.y) * (b.y - a.y)) / length
    return to_go_m <= 0.25 * cfg.goal_tolerance_m


def _pursue(
    pose: Pose2D, track: _Track, error: float, cfg: GuidanceConfig, now_s: float
) -> Twist2D:
    look_m = max(math.hypot(track.lookahead[0] - pose.x, track.lookahead[1] - pose.y), 1e-3)
    curvature = 2.0 * math.sin(error) / look_m
    speed = min(track.speed_cap_m_s, _heading_speed_cap(error, cfg))
    if abs(curvature) > 1e-9:
        speed = min(speed, cfg.max_angular_speed_rad_s / abs(curvature))
    speed = max(speed, cfg.min_speed_m_s)
    return Twist2D(speed, speed * curvature, now_s)


def _heading_speed_cap(error_rad: float, cfg: GuidanceConfig) -> float:
    """Speed limit for a heading error to the lookahead point, m/s: full up to
    `slow_heading_error_rad`, falling linearly to the corner speed at the turn-in-place error."""
    excess = abs(error_rad) - cfg.slow_heading_error_rad
    if excess <= 0.0:
        return cfg.max_speed_m_s
    share = max(1.0 - excess / (cfg.heading_error_turn_rad - cfg.slow_heading_error_rad), 0.0)
    return max(cfg.max_speed_m_s * share, cfg.corner_speed_m_s)


def _align(
    state: GuidanceState,
    pose: Pose2D,
    goal: Pose2D,
    cfg: GuidanceConfig,
    now_s: float,
    events: list[TrackerEvent],
) -> tuple[GuidanceState, Twist2D]:
    error = 0.0 if not math.isfinite(goal.theta) else wrap_angle(goal.theta - pose.theta)
    if abs(error) <= cfg.goal_heading_tolerance_rad:
        events.append(TrackerEvent("reached", f"goal reached ({state.distance_to_goal_m:.3f} m)"))
        return replace(state, mode=Mode.REACHED, message="goal reached"), Twist2D(t=now_s)
    new = replace(state, mode=Mode.ALIGNING, message="turning to the goal heading")
    return new, Twist2D(0.0, _turn_rate(error, cfg), now_s)


def _limit(
    desired: Twist2D, last: Twist2D, cfg: GuidanceConfig, dt_s: float, now_s: float
) -> Twist2D:
    """Clamp the command to the speed limits and the step to the acceleration (speeding up) and
    braking (slowing down) limits."""
    vx = min(max(desired.vx, -cfg.max_reverse_speed_m_s), cfg.max_speed_m_s)
    wz = min(max(desired.wz, -cfg.max_angular_speed_rad_s), cfg.max_angular_speed_rad_s)
    dv, dw = cfg.max_accel_m_s2 * dt_s, cfg.max_angular_accel_rad_s2 * dt_s
    brake = max(cfg.max_brake_m_s2, cfg.max_accel_m_s2) * dt_s
    # slowing towards zero may use the braking limit; speeding up (either way) the acceleration
    lo = max(last.vx - brake, min(0.0, last.vx - dv)) if last.vx > 0.0 else last.vx - dv
    hi = min(last.vx + brake, max(0.0, last.vx + dv)) if last.vx < 0.0 else last.vx + dv
    vx = min(max(vx, lo), hi)
    wz = min(max(wz, last.wz - dw), last.wz + dw)
    return Twist2D(vx, wz, now_s)
