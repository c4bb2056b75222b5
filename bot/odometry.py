"""Wheel odometry and gyrodometry of the MaeBot (the seed's formulas), with gyro-bias estimation.

Per update, with forward wheel distances from the encoder counts:
    ΔD_L = c_L · n_L · πd/N,  ΔD_R = c_R · n_R · πd/N,
    ΔD = (ΔD_L + ΔD_R)/2,  Δθ_wheel = (ΔD_R − ΔD_L)/b,
    Δθ_gyro = (ω_gyro − bias) · Δt,
    Δθ = Δθ_gyro if gyrodometry and |Δθ_wheel − Δθ_gyro| > threshold else Δθ_wheel,
    x += ΔD·cos(θ + Δθ/2),  y += ΔD·sin(θ + Δθ/2),  θ += Δθ.
(The half-step heading makes the seed's x += ΔD·cos θ exact for constant-curvature steps.)

Gyro bias (what the seed's team missed): once both wheels have shown no count for
`still_time_s`, the gyro samples of that still period are averaged. The first still period sets
the estimate; later ones blend their running mean into the previous estimate with a weight that
grows to 1 over `bias_window_s` of stillness (so the slow drift is tracked). The estimate is
removed from the gyro before gyrodometry compares it with the wheels.

Counts are raw and mirror-mounted: `right_forward_sign = −1` turns the right count into forward
distance.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from botlab.messages import EncoderReading, OdometryStatus
from botlab.types import Pose2D, wrap_angle

MIN_FACTOR = 0.5
"""Smallest wheel calibration factor accepted (UMBmark factors are within a few per cent of 1)."""
MAX_FACTOR = 2.0
"""Largest wheel calibration factor accepted."""


@dataclass(frozen=True)
class OdometryConfig:
    """Geometry, calibration and gyrodometry settings.

    Attributes:
        wheel_diameter_m: Nominal wheel diameter, m.
        ticks_per_wheel_rev: Encoder counts per wheel turn (16 × 30 on the MaeBot).
        left_forward_sign: Sign that turns a raw left count into forward motion.
        right_forward_sign: Sign that turns a raw right count into forward motion.
        c_left: Left calibration factor (multiplies the left distance).
        c_right: Right calibration factor.
        track_m: Wheel separation used, m (nominal 0.080 until calibrated).
        gyrodometry: Take the gyro's heading change when wheels and gyro disagree.
        gyro_threshold_rad: Disagreement per update above which the gyro wins, rad.
        still_time_s: Time without counts before still samples feed the bias estimate, s.
        bias_window_s: Still time over which a new still period fully replaces the estimate, s.
    """

    wheel_diameter_m: float = 0.032
    ticks_per_wheel_rev: int = 480
    left_forward_sign: int = 1
    right_forward_sign: int = -1
    c_left: float = 1.0
    c_right: float = 1.0
    track_m: float = 0.080
    gyrodometry: bool = True
    gyro_threshold_rad: float = 0.01
    still_time_s: float = 0.3
    bias_window_s: float = 2.0

    def __post_init__(self) -> None:
        """Refuse settings no robot has (ValueError): a calibration factor of 3e38 would
        overflow the pose on the next motion."""
        limits = {
            "wheel_diameter_m": (1e-3, 1.0),
            "c_left": (MIN_FACTOR, MAX_FACTOR),
            "c_right": (MIN_FACTOR, MAX_FACTOR),
            "track_m": (0.01, 2.0),
            "gyro_threshold_rad": (0.0, 1.0),
            "still_time_s": (0.0, 60.0),
            "bias_window_s": (1e-3, 3600.0),
        }
        for name, (low, high) in limits.items():
            value = getattr(self, name)
            if not (math.isfinite(value) and low <= value <= high):
                raise ValueError(f"odometry {name} = {value!r} is outside [{low}, {high}]")
        if self.ticks_per_wheel_rev < 1:
            raise ValueError(f"ticks_per_wheel_rev = {self.ticks_per_wheel_rev} must be >= 1")

    @property
    def metres_per_tick(self) -> float:
        return math.pi * self.wheel_diameter_m / self.ticks_per_wheel_rev


@dataclass(frozen=True)
class OdometryStep:
    """What one update found.

    Attributes:
        pose: Pose after the update.
        d_left_m: Forward distance of the left wheel, m (calibrated).
        d_right_m: Forward distance of the right wheel, m (calibrated).
        dtheta_wheel_rad: Heading change from the wheels, rad.
        dtheta_gyro_rad: Heading change from the bias-corrected gyro, rad.
        gyro_used: The gyro's heading change was taken.
    """

    pose: Pose2D
    d_left_m: float
    d_right_m: float
    dtheta_wheel_rad: float
    dtheta_gyro_rad: float
    gyro_used: bool


class Odometry:
    """Dead reckoning from encoder readings and the z gyro."""

    def __init__(self, config: OdometryConfig | None = None, pose: Pose2D | None = None) -> None:
        self.config = config or OdometryConfig()
        self.pose = pose or Pose2D()
        self._theta = self.pose.theta
        self.gyro_bias_rad_s = 0.0
        self.bias_calibrated = False
        self.gyro_used = False
        self.gyro_switch_count = 0
        self._still_s = 0.0
        self._still_sum = 0.0
        self._still_n_s = 0.0
        self._bias_before = 0.0
        self._blend = False

    def reset(self, pose: Pose2D) -> None:
        """Put the estimate at `pose` (bias estimate kept)."""
        self.pose = pose
        self._theta = pose.theta

    def configure(self, **changes: float | bool) -> None:
        """Change settings (`OdometryConfig` field names), e.g. `configure(c_left=1.01)`;
        ValueError (and nothing changed) for a value out of range."""
        self.config = replace(self.config, **changes)  # type: ignore[arg-type]

    def update(self, enc: EncoderReading, gyro_z_rad_s: float) -> OdometryStep:
        """Fold in one encoder reading and the gyro rate over the same interval."""
        cfg = self.config
        m = cfg.metres_per_tick
        d_left = cfg.c_left * cfg.left_forward_sign * enc.delta_left * m
        d_right = cfg.c_right * cfg.right_forward_sign * enc.delta_right * m
        dt = enc.dt_s
        self._track_bias(enc.delta_left == 0 and enc.delta_right == 0, gyro_z_rad_s, dt)
        d_center = 0.5 * (d_left + d_right)
        dtheta_wheel = (d_right - d_left) / cfg.track_m
        dtheta_gyro = (gyro_z_rad_s - self.gyro_bias_rad_s) * dt
        self.gyro_used = (
            cfg.gyrodometry and abs(dtheta_wheel - dtheta_gyro) > cfg.gyro_threshold_rad
        )
        dtheta = dtheta_gyro if self.gyro_used else dtheta_wheel
        self.gyro_switch_count += int(self.gyro_used)
        mid = self._theta + 0.5 * dtheta
        x = self.pose.x + d_center * math.cos(mid)
        y = self.pose.y + d_center * math.sin(mid)
        self._theta += dtheta
        self.pose = Pose2D(x, y, wrap_angle(self._theta), enc.t)
        return OdometryStep(self.pose, d_left, d_right, dtheta_wheel, dtheta_gyro, self.gyro_used)

    def _track_bias(self, still: bool, gyro_z_rad_s: float, dt_s: float) -> None:
        if not still or dt_s <= 0:
            self._still_s = self._still_sum = self._still_n_s = 0.0
            return
        self._still_s += dt_s
        if self._still_s <= self.config.still_time_s:
            return
        if self._still_n_s == 0.0:
            self._blend = self.bias_calibrated
            self._bias_before = self.gyro_bias_rad_s
        self._still_sum += gyro_z_rad_s * dt_s
        self._still_n_s += dt_s
        weight = min(1.0, self._still_n_s / self.config.bias_window_s) if self._blend else 1.0
        mean = self._still_sum / self._still_n_s
        self.gyro_bias_rad_s = (1.0 - weight) * self._bias_before + weight * mean
        self.bias_calibrated = True

    def status(self, t_s: float) -> OdometryStatus:
        """An `OdometryStatus` for ODOMETRY_STATUS."""
        cfg = self.config
        return OdometryStatus(
            t_s,
            cfg.gyrodometry,
            self.gyro_used,
            self.gyro_switch_count,
            self.gyro_bias_rad_s,
            self.bias_calibrated,
            cfg.c_left,
            cfg.c_right,
            cfg.track_m,
            cfg.gyro_threshold_rad,
        )
