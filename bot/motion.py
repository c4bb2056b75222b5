"""Body velocity ↔ wheel speeds, and the seed's motion commands "forward d" and "turn θ".

Kinematics (wheel ground speeds forward-positive, b = track): v_L = vx − wz·b/2,
v_R = vx + wz·b/2, and back vx = (v_L + v_R)/2, wz = (v_R − v_L)/b.

A motion command runs to completion on the bot's own odometry. FORWARD d drives along the
heading it started with (heading and cross-track held), with a speed profile that brakes at
`decel` so as to stop at d; TURN θ turns by θ (any size, CCW positive) braking likewise. A command
is DONE once the remainder is within tolerance (defaults 5 cm and 1°, the seed's) and the robot
has come to rest; STOP, a velocity command or a new motion command ends it early (ABORTED).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from botlab.codes import MotionKind, MotionState
from botlab.messages import MotionCommand, MotionStatus
from botlab.types import Pose2D, wrap_angle

DEFAULT_DISTANCE_TOLERANCE_M = 0.05
DEFAULT_ANGLE_TOLERANCE_RAD = math.radians(1.0)


def body_to_wheels(vx_m_s: float, wz_rad_s: float, track_m: float) -> tuple[float, float]:
    """(left, right) wheel ground speeds, m/s, for a body velocity."""
    half = 0.5 * wz_rad_s * track_m
    return vx_m_s - half, vx_m_s + half


def wheels_to_body(left_m_s: float, right_m_s: float, track_m: float) -> tuple[float, float]:
    """(vx m/s, wz rad/s) for (left, right) wheel ground speeds."""
    return 0.5 * (left_m_s + right_m_s), (right_m_s - left_m_s) / track_m


@dataclass(frozen=True)
class MotionConfig:
    """Motion-command defaults and gains.

    Attributes:
        forward_speed_m_s: Cruise speed of FORWARD when the command gives 0, m/s.
        turn_speed_rad_s: Cruise rate of TURN when the command gives 0, rad/s.
        forward_accel_m_s2: Largest change of the commanded speed, m/s² (ramps up and down).
        turn_accel_rad_s2: Largest change of the commanded turn rate, rad/s².
        forward_decel_m_s2: Braking used to plan the stop, m/s².
        turn_decel_rad_s2: Braking used to plan the stop of a turn, rad/s².
        settle_fraction: Within this share of the tolerance the command stops driving.
        creep_distance_m: The last part of a FORWARD is driven at the slowest speed, m.
        creep_angle_rad: The last part of a TURN is turned at the slowest rate, rad.
        coast_time_s: Stop driving when the remainder is what the robot covers in this long at
            the current speed (it coasts on after the motors stop), s.
        min_forward_speed_m_s: Slowest approach speed (overcomes deadband), m/s.
        min_turn_speed_rad_s: Slowest approach rate, rad/s.
        heading_gain: Yaw rate per rad of heading error while driving forward, 1/s.
        cross_track_gain: Yaw rate per m of lateral offset per m/s of speed, rad/m².
        rest_speed_m_s: Below this body speed (and rest_rate_rad_s) the robot counts as at rest.
        rest_rate_rad_s: Yaw rate below which the robot counts as at rest, rad/s.
        timeout_s: A command not done after this long is aborted, s.
    """

    forward_speed_m_s: float = 0.25
    turn_speed_rad_s: float = 2.0
    forward_accel_m_s2: float = 0.8
    turn_accel_rad_s2: float = 10.0
    forward_decel_m_s2: float = 0.4
    turn_decel_rad_s2: float = 5.0
    settle_fraction: float = 0.2
    coast_time_s: float = 0.08
    creep_distance_m: float = 0.015
    creep_angle_rad: float = 0.05
    min_forward_speed_m_s: float = 0.04
    min_turn_speed_rad_s: float = 0.5
    heading_gain: float = 4.0
    cross_track_gain: float = 30.0
    rest_speed_m_s: float = 0.01
    rest_rate_rad_s: float = 0.05
    timeout_s: float = 60.0


def _toward(current: float, target: float, max_step: float) -> float:
    """`target`, or as near it as `max_step` allows from `current`; a stop is never delayed."""
    if target == 0.0:
        return 0.0
    return current + min(max_step, max(-max_step, target - current))


class MotionController:
    """Runs one motion command at a time on the odometry pose."""

    def __init__(self, config: MotionConfig | None = None) -> None:
        self.config = config or MotionConfig()
        self.command: MotionCommand | None = None
        self.state = MotionState.IDLE
        self._start = Pose2D()
        self._start_t = 0.0
        self._turned = 0.0
        self._last_theta = 0.0
        self._remaining = 0.0
        self._status_id = 0
        self._status_kind = MotionKind.STOP
        self._out = (0.0, 0.0)
        self._last_t: float | None = None

    @property
    def active(self) -> bool:
        return self.state == MotionState.ACTIVE

    def start(self, cmd: MotionCommand, pose: Pose2D, t_s: float) -> None:
        """Begin `cmd` from the odometry pose `pose` (a running command is aborted)."""
        self.abort()
        self._status_id, self._status_kind = cmd.id, cmd.kind
        if cmd.kind == MotionKind.STOP:
            self.command = None
            self.state = MotionState.DONE
            self._remaining = 0.0
            return
        self.command = cmd
        self.state = MotionState.ACTIVE
        self._start, self._start_t = pose, t_s
        self._turned, self._last_theta = 0.0, pose.theta
        self._remaining = cmd.amount
        self._out, self._last_t = (0.0, 0.0), t_s

    def abort(self) -> None:
        """End the running command early."""
        if self.state == MotionState.ACTIVE:
            self.state = MotionState.ABORTED
        self.command = None

    def tolerance(self) -> float:
        cmd = self.command
        if cmd is None:
            return 0.0
        if cmd.tolerance > 0:
            return cmd.tolerance
        if cmd.kind == MotionKind.FORWARD:
            return DEFAULT_DISTANCE_TOLERANCE_M
        return DEFAULT_ANGLE_TOLERANCE_RAD

    def update(
        self, pose: Pose2D, vx_m_s: float, wz_rad_s: float, t_s: float
    ) -> tuple[float, float]:
        """Body velocity (vx m/s, wz rad/s) for this tick, from the odometry pose and velocity."""
        cmd = self.command
        if cmd is None or self.state != MotionState.ACTIVE:
            return 0.0, 0.0
        if t_s - self._start_t > self.config.timeout_s:
            self.abort()
            return 0.0, 0.0
        if cmd.kind == MotionKind.FORWARD:
            vx, wz = self._forward(cmd, pose)
        else:
            vx, wz = self._turn(cmd, pose)
        cfg = self.config
        tol = self.tolerance()
        rem = abs(self._remaining)
        at_rest = abs(vx_m_s) < cfg.rest_speed_m_s and abs(wz_rad_s) < cfg.rest_rate_rad_s
        if rem <= tol and at_rest:
            self.state = MotionState.DONE
            self.command = None
            self._out = (0.0, 0.0)
            return 0.0, 0.0
        # Stop driving a little early: the robot coasts on for about coast_time_s.
        moving = abs(vx_m_s) if cmd.kind == MotionKind.FORWARD else abs(wz_rad_s)
        if rem <= max(cfg.settle_fraction * tol, moving * cfg.coast_time_s):
            vx, wz = 0.0, 0.0
        dt = max(0.0, t_s - (self._last_t if self._last_t is not None else t_s))
        self._last_t = t_s
        vx = _toward(self._out[0], vx, cfg.forward_accel_m_s2 * dt)
        wz = _toward(self._out[1], wz, cfg.turn_accel_rad_s2 * dt)
        self._out = (vx, wz)
        return vx, wz

    def _forward(self, cmd: MotionCommand, pose: Pose2D) -> tuple[float, float]:
        cfg = self.config
        c, s = math.cos(self._start.theta), math.sin(self._start.theta)
        dx, dy = pose.x - self._start.x, pose.y - self._start.y
        along = c * dx + s * dy
        lateral = -s * dx + c * dy
        self._remaining = cmd.amount - along
        cruise = cmd.speed if cmd.speed > 0 else cfg.forward_speed_m_s
        braking = max(0.0, abs(self._remaining) - cfg.creep_distance_m)
        speed = min(cruise, math.sqrt(2 * cfg.forward_decel_m_s2 * braking))
        vx = math.copysign(max(speed, cfg.min_forward_speed_m_s), self._remaining)
        heading_error = wrap_angle(self._start.theta - pose.theta)
        wz = cfg.heading_gain * heading_error - cfg.cross_track_gain * lateral * vx
        return vx, wz

    def _turn(self, cmd: MotionCommand, pose: Pose2D) -> tuple[float, float]:
        cfg = self.config
        self._turned += wrap_angle(pose.theta - self._last_theta)
        self._last_theta = pose.theta
        self._remaining = cmd.amount - self._turned
        cruise = cmd.speed if cmd.speed > 0 else cfg.turn_speed_rad_s
        braking = max(0.0, abs(self._remaining) - cfg.creep_angle_rad)
        rate = min(cruise, math.sqrt(2 * cfg.turn_decel_rad_s2 * braking))
        return 0.0, math.copysign(max(rate, cfg.min_turn_speed_rad_s), self._remaining)

    def status(self, t_s: float) -> MotionStatus:
        """A `MotionStatus` for MOTION_STATUS."""
        cmd = self.command
        total = abs(cmd.amount) if cmd is not None else 0.0
        remaining = self._remaining if self.state != MotionState.DONE else 0.0
        if self.state == MotionState.DONE:
            progress = 1.0
        elif total > 0:
            progress = min(1.0, max(0.0, 1.0 - abs(remaining) / total))
        else:
            progress = 0.0
        return MotionStatus(
            t_s, self._status_id, self._status_kind, self.state, progress, remaining
        )
