"""Differential-drive physics of the simulated MaeBot: motors, traction, walls.

Model, per wheel (index 0 left, 1 right; speeds forward-positive):
- Motor: the duty u in [-1, 1] passes a deadband d (|u| ≤ d gives no torque; above it the
  effective command is sign(u)(|u| − d)/(1 − d)), and the wheel's spin speed ω follows a first-order
  lag toward gain · u_eff with time constant τ. Gain, deadband and τ differ left from right.
- Traction: the ground speed of the wheel's contact point follows the rim speed ω·r, but can
  change by at most `traction_accel_m_s2` per second; when the rim speed asks for more, the wheel
  slips (it turns on the spot, the encoder counts, the robot does not follow).
- Body: v = (v_L + v_R)/2, ω = (v_R − v_L)/track, integrated exactly along the arc. The true wheel
  diameters and track differ from the nominal ones (so calibration has something to find).
- Walls: the footprint is a disc. A step that would bring it closer to a solid cell than its
  radius (and not farther than before) is refused: the body stops translating (it may still
  turn on the spot), both contacts lose their ground speed, and a collision is counted once per
  contact. Steps are a few mm, far less than a wall is thick, so the robot never passes through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import ndimage

from bot.world import World
from botlab.types import Pose2D, wrap_angle

CONTACT_RELEASE_M = 0.01
"""A contact ends once the footprint is this far clear of the wall (so one push counts once), m."""


@dataclass(frozen=True)
class PlantConfig:
    """True (hidden) parameters of the simulated robot.

    Attributes:
        wheel_diameter_left_m: True left wheel diameter, m (nominal 0.032).
        wheel_diameter_right_m: True right wheel diameter, m.
        track_m: True wheel separation, m (nominal 0.080).
        motor_gain_left_rad_s: Left wheel spin speed at full duty, rad/s.
        motor_gain_right_rad_s: Right wheel spin speed at full duty, rad/s.
        motor_tau_left_s: Left motor time constant, s.
        motor_tau_right_s: Right motor time constant, s.
        deadband_left: Left duty below which the motor does not turn.
        deadband_right: Right duty below which the motor does not turn.
        traction_accel_m_s2: Largest change of a contact's ground speed per second, m/s²;
            commanded accelerations beyond it slip.
        footprint_radius_m: Radius of the disc that collides with walls, m.
    """

    wheel_diameter_left_m: float = 0.03212
    wheel_diameter_right_m: float = 0.03192
    track_m: float = 0.0825
    motor_gain_left_rad_s: float = 40.0
    motor_gain_right_rad_s: float = 36.0
    motor_tau_left_s: float = 0.08
    motor_tau_right_s: float = 0.11
    deadband_left: float = 0.06
    deadband_right: float = 0.09
    traction_accel_m_s2: float = 3.0
    footprint_radius_m: float = 0.055


def clearance_map(world: World) -> npt.NDArray[np.float64]:
    """(H, W) distance from each cell centre to the nearest solid cell's edge, m.

    Everything outside the grid counts as solid.
    """
    padded = np.pad(world.occupied, 1, constant_values=True)
    dist_cells = ndimage.distance_transform_edt(~padded)[1:-1, 1:-1]
    result: npt.NDArray[np.float64] = np.maximum(dist_cells - 0.5, 0.0) * world.resolution_m
    return result


def _deadband(duty: float, deadband: float) -> float:
    duty = min(1.0, max(-1.0, duty))
    if abs(duty) <= deadband:
        return 0.0
    return math.copysign((abs(duty) - deadband) / (1.0 - deadband), duty)


class DiffDrivePlant:
    """The robot's true state, advanced by `step(dt, duty_left, duty_right)`.

    Attributes:
        pose: True pose (world frame).
        spin_rad_s: [left, right] wheel spin speeds, rad/s, forward positive.
        wheel_angle_rad: [left, right] cumulative wheel angles, rad, forward positive.
        ground_m_s: [left, right] ground speed of the contacts, m/s.
        body_v_m_s: True forward speed, m/s.
        body_w_rad_s: True yaw rate, rad/s.
        collisions: Contacts with walls so far.
        in_contact: True while the robot pushes against a wall.
    """

    def __init__(self, world: World, config: PlantConfig, start: Pose2D) -> None:
        self.world = world
        self.config = config
        self._clearance = clearance_map(world)
        self.pose = Pose2D(start.x, start.y, wrap_angle(start.theta), start.t)
        self._theta_unwrapped = start.theta
        self.spin_rad_s = [0.0, 0.0]
        self.wheel_angle_rad = [0.0, 0.0]
        self.ground_m_s = [0.0, 0.0]
        self.body_v_m_s = 0.0
        self.body_w_rad_s = 0.0
        self.collisions = 0
        self.in_contact = False
        c = config
        self._radius = (c.wheel_diameter_left_m / 2, c.wheel_diameter_right_m / 2)
        self._gain = (c.motor_gain_left_rad_s, c.motor_gain_right_rad_s)
        self._tau = (c.motor_tau_left_s, c.motor_tau_right_s)
        self._deadband = (c.deadband_left, c.deadband_right)

    @property
    def theta_unwrapped_rad(self) -> float:
        """True heading without wrapping, rad (continuous through ±π)."""
        return self._theta_unwrapped

    def clearance_at(self, x_m: float, y_m: float) -> float:
        """Distance from (x, y) to the nearest solid cell, m (0 outside the map)."""
        row, col = self.world.cell_of(x_m, y_m)
        if not (0 <= row < self.world.height and 0 <= col < self.world.width):
            return 0.0
        return float(self._clearance[row, col])

    def teleport(self, pose: Pose2D) -> None:
        """Put the robot at `pose`, at rest (for tests and resets)."""
        self.pose = Pose2D(pose.x, pose.y, wrap_angle(pose.theta), self.pose.t)
        self._theta_unwrapped = pose.theta
        self.spin_rad_s = [0.0, 0.0]
        self.ground_m_s = [0.0, 0.0]
        self.body_v_m_s = self.body_w_rad_s = 0.0

    def step(self, dt_s: float, duty_left: float, duty_right: float, t_s: float) -> None:
        """Advance by dt_s under the given duties; `t_s` stamps the new pose."""
        max_dv = self.config.traction_accel_m_s2 * dt_s
        for i, duty in enumerate((duty_left, duty_right)):
            target = self._gain[i] * _deadband(duty, self._deadband[i])
            alpha = 1.0 - math.exp(-dt_s / self._tau[i])
            self.spin_rad_s[i] += (target - self.spin_rad_s[i]) * alpha
            self.wheel_angle_rad[i] += self.spin_rad_s[i] * dt_s
            rim = self.spin_rad_s[i] * self._radius[i]
            change = min(max_dv, max(-max_dv, rim - self.ground_m_s[i]))
            self.ground_m_s[i] += change
        v = 0.5 * (self.ground_m_s[0] + self.ground_m_s[1])
        w = (self.ground_m_s[1] - self.ground_m_s[0]) / self.config.track_m
        self._move(v, w, dt_s, t_s)

    def _move(self, v: float, w: float, dt_s: float, t_s: float) -> None:
        x, y, th = self.pose.x, self.pose.y, self._theta_unwrapped
        dth = w * dt_s
        if abs(dth) > 1e-9:
            nx = x + v / w * (math.sin(th + dth) - math.sin(th))
            ny = y - v / w * (math.cos(th + dth) - math.cos(th))
        else:
            nx = x + v * dt_s * math.cos(th + dth / 2)
            ny = y + v * dt_s * math.sin(th + dth / 2)
        radius = self.config.footprint_radius_m
        new_clear = self.clearance_at(nx, ny)
        if new_clear < radius and new_clear <= self.clearance_at(x, y) and (nx, ny) != (x, y):
            if not self.in_contact:
                self.collisions += 1
            self.in_contact = True
            nx, ny = x, y
            mean = 0.5 * (self.ground_m_s[0] + self.ground_m_s[1])
            self.ground_m_s = [g - mean for g in self.ground_m_s]
            v = 0.0
        elif new_clear >= radius + CONTACT_RELEASE_M:
            self.in_contact = False
        self._theta_unwrapped = th + dth
        self.pose = Pose2D(nx, ny, wrap_angle(th + dth), t_s)
        self.body_v_m_s = v
        self.body_w_rad_s = w
