"""Event markers of a recording for the replay timeline: alerts, mission starts and ends, loop
closures, found in what the recording holds.

- alert: a DIAGNOSTICS report that raises a condition (not OK, a new occurrence of it);
- mission_start / mission_end: the explorer leaving idle and reaching COMPLETED or FAILED
  (EXPLORATION_STATUS), and outside an exploration a goal followed and then reached or failed
  (GUIDANCE_STATUS);
- loop_closure: SLAM's optimised trajectory (SLAM_TRAJECTORY, sent after a loop closure re-renders
  the map).

A message that does not decode is skipped and counted; past `MAX_EVENTS` events the rest are
counted, not kept.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import Literal

from botlab import channels as ch
from botlab.codec.nodes import DIAGNOSTIC, EXPLORATION_STATUS, GUIDANCE_STATUS
from botlab.codes import DiagnosticLevel, ExplorationState, GuidanceState
from botlab.recording.timeline import Timeline

EventKind = Literal["alert", "mission_start", "mission_end", "loop_closure"]
MAX_EVENTS = 500
"""Markers kept for one recording; more are counted in `ReplayEvents.dropped`."""
CHANNELS = (ch.DIAGNOSTICS, ch.EXPLORATION_STATUS, ch.GUIDANCE_STATUS, ch.SLAM_TRAJECTORY)
_EXPLORING = (
    ExplorationState.INITIALIZING,
    ExplorationState.EXPLORING_MAP,
    ExplorationState.RETURNING_HOME,
)
_DRIVING = (GuidanceState.FOLLOWING, GuidanceState.TURNING, GuidanceState.RECOVERING)


@dataclass(frozen=True)
class ReplayEvent:
    """One marker.

    Attributes:
        t_s: When, s after the recording's first message.
        kind: What kind of event.
        label: What happened, in plain words.
    """

    t_s: float
    kind: EventKind
    label: str


@dataclass
class ReplayEvents:
    """A recording's markers, in time order.

    Attributes:
        events: The markers (at most MAX_EVENTS).
        dropped: Markers past MAX_EVENTS, counted.
        undecodable: Messages on the channels read that did not decode.
    """

    events: list[ReplayEvent] = field(default_factory=list)
    dropped: int = 0
    undecodable: int = 0

    def add(self, t_s: float, kind: EventKind, label: str) -> None:
        if len(self.events) >= MAX_EVENTS:
            self.dropped += 1
        else:
            self.events.append(ReplayEvent(round(t_s, 3), kind, label))


def find_events(timeline: Timeline) -> ReplayEvents:
    """The markers of `timeline` (one pass over the few channels that carry events)."""
    out = ReplayEvents()
    occurrences: dict[tuple[str, str], int] = {}
    raised: set[tuple[str, str]] = set()
    exploring = False
    driving = False
    headers = sorted(
        (h for h in timeline.headers if h.channel in CHANNELS), key=lambda h: h.timestamp_us
    )
    for header in headers:
        t_s = (header.timestamp_us - timeline.start_us) / 1e6
        data = timeline.read(header).data
        try:
            if header.channel == ch.SLAM_TRAJECTORY:
                out.add(t_s, "loop_closure", "loop closure: SLAM re-rendered the map")
            elif header.channel == ch.DIAGNOSTICS:
                d = DIAGNOSTIC.decode(data)
                key = (d.source, d.name)
                if d.level == DiagnosticLevel.OK:
                    raised.discard(key)
                elif key not in raised or d.occurrences > occurrences.get(key, 0):
                    raised.add(key)
                    out.add(t_s, "alert", f"{d.source} {d.name}: {d.message}".strip())
                occurrences[key] = max(d.occurrences, occurrences.get(key, 0))
            elif header.channel == ch.EXPLORATION_STATUS:
                e = EXPLORATION_STATUS.decode(data)
                now = e.state in _EXPLORING
                if now and not exploring:
                    out.add(t_s, "mission_start", "exploration started")
                elif exploring and not now:
                    done = e.state == ExplorationState.COMPLETED_EXPLORATION
                    out.add(t_s, "mission_end", f"exploration {'completed' if done else 'failed'}")
                exploring = now
            else:
                g = GUIDANCE_STATUS.decode(data)
                now = g.state in _DRIVING
                if not exploring and now and not driving:
                    out.add(t_s, "mission_start", f"goal ({g.goal.x:.2f}, {g.goal.y:.2f}) started")
                elif (
                    not exploring
                    and driving
                    and g.state in (GuidanceState.REACHED, GuidanceState.FAILED)
                ):
                    word = "reached" if g.state == GuidanceState.REACHED else "failed"
                    out.add(t_s, "mission_end", f"goal {word}")
                driving = now
        except (ValueError, struct.error):  # a message that does not decode is counted
            out.undecodable += 1
    return out
