"""The z gyro (and a plausible accelerometer) of the simulated bot.

The gyro reports the true yaw rate averaged over the sample period (as a low-pass-filtered MEMS
gyro does) plus a bias, a slow random-walk drift of the bias, and white noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from botlab.messages import ImuReading
from botlab.types import wrap_angle

GRAVITY_M_S2 = 9.80665


@dataclass(frozen=True)
class ImuConfig:
    """Gyro and accelerometer errors.

    Attributes:
        gyro_bias_rad_s: Mean initial z-gyro bias, rad/s.
        gyro_bias_spread_rad_s: Standard deviation of the initial bias around the mean (drawn
            from the seed), rad/s.
        gyro_bias_walk_rad_s_per_sqrt_s: Bias random walk, rad/s per √s.
        gyro_noise_rad_s: White noise of one sample, rad/s (standard deviation).
        accel_noise_m_s2: White noise of one accelerometer sample, m/s².
    """

    gyro_bias_rad_s: float = 0.012
    gyro_bias_spread_rad_s: float = 0.004
    gyro_bias_walk_rad_s_per_sqrt_s: float = 2e-4
    gyro_noise_rad_s: float = 0.004
    accel_noise_m_s2: float = 0.05


class ImuModel:
    """Accumulates the true motion between samples and produces `ImuReading`s."""

    def __init__(self, config: ImuConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self.bias_rad_s = config.gyro_bias_rad_s + config.gyro_bias_spread_rad_s * float(
            rng.standard_normal()
        )
        self._sum_w = 0.0
        self._sum_dt = 0.0
        self._v_start: float | None = None
        self._v_last = 0.0
        self._w_last = 0.0
        self._yaw = 0.0

    def observe(self, dt_s: float, body_v_m_s: float, body_w_rad_s: float) -> None:
        """Feed one physics step of true motion."""
        if self._v_start is None:
            self._v_start = body_v_m_s
        self._sum_w += body_w_rad_s * dt_s
        self._sum_dt += dt_s
        self._v_last, self._w_last = body_v_m_s, body_w_rad_s
        walk = self.config.gyro_bias_walk_rad_s_per_sqrt_s * math.sqrt(dt_s)
        self.bias_rad_s += walk * float(self._rng.standard_normal())

    def read(self, t_s: float) -> ImuReading:
        """The sample over the steps observed since the previous read."""
        cfg = self.config
        mean_w = self._sum_w / self._sum_dt if self._sum_dt > 0 else self._w_last
        gyro = mean_w + self.bias_rad_s + cfg.gyro_noise_rad_s * float(self._rng.standard_normal())
        self._yaw = wrap_angle(self._yaw + gyro * self._sum_dt)
        v0 = self._v_last if self._v_start is None else self._v_start
        ax = (self._v_last - v0) / self._sum_dt if self._sum_dt > 0 else 0.0
        ay = self._v_last * self._w_last
        noise = cfg.accel_noise_m_s2 * self._rng.standard_normal(3)
        accel = (ax + float(noise[0]), ay + float(noise[1]), GRAVITY_M_S2 + float(noise[2]))
        self._sum_w = self._sum_dt = 0.0
        self._v_start = None
        return ImuReading.planar(t_s, gyro, accel, self._yaw)
