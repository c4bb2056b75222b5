"""The bot's clock as a ground-station node sees it: message stamps, checked.

The nodes (guidance, explorer, planner) run on the bot's clock, the `utime` stamps of the
messages they get, not on the wall clock: under `botlab sim --speed K` a control loop then sees
the same times whatever K is. Stamps are not trusted blindly:

* Between stamps, and when they stop (a dead bot or sim), the clock runs on at wall rate once
  `hold_s` has passed without one, so poses go stale.
* A stamp a little behind the clock (a SLAM pose computed from an older scan) is used as it is
  and does not move the clock back.
* A stamp far off the clock (more than `jump_s` behind the newest stamp, or ahead of it by more
  than `jump_s` plus `max_rate` times the wall time since) is held and not used. A lone one (a
  corrupt stamp, a packet stamped in the year 2100) is dropped. When `confirm_count` such stamps
  in a row agree with each other, the bot's clock really moved (an ordinary bot restart: its
  clock starts again at zero; a clock set forward) and the clock follows the new timeline.
* The time the node works in (*local* time) never jumps: on a switch, the offset between bot
  time and local time changes so that local time runs on from where it was. `observe` turns an
  incoming stamp into local time (None: drop the message); `to_bot` turns local time back into
  a bot stamp for outgoing messages. Until the first switch the two are the same.

Everything is counted (`dropped`, `restarts`, `jumps`). Pure: the wall time is passed in.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

if TYPE_CHECKING:
    from botlab.bus import Bus
    from botlab.messages import BotTime


@dataclass
class _Candidate:
    """Stamps off the clock's timeline that agree with each other so far."""

    newest_s: float
    wall_s: float
    count: int


@dataclass
class BotClock:
    """The bot's clock seen through message stamps (see the module docstring).

    Attributes:
        hold_s: Wall time without a stamp after which the clock runs on at wall rate, s.
        jump_s: A stamp more than this behind the newest one (or this much further ahead than
            `max_rate` allows) is off the timeline, s.
        max_rate: How much faster than the wall clock the bot's clock may run (a sim at
            `--speed K` runs K× faster): the forward allowance after a silence.
        confirm_count: Stamps in a row off the timeline, agreeing with each other, that make
            the clock follow them (a restart or a forward jump).
        dropped: Stamps not used (off the timeline and not, or not yet, confirmed; non-finite).
        restarts: Switches to a timeline behind the old one (bot restarts).
        jumps: Switches to a timeline ahead of the old one.
    """

    hold_s: float = 0.1
    jump_s: float = 2.0
    max_rate: float = 20.0
    confirm_count: int = 3
    dropped: int = 0
    restarts: int = 0
    jumps: int = 0
    _last_s: float | None = None
    """Newest bot stamp on the timeline, s."""
    _wall_at_last_s: float = 0.0
    _offset_s: float = 0.0
    """Local time minus bot time, s."""
    _candidate: _Candidate | None = None

    def observe(self, t_s: float, wall_s: float) -> float | None:
        """Take in a message stamp.

        Args:
            t_s: The stamp, bot clock, s.
            wall_s: Wall (monotonic) time of arrival, s.

        Returns:
            The stamp in local time, or None if the message should be dropped (its stamp is off
            the clock's timeline and not confirmed, or not finite).
        """
        if not math.isfinite(t_s):
            self.dropped += 1
            return None
        if self._last_s is None:
            self._last_s, self._wall_at_last_s = t_s, wall_s
            return t_s + self._offset_s
        if self._agrees(t_s, self._last_s, wall_s - self._wall_at_last_s):
            self._candidate = None
            # snap to the newest stamp even if the extrapolation ran ahead (a sim slower than
            # real time), so poses do not look stale just because the machine is busy
            if t_s >= self._last_s:
                self._last_s, self._wall_at_last_s = t_s, wall_s
            return t_s + self._offset_s
        return self._hold(t_s, wall_s)

    def now(self, wall_s: float) -> float | None:
        """Local time now, s (None before the first stamp)."""
        if self._last_s is None:
            return None
        idle_s = max(wall_s - self._wall_at_last_s - self.hold_s, 0.0)
        return self._last_s + self._offset_s + idle_s

    def wall_when(self, local_s: float, wall_s: float) -> float | None:
        """When, in wall time, `now()` reaches `local_s` if no stamp comes before (a node waits
        that long for messages: its clock cannot get there sooner without one), s.

        Args:
            local_s: A local time, s.
            wall_s: Wall (monotonic) time now, s.

        Returns:
            `wall_s` if the clock is there already; None before the first stamp.
        """
        if self._last_s is None:
            return None
        ahead_s = local_s - (self._last_s + self._offset_s)
        if ahead_s <= 0.0:
            return wall_s
        return max(wall_s, self._wall_at_last_s + self.hold_s + ahead_s)

    def to_bot(self, local_s: float) -> float:
        """A local time as a stamp on the bot's clock, s."""
        return local_s - self._offset_s

    def to_local(self, bot_s: float) -> float:
        """A bot stamp in local time, s (for stamps that are not clock readings)."""
        return bot_s + self._offset_s

    def _agrees(self, t_s: float, ref_s: float, wall_elapsed_s: float) -> bool:
        ahead_s = self.jump_s + self.max_rate * max(wall_elapsed_s, 0.0)
        return ref_s - self.jump_s <= t_s <= ref_s + ahead_s

    def _hold(self, t_s: float, wall_s: float) -> float | None:
        cand = self._candidate
        if cand is not None and self._agrees(t_s, cand.newest_s, wall_s - cand.wall_s):
            cand.count += 1
            if t_s >= cand.newest_s:
                cand.newest_s, cand.wall_s = t_s, wall_s
        else:
            cand = self._candidate = _Candidate(t_s, wall_s, 1)
        if cand.count < self.confirm_count:
            self.dropped += 1
            return None
        assert self._last_s is not None
        local_now_s = self.now(wall_s)
        assert local_now_s is not None
        if cand.newest_s < self._last_s:
            self.restarts += 1
        else:
            self.jumps += 1
        self._offset_s = local_now_s - cand.newest_s
        self._last_s, self._wall_at_last_s = cand.newest_s, wall_s
        self._candidate = None
        return t_s + self._offset_s


