"""The pure path tracker, closed-loop with a simulated unicycle (motor lag), on a stepped clock."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from botlab.types import OccupancyGrid, Pose2D, Twist2D, wrap_angle
from server.guidance.config import PRESETS, SEED, GuidanceConfig
from server.guidance.follow import (
    GuidanceInputs,
    GuidanceState,
    Mode,
    TrackerEvent,
    step,
)
from server.guidance.localize import OdometryHistory, correction_change, fused_pose, map_from_odom
from server.planning.config import PlannerConfig
from server.planning.session import PlannerOutput, PlannerSession

DT_S = 0.05
CFG = GuidanceConfig()


@dataclass
class Unicycle:
    """A differential robot: body speeds follow the command with a first-order lag."""

    pose: Pose2D
    tau_s: float = 0.08
    vx: float = 0.0
    wz: float = 0.0

    def advance(self, cmd: Twist2D, dt_s: float) -> None:
        k = dt_s / (self.tau_s + dt_s)
        self.vx += k * (cmd.vx - self.vx)
        self.wz += k * (cmd.wz - self.wz)
        p = self.pose
        theta = p.theta + self.wz * dt_s
        mid = p.theta + 0.5 * self.wz * dt_s
        self.pose = Pose2D(
            p.x + self.vx * math.cos(mid) * dt_s,
            p.y + self.vx * math.sin(mid) * dt_s,
            wrap_angle(theta),
            p.t + dt_s,
        )


@dataclass
class Run:
    poses: list[Pose2D] = field(default_factory=list)
    cmds: list[Twist2D] = field(default_factory=list)
    modes: list[Mode] = field(default_factory=list)
    events: list[TrackerEvent] = field(default_factory=list)
    state: GuidanceState = field(default_factory=GuidanceState)

    def step(self, inputs: GuidanceInputs, cfg: GuidanceConfig, t: float) -> Twist2D:
        """One tracker step, recorded; the command."""
        self.state, out = step(self.state, inputs, cfg, t)
        assert inputs.pose is not None
        self.poses.append(inputs.pose)
        self.cmds.append(out.cmd)
        self.modes.append(self.state.mode)
        self.events.extend(out.events)
        return out.cmd


def drive(
    path: list[Pose2D],
    start: Pose2D,
    cfg: GuidanceConfig = CFG,
    max_s: float = 60.0,
    walls: np.ndarray | None = None,
) -> Run:
    """Closed loop from `start`; `walls` (N, 2) world points the LIDAR sees (the path does not
    know them)."""
    bot = Unicycle(start)
    run = Run()
    new_path: tuple[Pose2D, ...] | None = tuple(path)
    t = 0.0
    while t < max_s:
        seen = None if walls is None else in_body(walls, bot.pose)
        cmd = run.step(GuidanceInputs(bot.pose, new_path, obstacles=seen), cfg, t)
        new_path = None
        if run.state.mode is Mode.REACHED:
            break
        bot.advance(cmd, DT_S)
        t += DT_S
    return run


def in_body(points: np.ndarray, pose: Pose2D) -> np.ndarray:
    """World points (N, 2) in the body frame of `pose`."""
    c, s = math.cos(pose.theta), math.sin(pose.theta)
    dx, dy = points[:, 0] - pose.x, points[:, 1] - pose.y
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy])


def assert_limits(run: Run, cfg: GuidanceConfig = CFG) -> None:
    eps = 1e-9
    prev = Twist2D()
    for cmd in run.cmds:
        assert -cfg.max_reverse_speed_m_s - eps <= cmd.vx <= cfg.max_speed_m_s + eps
        assert abs(cmd.wz) <= cfg.max_angular_speed_rad_s + eps
        stopped = (cmd.vx, cmd.wz) == (0.0, 0.0)
        assert abs(cmd.wz - prev.wz) <= cfg.max_angular_accel_rad_s2 * DT_S + 1e-6 or stopped
        if cmd.vx != 0.0 or prev.vx != 0.0:
            slowing = abs(cmd.vx) < abs(prev.vx) and cmd.vx * prev.vx >= 0.0
            rate = max(cfg.max_brake_m_s2, cfg.max_accel_m_s2) if slowing else cfg.max_accel_m_s2
            assert abs(cmd.vx - prev.vx) <= rate * DT_S + 1e-6 or cmd.vx == 0.0
        prev = cmd


def final_errors(run: Run, goal: Pose2D) -> tuple[float, float]:
    last = run.poses[-1]
    return math.hypot(last.x - goal.x, last.y - goal.y), abs(wrap_angle(last.theta - goal.theta))


def test_straight_path_reaches_goal_within_tolerance() -> None:
    goal = Pose2D(2.0, 0.0, 0.0)
    run = drive([Pose2D(0.0, 0.0), goal], Pose2D(0.0, 0.0, 0.0))
    assert run.state.mode is Mode.REACHED
    assert [e.kind for e in run.events] == ["reached"]
    dist, heading = final_errors(run, goal)
    assert dist <= CFG.goal_tolerance_m
    assert heading <= CFG.goal_heading_tolerance_rad
    assert max(c.vx for c in run.cmds) == pytest.approx(CFG.max_speed_m_s, rel=0.01)
    assert_limits(run)


def test_l_path_turns_in_place_at_the_corner_and_aligns_at_goal() -> None:
    corner, goal = Pose2D(1.0, 0.0), Pose2D(1.0, 1.0, math.pi / 2)
    run = drive([Pose2D(0.0, 0.0), corner, goal], Pose2D(0.0, 0.0, 0.0))
    assert run.state.mode is Mode.REACHED
    dist, heading = final_errors(run, goal)
    assert dist <= CFG.goal_tolerance_m
    assert heading <= CFG.goal_heading_tolerance_rad
    turning = [
        (p, c) for p, c, m in zip(run.poses, run.cmds, run.modes, strict=True) if m is Mode.TURNING
    ]
    assert turning, "the 90° corner should be taken by turning in place"
    for pose, cmd in turning:
        assert math.hypot(pose.x - corner.x, pose.y - corner.y) < 0.1
        assert abs(cmd.vx) <= CFG.corner_speed_m_s + 1e-9
    # never far from the two legs of the L
    for p in run.poses:
        assert min(abs(p.y) if p.x <= 1.0 else 9.0, abs(p.x - 1.0)) < 0.06
    assert_limits(run)


def test_seed_preset_turns_on_the_spot_to_1_degree_and_reaches_5_cm() -> None:
    goal = Pose2D(1.0, 1.0, math.pi / 2)
    run = drive([Pose2D(0.0, 0.0), Pose2D(1.0, 0.0), goal], Pose2D(0.0, 0.0, 0.3), SEED)
    assert run.state.mode is Mode.REACHED
    dist, heading = final_errors(run, goal)
    assert dist <= SEED.goal_tolerance_m and heading <= math.radians(1.0)
    starts = [i for i in range(1, len(run.modes)) if run.modes[i - 1] is Mode.TURNING
              and run.modes[i] is not Mode.TURNING]  # fmt: skip
    # from the start heading it drives off only once within about 1° of the first leg
    assert abs(wrap_angle(run.poses[starts[0]].theta)) < math.radians(1.5)
    # with a 5 cm lookahead the corner is cut in short turn-and-drive steps, slower than default
    assert len(starts) > 2
    assert len(run.poses) > len(drive([Pose2D(0.0, 0.0), Pose2D(1.0, 0.0), goal],
                                      Pose2D(0.0, 0.0, 0.3)).poses)  # fmt: skip
    assert_limits(run, SEED)
    assert PRESETS["seed"] is SEED and PRESETS["default"] == GuidanceConfig()


def test_smooth_gentle_curve_does_not_stop() -> None:
    path = [Pose2D(0.1 * i, 0.2 * math.sin(0.1 * i)) for i in range(31)]
    run = drive(path, Pose2D(0.0, 0.0, math.atan2(0.02, 0.1)))
    assert run.state.mode is Mode.REACHED
    assert Mode.TURNING not in run.modes[:-5]
    cruise = [c.vx for c in run.cmds[20:-40]]
    assert min(cruise) > 0.5 * CFG.max_speed_m_s
    assert_limits(run)


def test_goal_behind_turns_in_place_first() -> None:
    goal = Pose2D(-1.0, 0.0, math.pi)
    run = drive([Pose2D(0.0, 0.0), goal], Pose2D(0.0, 0.0, 0.0))
    assert run.modes[0] is Mode.TURNING
    first_follow = run.modes.index(Mode.FOLLOWING)
    for cmd in run.cmds[:first_follow]:
        assert cmd.vx == 0.0
    assert final_errors(run, goal)[0] <= CFG.goal_tolerance_m


def test_nan_goal_heading_means_any_heading() -> None:
    goal = Pose2D(1.0, 0.0, math.nan)
    run = drive([Pose2D(0.0, 0.0), goal], Pose2D(0.0, 0.0, 0.0))
    assert run.state.mode is Mode.REACHED
    assert Mode.ALIGNING not in run.modes


def test_single_waypoint_path_starts_from_the_robot() -> None:
    goal = Pose2D(0.5, 0.5, 0.0)
    run = drive([goal], Pose2D(0.0, 0.0, 0.0))
    assert run.state.mode is Mode.REACHED
    assert final_errors(run, goal)[0] <= CFG.goal_tolerance_m


def test_stale_pose_stops_and_waits_then_resumes() -> None:
    path = (Pose2D(0.0, 0.0), Pose2D(2.0, 0.0))
    state = GuidanceState()
    pose = Pose2D(0.5, 0.0, 0.0, t=10.0)
    state, out = step(state, GuidanceInputs(pose, path), CFG, 10.0)
    state, out = step(state, GuidanceInputs(pose), CFG, 10.05)
    assert out.cmd.vx > 0.0
    state, out = step(state, GuidanceInputs(pose), CFG, 10.0 + CFG.stale_pose_timeout_s + 0.1)
    assert state.mode is Mode.WAITING_POSE
    assert (out.cmd.vx, out.cmd.wz) == (0.0, 0.0)
    t = 10.0 + CFG.stale_pose_timeout_s + 0.2
    state, out = step(state, GuidanceInputs(replace(pose, t=t)), CFG, t)
    assert state.mode is Mode.FOLLOWING
    assert out.cmd.vx > 0.0


def test_an_old_fix_carried_by_odometry_is_driven_on_slowly_until_its_bound() -> None:
    path = (Pose2D(0.0, 0.0), Pose2D(5.0, 0.0))
    state = GuidanceState()
    fix = Pose2D(0.5, 0.0, 0.0, t=10.0)
    state, out = step(state, GuidanceInputs(fix, path), CFG, 10.0)
    t, x = 10.0, 0.5
    speeds: dict[float, float] = {}
    while state.mode is not Mode.WAITING_POSE and t < 20.0:
        t += 0.05
        pose = Pose2D(x, 0.0, 0.0, fix.t)  # the fix carried along by odometry
        inputs = GuidanceInputs(pose, odometry_s=t - 0.02, carried_m=x - 0.5)
        state, out = step(state, inputs, CFG, t)
        speeds[round(t - fix.t, 2)] = out.cmd.vx
        x += out.cmd.vx * 0.05
    assert max(v for a, v in speeds.items() if a <= CFG.stale_pose_timeout_s) > CFG.carry_speed_m_s
    carried = [v for a, v in speeds.items() if CFG.stale_pose_timeout_s + 0.5 < a < 4.9]
    assert carried and min(carried) > 0.0, "it keeps driving on the carried pose"
    assert max(carried) <= CFG.carry_speed_m_s + 1e-9, "slowly"
    assert "on odometry" in state.message or state.mode is Mode.WAITING_POSE
    assert state.mode is Mode.WAITING_POSE, "then it stops and waits"
    assert t - fix.t == pytest.approx(CFG.carry_max_s, abs=0.06)
    assert (out.cmd.vx, out.cmd.wz) == (0.0, 0.0)
    # a fresh fix: on again at full speed
    state, out = step(state, GuidanceInputs(Pose2D(x, 0.0, 0.0, t + 0.05)), CFG, t + 0.05)
    assert state.mode is Mode.FOLLOWING and "on odometry" not in state.message


def test_a_carried_pose_stops_after_its_distance() -> None:
    cfg = replace(CFG, carry_max_m=0.2)
    path = (Pose2D(0.0, 0.0), Pose2D(5.0, 0.0))
    fix = Pose2D(0.5, 0.0, 0.0, t=10.0)
    state, _ = step(GuidanceState(), GuidanceInputs(fix, path), cfg, 10.0)
    inputs = GuidanceInputs(replace(fix, x=0.6), odometry_s=11.5, carried_m=0.1)
    state, out = step(state, inputs, cfg, 11.5)
    assert state.mode is Mode.FOLLOWING and out.cmd.vx > 0.0
    inputs = GuidanceInputs(replace(fix, x=0.75), odometry_s=11.55, carried_m=0.25)
    state, out = step(state, inputs, cfg, 11.55)
    assert state.mode is Mode.WAITING_POSE and out.cmd.vx == 0.0


def test_no_pose_at_all_waits() -> None:
    path = (Pose2D(0.0, 0.0), Pose2D(1.0, 0.0))
    state, out = step(GuidanceState(), GuidanceInputs(None, path), CFG, 0.0)
    assert state.mode is Mode.WAITING_POSE
    assert out.cmd == Twist2D(t=0.0)


def test_empty_path_stops_at_once() -> None:
    new: tuple[Pose2D, ...] | None = (Pose2D(0.0, 0.0), Pose2D(2.0, 0.0))
    state = GuidanceState()
    t = 0.0
    for _ in range(30):
        state, out = step(state, GuidanceInputs(Pose2D(0.0, 0.0, 0.0, t), new), CFG, t)
        new = None
        t += DT_S
    state, out = step(state, GuidanceInputs(Pose2D(0.0, 0.0, 0.0, t)), CFG, t)
    assert out.cmd.vx > 0.2
    state, out = step(state, GuidanceInputs(Pose2D(0.0, 0.0, 0.0, t), ()), CFG, t + DT_S)
    assert state.mode is Mode.IDLE
    assert (out.cmd.vx, out.cmd.wz) == (0.0, 0.0)


def test_straying_asks_for_a_replan_at_most_every_interval() -> None:
    path = (Pose2D(0.0, 0.0), Pose2D(3.0, 0.0))
    state = GuidanceState()
    replans = 0
    t = 0.0
    new: tuple[Pose2D, ...] | None = path
    while t < 3.0:
        off = Pose2D(0.2 * t, 0.6, 0.0, t)  # far off the path, but moving (not stuck)
        state, out = step(state, GuidanceInputs(off, new), CFG, t)
        new = None
        replans += sum(e.kind == "replan" for e in out.events)
        t += DT_S
    expected = math.floor(3.0 / CFG.replan_min_interval_s) + 1
    assert replans == expected
    assert state.replan_requests == expected
    assert state.cross_track_m == pytest.approx(0.6)


def test_on_the_path_no_replan() -> None:
    run = drive([Pose2D(0.0, 0.0), Pose2D(1.5, 0.0)], Pose2D(0.0, 0.0, 0.0))
    assert all(e.kind != "replan" for e in run.events)


def test_stuck_robot_backs_off_rotates_and_asks_for_a_replan() -> None:
    path = (Pose2D(0.0, 0.0), Pose2D(2.0, 0.0), Pose2D(2.0, 1.0))
    wall_x = 0.8
    bot = Unicycle(Pose2D(0.0, 0.0, 0.0))
    state = GuidanceState()
    new: tuple[Pose2D, ...] | None = path
    kinds: list[str] = []
    modes: list[Mode] = []
    cmds: list[Twist2D] = []
    t = 0.0
    while t < 30.0 and "replan" not in kinds:
        state, out = step(state, GuidanceInputs(bot.pose, new), CFG, t)
        new = None
        kinds += [e.kind for e in out.events]
        modes.append(state.mode)
        cmds.append(out.cmd)
        bot.advance(out.cmd, DT_S)
        if bot.pose.x > wall_x:  # a wall the map does not know: the robot cannot pass it
            bot.pose = replace(bot.pose, x=wall_x)
            bot.vx = 0.0
        t += DT_S
    assert kinds[:2] == ["stuck", "replan"]
    assert state.recoveries == 1
    assert state.mode is Mode.FOLLOWING
    recovering = [c for c, m in zip(cmds, modes, strict=True) if m is Mode.RECOVERING]
    assert any(c.vx < 0.0 for c in recovering), "a recovery backs off first"
    assert bot.pose.x < wall_x - 0.5 * CFG.backoff_distance_m


def test_too_many_recoveries_fail_the_goal() -> None:
    cfg = replace(CFG, max_recoveries=2)
    path = (Pose2D(0.0, 0.0), Pose2D(2.0, 0.0))
    state = GuidanceState()
    new: tuple[Pose2D, ...] | None = path
    kinds: list[str] = []
    t = 0.0
    pinned = Pose2D(0.0, 0.0, 0.0)  # wheels spin, nothing moves
    while t < 60.0 and state.mode is not Mode.FAILED:
        state, out = step(state, GuidanceInputs(replace(pinned, t=t), new), cfg, t)
        new = None
        kinds += [e.kind for e in out.events]
        t += DT_S
    assert state.mode is Mode.FAILED
    assert kinds.count("stuck") == 2
    assert kinds[-1] == "failed"
    state, out = step(state, GuidanceInputs(replace(pinned, t=t)), cfg, t)
    assert out.cmd == Twist2D(t=t)


def test_new_path_to_same_goal_keeps_counters_new_goal_resets() -> None:
    path = (Pose2D(0.0, 0.0), Pose2D(3.0, 0.0))
    pose = Pose2D(0.0, 0.8, 0.0, 0.0)
    state, _ = step(GuidanceState(), GuidanceInputs(pose, path), CFG, 0.0)
    assert state.replan_requests == 1
    state, _ = step(state, GuidanceInputs(replace(pose, t=0.1), path), CFG, 0.1)
    assert state.replan_requests == 1
    other = (Pose2D(0.0, 0.8), Pose2D(0.0, 3.0))
    state, _ = step(state, GuidanceInputs(replace(pose, t=0.2), other), CFG, 0.2)
    assert state.replan_requests == 0


def test_mode_status_codes_match_guidance_status_t() -> None:
    from lcmtypes import guidance_status_t

    for name in ("IDLE", "FOLLOWING", "TURNING", "REACHED", "WAITING_POSE", "RECOVERING", "FAILED"):
        assert Mode[name].wire_state == getattr(guidance_status_t, name)
        assert Mode[name].wire_state.name == name
    assert Mode.ALIGNING.wire_state == guidance_status_t.TURNING


@pytest.mark.parametrize(
    "changes",
    [
        {"max_speed_m_s": 0.0},
        {"min_speed_m_s": 1.0},
        {"turn_exit_angle_rad": 1.0},
        {"lookahead_max_m": 0.01},
        {"stale_pose_timeout_s": -1.0},
        {"max_brake_m_s2": 0.0},
        {"new_path_turn_rad": 2.0},
        {"slow_heading_error_rad": 2.0},
    ],
)
def test_bad_config_is_refused(changes: dict[str, float]) -> None:
    with pytest.raises(ValueError, match=r"GuidanceConfig|turn_exit|heading_error_turn"):
        GuidanceConfig(**changes)  # type: ignore[arg-type]


def test_chamfered_corner_is_driven_through_close_to_the_path() -> None:
    # what the planner makes of a 90° maze corner: two 45° bends around a short diagonal
    path = [Pose2D(0.0, 0.0), Pose2D(1.0, 0.0), Pose2D(1.15, 0.15), Pose2D(1.15, 1.0, math.pi / 2)]
    run = drive(path, Pose2D(0.0, 0.0, 0.0))
    assert run.state.mode is Mode.REACHED
    assert Mode.TURNING not in run.modes, "45° bends are driven, not turned in place"
    moving = [c.vx for p, c in zip(run.poses, run.cmds, strict=True) if p.x > 0.9 and p.y < 0.3]
    assert min(moving) >= CFG.corner_speed_m_s - 1e-9, "no crawl at the bends"
    for p in run.poses:  # close to the polyline: inside the first leg, the diagonal or the last
        legs = (abs(p.y), abs(p.y - (p.x - 1.0)) / math.sqrt(2.0), abs(p.x - 1.15))
        assert min(legs) < 0.04  # well inside the C-space margin (inflation less radius)
    assert_limits(run)


def _switch_paths(angle_rad: float) -> tuple[float, Run]:
    """Drive +x at full speed, then get a new path from the robot's pose leaving at
    `angle_rad`: how far the robot runs wide of the new path (on the far side of its turn), m."""
    bot = Unicycle(Pose2D(0.0, 0.0, 0.0))
    run = Run()
    new: tuple[Pose2D, ...] | None = (Pose2D(0.0, 0.0), Pose2D(5.0, 0.0))
    start, wide, t = Pose2D(0.0, 0.0), 0.0, 0.0
    for i in range(200):
        if i == 40:  # 2 s: at full speed
            start = bot.pose
            end = Pose2D(start.x + 2.0 * math.cos(angle_rad), start.y + 2.0 * math.sin(angle_rad))
            new = (start, end)
        run.state, out = step(run.state, GuidanceInputs(bot.pose, new), CFG, t)
        new = None
        run.cmds.append(out.cmd)
        run.modes.append(run.state.mode)
        bot.advance(out.cmd, DT_S)
        t += DT_S
        if i >= 40:
            dx, dy = bot.pose.x - start.x, bot.pose.y - start.y
            wide = max(wide, dx * math.sin(angle_rad) - dy * math.cos(angle_rad))
    return wide, run


@pytest.mark.parametrize("angle_deg", [30.0, 50.0, 90.0, 135.0])
def test_a_new_path_at_an_angle_is_joined_without_running_wide(angle_deg: float) -> None:
    # a goal switch or a replan around a wall the map has just shown: the new path leaves the
    # robot's heading at an angle; the robot must not slide on along its old heading (pure
    # pursuit's arc at full speed ran 11 cm wide at 50°), well inside the C-space margin
    wide, run = _switch_paths(math.radians(angle_deg))
    assert run.cmds[39].vx == pytest.approx(CFG.max_speed_m_s)
    assert wide < 0.045
    assert Mode.TURNING in run.modes[40:]
    assert_limits(run)


def test_a_new_path_nearly_straight_ahead_is_driven_on_without_stopping() -> None:
    wide, run = _switch_paths(math.radians(10.0))
    assert Mode.TURNING not in run.modes
    assert min(c.vx for c in run.cmds[40:60]) > 0.5 * CFG.max_speed_m_s
    assert wide < 0.03


def test_a_wall_the_path_runs_through_stops_the_robot_short_of_it() -> None:
    # the maze contact: a path planned through unknown space runs into a wall the LIDAR sees
    # before the map shows it; the robot must stop short of it, only turn, and ask for a path
    wall = np.array([(1.0, y) for y in np.arange(-0.5, 0.5, 0.01)])
    path = [Pose2D(0.0, 0.0), Pose2D(2.0, 0.3)]
    run = drive(path, Pose2D(0.0, 0.0, 0.0), max_s=6.0, walls=wall)  # (stuck recovery at 7 s)
    radius = CFG.monitor.footprint_radius_m
    gaps = [1.0 - p.x - radius for p in run.poses]
    assert min(gaps) > CFG.monitor.min_clearance_m, "never touches"
    assert gaps[-1] < CFG.monitor.collision_margin_m + 0.02, "but gets close"
    assert all(c.vx == 0.0 for c in run.cmds[-20:]), "then stands, turning at most"
    assert any(e.kind == "replan" and "blocked" in e.reason for e in run.events)
    assert_limits(run)


def _jump_run(offset: Pose2D, new_path_after_s: float = 0.5) -> tuple[Run, int]:
    """Drive +x; at 2 s the pose estimate jumps by `offset` (a SLAM loop closure) and, for a
    replan, a path from the corrected pose comes `new_path_after_s` later. Returns the run
    (poses are the estimates) and the index of the jump."""
    bot = Unicycle(Pose2D(0.0, 0.0, 0.0))
    run = Run()
    new: tuple[Pose2D, ...] | None = (Pose2D(0.0, 0.0), Pose2D(3.0, 0.0))
    correction, t, jump_at, replanned = Pose2D(), 0.0, 40, False
    for i in range(400):
        if i == jump_at:
            correction = offset
        pose = replace(correction.compose(bot.pose), t=t)
        jumped = math.hypot(offset.x, offset.y) if i == jump_at else 0.0
        turned = abs(offset.theta) if i == jump_at else 0.0
        asked = any(e.kind == "replan" for e in run.events)
        if asked and not replanned and t >= jump_at * DT_S + new_path_after_s:
            new, replanned = (pose, Pose2D(3.0, 0.0)), True
        inputs = GuidanceInputs(pose, new, pose_jump_m=jumped, pose_jump_rad=turned)
        cmd = run.step(inputs, CFG, t)
        new = None
        if run.state.mode is Mode.REACHED:
            break
        bot.advance(cmd, DT_S)
        t += DT_S
    return run, jump_at


def test_a_large_pose_jump_stops_smoothly_replans_and_keeps_following() -> None:
    run, k = _jump_run(Pose2D(0.0, 0.6, 0.0))
    assert run.cmds[k - 1].vx == pytest.approx(CFG.max_speed_m_s)
    assert [e.kind for e in run.events] == ["replan", "reached"]
    assert "pose jumped 0.60 m" in run.events[0].reason
    stop = k + math.ceil(CFG.max_speed_m_s / CFG.max_brake_m_s2 / DT_S)
    assert run.cmds[stop].vx == 0.0, "braked to a stop at the braking limit"
    assert run.state.mode is Mode.REACHED
    assert final_errors(run, Pose2D(3.0, 0.0))[0] <= CFG.goal_tolerance_m
    assert_limits(run)  # no lurch: every step within the acceleration limits


def test_a_small_pose_correction_is_driven_through() -> None:
    run, k = _jump_run(Pose2D(0.0, 0.04, 0.0))
    assert run.state.mode is Mode.REACHED
    assert [e.kind for e in run.events] == ["reached"]
    assert min(c.vx for c in run.cmds[k : k + 20]) > 0.5 * CFG.max_speed_m_s
    assert_limits(run)


def test_a_medium_pose_jump_replans_without_stopping() -> None:
    run, k = _jump_run(Pose2D(-0.2, 0.0, 0.0))  # thrown back along the path
    assert [e.kind for e in run.events] == ["replan", "reached"]
    assert min(c.vx for c in run.cmds[k : k + 10]) > 0.5 * CFG.max_speed_m_s
    assert_limits(run)


def office_room() -> OccupancyGrid:
    """A 6 x 3 m room with a pillar in the middle (0.05 m cells)."""
    cells = np.full((60, 120), -127, dtype=np.int8)
    cells[0, :] = cells[-1, :] = cells[:, 0] = cells[:, -1] = 127
    cells[26:34, 56:64] = 127
    return OccupancyGrid(cells, 0.0, 0.0, 0.05, 0.0)


@dataclass
class LoopClosureDrive:
    """The tracker and the planner's session closed-loop, as their nodes wire them: the tracker
    steers on the SLAM pose carried forward by odometry (`server.guidance.localize`), a pose
    jump is the change of that correction, the planner replans on its own and on request."""

    planner: PlannerSession
    bot: Unicycle
    run: Run = field(default_factory=Run)
    odometry: OdometryHistory = field(default_factory=OdometryHistory)
    slam: Pose2D | None = None
    correction: Pose2D | None = None
    jump: tuple[float, float] = (0.0, 0.0)
    new_path: tuple[Pose2D, ...] | None = None
    plans: list[tuple[float, tuple[Pose2D, ...]]] = field(default_factory=list)
    true_poses: list[Pose2D] = field(default_factory=list)

    def take(self, out: PlannerOutput | None, t: float) -> None:
        if out is not None and out.path:
            self.new_path = tuple(out.path)
            self.plans.append((t, self.new_path))

    def on_slam(self, slam: Pose2D) -> None:
        self.slam = slam
        odom = self.odometry.at(slam.t)
        assert odom is not None
        correction = map_from_odom(slam, odom)
        if self.correction is not None:
            moved, turned = correction_change(self.correction, correction, self.odometry.poses[-1])
            self.jump = (max(self.jump[0], moved), max(self.jump[1], turned))
        self.correction = correction

    def step(self, t: float, map_error: Pose2D, goal: Pose2D) -> Twist2D:
        truth = replace(self.bot.pose, t=t)
        self.true_poses.append(truth)
        self.odometry = self.odometry.add(truth)  # odometry frame = the world's, no slip
        self.planner.on_odometry(truth, t)
        i = round(t / DT_S)
        if i % 3 == 0:  # SLAM at about 7 Hz: the world seen through its map error
            slam = replace(map_error.compose(truth), t=t)
            self.on_slam(slam)
            self.planner.on_slam_pose(slam, t)
        if i % 10 == 5:  # the map, twice a second
            self.take(self.planner.on_map(office_room(), t), t)
        assert self.slam is not None
        pose = fused_pose(self.slam, self.correction, self.odometry.poses[-1])
        inputs = GuidanceInputs(
            pose, self.new_path, pose_jump_m=self.jump[0], pose_jump_rad=self.jump[1]
        )
        self.new_path, self.jump = None, (0.0, 0.0)
        events = len(self.run.events)
        cmd = self.run.step(inputs, CFG, t)
        if any(e.kind == "replan" for e in self.run.events[events:]):
            self.take(self.planner.on_request(goal, t), t)
        return cmd


def test_a_loop_closure_jump_of_30_cm_and_10_degrees_is_replanned_without_a_lurch() -> None:
    # SLAM drifted 0.3 m to the left and 10° clockwise around where the robot is at 4 s; then
    # a loop closes and its pose jumps back to the truth while the robot follows its path
    centre = Pose2D(1.7, 1.0)
    drift = Pose2D(0.0, 0.3).compose(centre.compose(Pose2D(0.0, 0.0, math.radians(-10.0))))
    drift = drift.compose(centre.inverse())
    goal = Pose2D(5.0, 2.2, 0.0)
    drive = LoopClosureDrive(
        PlannerSession(cfg=PlannerConfig(inflation_radius_m=0.15)), Unicycle(Pose2D(0.6, 0.7, 0.3))
    )
    drive.planner.on_map(office_room(), 0.0)
    t, jump_s = 0.0, 4.0
    while t < 60.0 and drive.run.state.mode is not Mode.REACHED:
        cmd = drive.step(t, drift if t < jump_s else Pose2D(), goal)
        if t == 0.0:
            drive.take(drive.planner.on_request(goal, t), t)
        drive.bot.advance(cmd, DT_S)
        t = round(t + DT_S, 9)
    k = round(jump_s / DT_S)
    assert drive.planner.pose_jumps == 1 and drive.run.state.pose_jumps == 1
    replan = next(e for e in drive.run.events if e.kind == "replan")
    moved_m, turned_deg = (float(v) for v in re.findall(r"[\d.]+", replan.reason)[:2])
    assert 0.25 <= moved_m <= 0.4 and turned_deg == pytest.approx(10.0, abs=1.0)
    # a path from the corrected pose came (the planner replanned) and was followed to the goal
    after = [(at, path) for at, path in drive.plans if at >= jump_s]
    assert after, "no path from the corrected pose"
    at, path = after[0]
    start = drive.true_poses[round(at / DT_S)]
    assert math.hypot(path[0].x - start.x, path[0].y - start.y) < 0.05
    assert drive.run.state.mode is Mode.REACHED
    end = drive.true_poses[-1]
    assert math.hypot(end.x - goal.x, end.y - goal.y) <= CFG.goal_tolerance_m + 1e-9
    # no lurch: every command within the speed, acceleration and turn-rate limits, no reversing,
    # and no spin: from the jump to the goal the robot turns about 40° in all (its heading was
    # 27° off the goal's, the corrected path bends towards it)
    assert_limits(drive.run)
    assert min(c.vx for c in drive.run.cmds[k:]) >= 0.0
    assert sum(abs(c.wz) * DT_S for c in drive.run.cmds[k:]) < math.radians(60.0)


def test_the_same_path_sent_again_changes_nothing() -> None:
    # a planner that sends its path again (or a duplicate packet) must not make the robot stop
    # and re-join it
    path = (Pose2D(0.0, 0.0), Pose2D(1.0, 0.0), Pose2D(1.0, 1.0, math.pi / 2))
    run = drive(list(path), Pose2D(0.0, 0.0, 0.0), max_s=2.0)
    state = run.state
    again, _ = step(state, GuidanceInputs(run.poses[-1], path), CFG, 2.0)
    moved, _ = step(state, GuidanceInputs(run.poses[-1]), CFG, 2.0)
    assert again == moved
    done = drive(list(path), Pose2D(0.0, 0.0, 0.0))
    assert done.state.mode is Mode.REACHED
    after, out = step(done.state, GuidanceInputs(done.poses[-1], path), CFG, 60.0)
    assert after.mode is Mode.REACHED and not out.events, "a goal reached is not driven again"


def test_a_robot_pushing_against_a_wall_with_a_jittering_pose_is_stuck() -> None:
    """Wedged: the commands drive forward, the robot does not move, and the SLAM pose jitters
    by a few cm (more than `stuck_distance_m` now and then): it is stuck all the same, and
    turning while following (the arcs' turn part goes through) is no progress either."""
    path = (Pose2D(0.0, 0.0), Pose2D(2.0, 0.0))
    rng = np.random.default_rng(3)
    state = GuidanceState()
    new: tuple[Pose2D, ...] | None = path
    kinds: list[str] = []
    heading = 0.0
    t = 0.0
    while t < 12.0 and "stuck" not in kinds:
        jitter = rng.uniform(-0.03, 0.03, 2)
        pose = Pose2D(float(jitter[0]), float(jitter[1]), heading, t)
        state, out = step(state, GuidanceInputs(pose, new), CFG, t)
        new = None
        kinds += [e.kind for e in out.events]
        heading = wrap_angle(heading + out.cmd.wz * DT_S)  # it turns, it does not translate
        t += DT_S
    assert "stuck" in kinds
    assert t <= CFG.stuck_time_s + 1.0
    assert state.mode is Mode.RECOVERING


def test_a_wedged_robot_with_the_wall_behind_backs_off_forward() -> None:
    """The back-off goes forward when the LIDAR shows the way back blocked (a wall 1.5 cm
    behind the robot's edge) and the way ahead free."""
    path = (Pose2D(0.0, 0.0), Pose2D(0.0, 2.0))  # the path leaves at 90°: the robot turns
    behind = np.array([[-0.07, y] for y in np.linspace(-0.1, 0.1, 9)])  # a wall at its back
    state = GuidanceState()
    new: tuple[Pose2D, ...] | None = path
    cmds: list[tuple[Mode, Twist2D]] = []
    t = 0.0
    pinned = Pose2D(0.0, 0.0, 0.0)  # nothing moves: stuck
    while t < 8.0 and state.recoveries == 0:
        state, out = step(state, GuidanceInputs(replace(pinned, t=t), new, behind), CFG, t)
        new = None
        t += DT_S
    for _ in range(10):
        state, out = step(state, GuidanceInputs(replace(pinned, t=t), None, behind), CFG, t)
        cmds.append((state.mode, out.cmd))
        t += DT_S
    assert state.recoveries == 1
    recovering = [c for m, c in cmds if m is Mode.RECOVERING]
    assert recovering and all(c.vx >= 0.0 for c in recovering)
    assert any(c.vx > 0.0 for c in recovering)
