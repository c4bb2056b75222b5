"""Quadrature encoders of the MaeBot: 16 counts a motor turn through a 30:1 gear.

480 counts a wheel turn; with the nominal 32 mm wheels one count is π·0.032/480 ≈ 0.21 mm.
Counts are raw: the right motor is mounted mirrored, so driving forward raises the left count
and lowers the right one (polarity +1 on both slots in MBot terms).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from botlab.messages import EncoderReading


@dataclass(frozen=True)
class EncoderConfig:
    """Encoder geometry and raw signs.

    Attributes:
        ticks_per_motor_rev: Counts per motor shaft turn.
        gear_ratio: Motor turns per wheel turn.
        left_raw_sign: Sign of the raw left count for forward wheel motion.
        right_raw_sign: Sign of the raw right count for forward wheel motion.
    """

    ticks_per_motor_rev: int = 16
    gear_ratio: int = 30
    left_raw_sign: int = 1
    right_raw_sign: int = -1

    @property
    def ticks_per_wheel_rev(self) -> int:
        return self.ticks_per_motor_rev * self.gear_ratio


class EncoderModel:
    """Turns true wheel angles into quantised raw counts."""

    def __init__(self, config: EncoderConfig) -> None:
        self.config = config
        self._last: tuple[int, int] | None = None
        self._last_t = 0.0

    def counts(self, wheel_angle_rad: list[float]) -> tuple[int, int]:
        """Raw (left, right) cumulative counts for the given forward wheel angles."""
        per_rad = self.config.ticks_per_wheel_rev / math.tau
        left = self.config.left_raw_sign * math.floor(wheel_angle_rad[0] * per_rad)
        right = self.config.right_raw_sign * math.floor(wheel_angle_rad[1] * per_rad)
        return left, right

    def read(self, t_s: float, wheel_angle_rad: list[float]) -> EncoderReading:
        """A reading at t_s; deltas are against the previous reading (0 for the first)."""
        left, right = self.counts(wheel_angle_rad)
        prev = self._last if self._last is not None else (left, right)
        dt = t_s - self._last_t if self._last is not None else 0.0
        self._last, self._last_t = (left, right), t_s
        return EncoderReading(t_s, left, right, left - prev[0], right - prev[1], dt)
