"""The simulated RPLIDAR A1: one `LidarScan` per revolution, in the MBot `lidar_t` convention.

The head spins clockwise (seen from above) at `scan_rate_hz`, taking `beams` samples a turn at
equal sensor angles α = i·2π/beams, i = 0 … beams − 1, each at its own time across the turn. Each
beam is cast from the robot's true pose at its own time, so a scan taken while the robot moves is
skewed by that motion, as a real one is.

Stored as the MBot driver stores it: theta = 2π − α, sorted ascending, so `thetas_rad` is
CCW from straight ahead in (0, 2π] (α = 0 becomes 2π). `times_s` are the true beam times; because
the sweep is clockwise they fall as theta rises (the MBot driver's made-up linear fill rises).
`t` is the end of the revolution. No return (beyond max range, under min range, or a dropout) is
reported as range 0, with intensity 0.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from bot.sim.raycast import cast_rays
from bot.world import World
from botlab.types import LidarScan

FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True)
class LidarConfig:
    """RPLIDAR A1 model.

    Attributes:
        scan_rate_hz: Revolutions per second.
        beams: Samples per revolution.
        min_range_m: Closer returns are reported as 0.
        max_range_m: Farther returns are reported as 0.
        range_noise_m: Constant part of the range noise (standard deviation), m.
        range_noise_fraction: Range-proportional part of the noise (standard deviation / range).
        dropout_probability: Chance that a beam in range returns nothing.
        mount_x_m: Sensor position ahead of the robot's centre, m.
        mount_y_m: Sensor position left of the robot's centre, m.
        range_quantum_m: Reported ranges are multiples of this (the A1's dist_mm_q2 is 0.25 mm).
        intensity: Intensity of a good return (the driver's quality >> 2).
    """

    scan_rate_hz: float = 8.0
    beams: int = 360
    min_range_m: float = 0.15
    max_range_m: float = 6.0
    range_noise_m: float = 0.004
    range_noise_fraction: float = 0.004
    dropout_probability: float = 0.02
    mount_x_m: float = 0.0
    mount_y_m: float = 0.0
    range_quantum_m: float = 0.00025
    intensity: float = 47.0


class LidarModel:
    """Records the true trajectory during a turn and casts the turn's beams when it ends."""

    def __init__(
        self, world: World, config: LidarConfig, rng: np.random.Generator, t0_s: float
    ) -> None:
        self.world = world
        self.config = config
        self.enabled = True
        self._rng = rng
        self._solid = np.ascontiguousarray(world.occupied, dtype=np.uint8)
        self.period_s = 1.0 / config.scan_rate_hz
        self._turn_start = t0_s
        self._hist_t: list[float] = []
        self._hist_x: list[float] = []
        self._hist_y: list[float] = []
        self._hist_th: list[float] = []
        # Sensor angle α_i for i in time order, and the ascending-theta order of the beams.
        alpha = np.arange(config.beams) * (math.tau / config.beams)
        theta = math.tau - alpha
        self._order = np.argsort(theta, kind="stable")
        self._thetas: FloatArray = theta[self._order].astype(np.float64)
        self._beam_phase = (np.arange(config.beams) + 0.5) / config.beams

    def warm_up(self) -> None:
        """Compile (or load from cache) the ray caster now rather than at the first scan."""
        w = self.world
        one = np.zeros(1)
        cast_rays(self._solid, w.origin_x_m, w.origin_y_m, w.resolution_m, one, one, one, 1.0)

    def observe(self, t_s: float, x_m: float, y_m: float, theta_unwrapped_rad: float) -> bool:
        """Record the true pose at t_s; True when a revolution has ended (call `scan()`)."""
        self._hist_t.append(t_s)
        self._hist_x.append(x_m)
        self._hist_y.append(y_m)
        self._hist_th.append(theta_unwrapped_rad)
        return t_s >= self._turn_start + self.period_s - 1e-9

    def scan(self) -> LidarScan | None:
        """The revolution that just ended (None if disabled); starts the next one."""
        t_start, t_end = self._turn_start, self._turn_start + self.period_s
        ts = np.asarray(self._hist_t)
        xs, ys, ths = (np.asarray(h) for h in (self._hist_x, self._hist_y, self._hist_th))
        keep = -1
        self._hist_t, self._hist_x = self._hist_t[keep:], self._hist_x[keep:]
        self._hist_y, self._hist_th = self._hist_y[keep:], self._hist_th[keep:]
        self._turn_start = t_end
        if not self.enabled:
            return None
        beam_t = t_start + self._beam_phase * self.period_s
        bx = np.interp(beam_t, ts, xs)
        by = np.interp(beam_t, ts, ys)
        bth = np.interp(beam_t, ts, ths)
        return self._make_scan(t_end, beam_t, bx, by, bth)

    def _make_scan(
        self, t_end: float, beam_t: FloatArray, bx: FloatArray, by: FloatArray, bth: FloatArray
    ) -> LidarScan:
        cfg = self.config
        cos_t, sin_t = np.cos(bth), np.sin(bth)
        sx = bx + cfg.mount_x_m * cos_t - cfg.mount_y_m * sin_t
        sy = by + cfg.mount_x_m * sin_t + cfg.mount_y_m * cos_t
        theta_time_order = math.tau - np.arange(cfg.beams) * (math.tau / cfg.beams)
        w = self.world
        true_r = cast_rays(
            self._solid,
            w.origin_x_m,
            w.origin_y_m,
            w.resolution_m,
            sx,
            sy,
            bth + theta_time_order,
            cfg.max_range_m + 0.5,
        )
        sigma = cfg.range_noise_m + cfg.range_noise_fraction * np.minimum(true_r, cfg.max_range_m)
        noisy = true_r + sigma * self._rng.standard_normal(cfg.beams)
        noisy = np.round(noisy / cfg.range_quantum_m) * cfg.range_quantum_m
        dropped = self._rng.random(cfg.beams) < cfg.dropout_probability
        bad = dropped | ~np.isfinite(noisy) | (noisy < cfg.min_range_m) | (noisy > cfg.max_range_m)
        ranges = np.where(bad, 0.0, noisy)
        intensities = np.where(bad, 0.0, cfg.intensity)
        o = self._order
        return LidarScan(
            t=t_end,
            ranges_m=ranges[o],
            thetas_rad=self._thetas.copy(),
            times_s=beam_t[o],
            intensities=intensities[o],
        )
