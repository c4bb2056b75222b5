"""The battery readout: volts off MBOT_ANALOG_IN to a charge estimate and a level, with
hysteresis so that a voltage near a threshold does not flap between levels.

The MBot runs on a 3S Li-ion pack: MBot tools treat about 9.0 V as empty and 12.6 V as full and
warn below a limit. The charge is a straight line between those two voltages: an estimate only
(a Li-ion discharge curve is flat in the middle and steep at the ends, and the voltage sags
under load). Pure: numbers in, numbers out; `BatteryConfig` is the one place of the figures.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

BatteryLevel = Literal["ok", "low", "critical"]
"""How the battery stands: "ok"; "low" (a warning: below `warn_below_v`); "critical" (an
error: below `error_below_v`, stop and charge)."""


@dataclass(frozen=True)
class BatteryConfig:
    """The battery's figures, V (the defaults: a 3S Li-ion pack, as the MBot's).

    Attributes:
        empty_v: 0 % of the charge estimate, V.
        full_v: 100 % of the charge estimate, V.
        warn_below_v: Below this the level is "low" (a warning alert), V.
        error_below_v: Below this the level is "critical" (an error alert), V.
        hysteresis_v: A level is left only once the voltage is this far above its threshold
            again, V (so noise and load sag near a threshold do not flap the alert).
        show_period_s: The status board takes a reading at most this often (bot clock), s,
            and at once when the level changes (the MBot sends one every loop tick).
    """

    empty_v: float = 9.0
    full_v: float = 12.6
    warn_below_v: float = 10.5
    error_below_v: float = 9.6
    hysteresis_v: float = 0.2
    show_period_s: float = 1.0

    def __post_init__(self) -> None:
        if not self.empty_v < self.full_v:
            raise ValueError(f"empty_v {self.empty_v} must be below full_v {self.full_v}")
        if not self.error_below_v < self.warn_below_v:
            raise ValueError(
                f"error_below_v {self.error_below_v} must be below warn_below_v {self.warn_below_v}"
            )
        if not self.hysteresis_v >= 0:
            raise ValueError(f"hysteresis_v {self.hysteresis_v} must be ≥ 0")
        if not self.show_period_s >= 0:
            raise ValueError(f"show_period_s {self.show_period_s} must be ≥ 0")


@dataclass(frozen=True)
class BatteryReadout:
    """The battery as the ground station shows it (the status frame's `battery`).

    Attributes:
        volts: The battery voltage of the last MBOT_ANALOG_IN (`volts[3]`), V.
        percent_estimate: Charge estimated from the voltage, a straight line from `empty_v`
            (0 %) to `full_v` (100 %), clamped to 0 … 100: an estimate, not a measurement.
        level: "ok", "low" (below `warn_below_v`) or "critical" (below `error_below_v`), with
            hysteresis.
        t: Time stamp of the reading, s (bot clock).
    """

    volts: float
    percent_estimate: float
    level: BatteryLevel
    t: float


def percent_estimate(volts: float, config: BatteryConfig) -> float:
    """The charge estimated from the voltage, %: linear from empty_v to full_v, clamped."""
    share = (volts - config.empty_v) / (config.full_v - config.empty_v)
    return 100.0 * min(1.0, max(0.0, share))


def battery_level(
    volts: float, previous: BatteryLevel | None, config: BatteryConfig
) -> BatteryLevel:
    """The level at `volts`, given the level before (None: the first reading).

    A worse level is entered as soon as the voltage is below its threshold; it is left only
    when the voltage is `hysteresis_v` above that threshold (so 10.45 V after "low" stays
    "low" until 10.7 V with the defaults).
    """
    c = config
    if volts < c.error_below_v or (
        previous == "critical" and volts < c.error_below_v + c.hysteresis_v
    ):
        return "critical"
    if volts < c.warn_below_v or (
        previous in ("low", "critical") and volts < c.warn_below_v + c.hysteresis_v
    ):
        return "low"
    return "ok"


def battery_readout(
    volts: float, t: float, previous: BatteryLevel | None, config: BatteryConfig
) -> BatteryReadout:
    """The readout of one battery voltage (`volts`, V, finite) at `t` (s)."""
    return BatteryReadout(
        volts=volts,
        percent_estimate=percent_estimate(volts, config),
        level=battery_level(volts, previous, config),
        t=t,
    )


def worth_showing(
    readout: BatteryReadout, shown: BatteryReadout | None, config: BatteryConfig
) -> bool:
    """Whether `readout` replaces the one `shown`: the first, a new level, `show_period_s`
    after the one shown, or a bot clock that went back (a restarted bot)."""
    if shown is None or readout.level != shown.level:
        return True
    return not 0 <= readout.t - shown.t < config.show_period_s