# -- the clock a node runs on ------------------------------------------------------------------


class Clock(Protocol):
    """Where a node takes its time from: timers, timeouts, rates, watchdogs, pacing.

    The wall (monotonic) clock by default; the sim's clock under `--sim-time`, as ROS 2 nodes
    take `/clock` under `use_sim_time`. Nothing in a node reads `time.monotonic()` itself
    (`tests/test_clock_use.py` checks it).
    """

    def now_s(self) -> float:
        """The time now, s (monotonic: never goes back)."""
        ...

    @property
    def started(self) -> bool:
        """Whether `now_s` is a reading yet (a sim's clock before its first stamp is not: a
        message stamp taken then must not be paired with it)."""
        ...


class WallClock:
    """The machine's monotonic clock."""

    def now_s(self) -> float:
        return time.monotonic()

    @property
    def started(self) -> bool:
        return True


WALL: Clock = WallClock()
"""The default clock of every node."""


class SimClock:
    """The sim's clock: the newest `SIM_CLOCK` stamp (or what a lockstep runner sets).

    It stands still between stamps, and at zero before the first (ROS 2's `use_sim_time` before
    `/clock`). A stamp behind the newest one (a reordered packet, a sim restarted) is counted in
    `behind` and does not move it back; a non-finite one is counted in `dropped`.
    """

    def __init__(self) -> None:
        self._t_s = 0.0
        self._started = False
        self.stamps = 0
        self.behind = 0
        self.dropped = 0

    def now_s(self) -> float:
        return self._t_s

    @property
    def started(self) -> bool:
        """Whether a stamp has come (before it, `now_s` is 0, not the sim's time)."""
        return self._started

    def set(self, t_s: float) -> None:
        """Move the clock to `t_s`, s (sim time)."""
        if not math.isfinite(t_s):
            self.dropped += 1
            return
        self.stamps += 1
        if t_s < self._t_s:
            self.behind += 1
            return
        self._t_s = t_s
        self._started = True

    def on_stamp(self, stamp: BotTime) -> None:
        """A `SIM_CLOCK` message (a `Bus.subscribe` handler)."""
        self.set(stamp.t)


def sim_clock_on(bus: Bus) -> SimClock:
    """A `SimClock` following `SIM_CLOCK` on `bus` (as the bus's messages are handled)."""
    from botlab import channels, codec

    clock = SimClock()
    bus.subscribe(channels.SIM_CLOCK, codec.BOT_TIME, clock.on_stamp)
    return clock
