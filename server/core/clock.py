"""The ground station's clock: the wall's by default, the sim's under `--sim-time`.

As a ROS 2 node takes its time from `/clock` under `use_sim_time`, `botlab serve --sim-time`
takes the time of its own timed logic from `SIM_CLOCK` (published by `botlab sim
--publish-clock`): the stale-pose alerts (a pose source silent for `stale_pose_s` of sim time),
the mission timeouts and re-sent plan requests, the wait before a lost exploration map counts as
lost, the growing map's tiles counting as live. The sim may then run slower than real time (a
loaded machine), faster (`--speed 8`) or stand still (paused), and a node that published a
moment ago in sim time is never taken for dead, nor does a waypoint time out in fewer sim
seconds than its timeout.

Two readings, one timeline: `monotonic` for durations and timeouts (the wall's monotonic clock,
or the sim's time), `dates` for the times kept and shown (mission start and end: the wall's date,
or the sim's time, whose stamps look like Unix dates: `bot.node.SIM_EPOCH_S`). On sim time both
are the sim's, which stands at zero until the first `SIM_CLOCK` (`started` is False: nothing is
timed then, and a mission asked for is refused until the clock runs).

What stays on the wall clock, on purpose: the supervisor's process timing (a restart's backoff,
the start-up grace, the stop timeout: a crashed sim must restart even though its clock stopped),
the websocket's frame rates and the alerts' times (for the people watching), replays (their own
time line).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from botlab.clock import WALL, Clock, SimClock, sim_clock_on

if TYPE_CHECKING:
    from botlab.bus import Bus


class WallDates:
    """The wall clock as dates (`time.time()`, s since 1970): mission times kept and shown."""

    def now_s(self) -> float:
        return time.time()

    @property
    def started(self) -> bool:
        return True


WALL_DATES: Clock = WallDates()
"""The dates of a ground station on the wall clock."""


@dataclass(frozen=True)
class StationClock:
    """The ground station's two readings of one timeline (module docstring).

    Attributes:
        monotonic: Durations and timeouts.
        dates: Times kept and shown (mission times).
        sim: The sim's clock under `--sim-time` (None: the wall clock).
    """

    monotonic: Clock = WALL
    dates: Clock = WALL_DATES
    sim: SimClock | None = None

    @classmethod
    def on(cls, bus: Bus, *, sim_time: bool) -> StationClock:
        """The wall clock, or (`sim_time`) the sim's, following `SIM_CLOCK` on `bus`."""
        if not sim_time:
            return cls()
        sim = sim_clock_on(bus)
        return cls(sim, sim, sim)

    @property
    def sim_time(self) -> bool:
        """Whether the station runs on the sim's clock."""
        return self.sim is not None

    @property
    def started(self) -> bool:
        """Whether the clock runs (always on the wall; on sim time once `SIM_CLOCK` came)."""
        return self.monotonic.started
