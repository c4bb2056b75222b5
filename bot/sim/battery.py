"""The simulated battery (3S Li-ion, as the MBot's) behind MBOT_ANALOG_IN.

A simple model, not a cell model: the resting voltage falls slowly with time (the Pi and the
LIDAR draw all the while) and faster with motor effort (the mean |duty| of the two wheels); under
load the terminal voltage sags a little more (internal resistance), and each reading has white
noise drawn from the sim's seed. The analog inputs AIN 0-2 are unconnected (about 0 V).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from botlab.messages import AnalogReading


@dataclass(frozen=True)
class BatteryConfig:
    """The simulated pack.

    Attributes:
        start_v: Resting voltage at the start, V (12.6 V is a full 3S pack, 9.0 V empty).
        floor_v: The resting voltage never falls below this, V (a pack run flat).
        idle_drain_v_per_s: Resting-voltage fall with the motors off, V/s (about 3.5 h from
            12.3 V to the 10.5 V warning).
        effort_drain_v_per_s: Extra fall at full duty on both wheels, V/s (scaled by effort).
        load_sag_v: Terminal-voltage sag at full duty on both wheels, V (gone when they stop).
        noise_v: White noise of one reading, V (standard deviation).
        analog_rate_hz: MBOT_ANALOG_IN readings per second (the MBot sends one every loop tick;
            the fake bot fewer).
    """

    start_v: float = 12.3
    floor_v: float = 8.4
    idle_drain_v_per_s: float = 1.4e-4
    effort_drain_v_per_s: float = 4e-4
    load_sag_v: float = 0.35
    noise_v: float = 0.015
    analog_rate_hz: float = 10.0

    def __post_init__(self) -> None:
        if not 0 < self.start_v < 100 or not 0 <= self.floor_v <= self.start_v:
            raise ValueError(f"battery start_v {self.start_v} V / floor_v {self.floor_v} V")
        if not self.analog_rate_hz > 0:
            raise ValueError(f"analog_rate_hz {self.analog_rate_hz} must be > 0")


class BatteryModel:
    """The pack's voltage; `drain` it every control tick, `read` it when a reading is due."""

    def __init__(self, config: BatteryConfig, rng: np.random.Generator) -> None:
        self.config = config
        self._rng = rng
        self.resting_v = config.start_v
        self._effort = 0.0

    def drain(self, dt_s: float, duty: tuple[float, float]) -> None:
        """Run the pack for `dt_s` at these (left, right) duties."""
        c = self.config
        self._effort = min(1.0, 0.5 * (abs(duty[0]) + abs(duty[1])))
        fall = (c.idle_drain_v_per_s + c.effort_drain_v_per_s * self._effort) * dt_s
        self.resting_v = max(c.floor_v, self.resting_v - fall)

    @property
    def terminal_v(self) -> float:
        """The voltage at the terminals now, V (resting, less the load sag), without noise."""
        return self.resting_v - self.config.load_sag_v * self._effort

    def read(self, t_s: float) -> AnalogReading:
        """One MBOT_ANALOG_IN reading at `t_s`: AIN 0-2 about 0 V, the battery in slot 3."""
        noise = self.config.noise_v * self._rng.standard_normal(4)
        ain = tuple(abs(float(n)) for n in noise[:3])
        return AnalogReading(t_s, (ain[0], ain[1], ain[2], self.terminal_v + float(noise[3])))
