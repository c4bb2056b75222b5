"""The replay timeline's markers, found in a recording (`server.recording.replay_events`)."""

from __future__ import annotations

from pathlib import Path

import pytest

from botlab import channels as ch
from botlab import codec
from botlab.codes import DiagnosticLevel, ExplorationResult, ExplorationState, GuidanceState
from botlab.messages import Diagnostic, ExplorationStatus, GuidanceStatus, Path2D, WheelTelemetry
from botlab.recording.eventlog import write_log
from botlab.recording.timeline import Timeline
from botlab.types import Pose2D
from server.recording import replay_events
from server.recording.replay_events import find_events

T0_US = 1_700_000_000_000_000


def us(t_s: float) -> int:
    return T0_US + round(t_s * 1e6)


def explore(state: ExplorationState) -> bytes:
    return codec.EXPLORATION_STATUS.encode(ExplorationStatus(state, ExplorationResult.IN_PROGRESS))


def guide(state: GuidanceState) -> bytes:
    return codec.GUIDANCE_STATUS.encode(GuidanceStatus(state, Pose2D(1.5, -0.25, 0.0)))


def diag(level: DiagnosticLevel, occurrences: int, message: str = "scan match poor") -> bytes:
    return codec.DIAGNOSTIC.encode(Diagnostic("slam", "match", level, message, occurrences))


def write_events_log(path: Path) -> None:
    """Wheels throughout; an alert raised twice (repeated reports of one rise in between), an
    exploration, a loop closure, then a goal driven to."""
    wheels = WheelTelemetry(0.0, (0.1, 0.1), (0.1, 0.1), (0.3, 0.3), (0.0, 0.0))
    events = [
        (us(i / 10), ch.WHEEL_TELEMETRY, codec.WHEEL_TELEMETRY.encode(wheels)) for i in range(101)
    ]
    events += [
        (us(1.0), ch.DIAGNOSTICS, diag(DiagnosticLevel.WARN, 1)),
        (us(1.5), ch.DIAGNOSTICS, diag(DiagnosticLevel.WARN, 1)),  # the same rise: no marker
        (us(2.0), ch.DIAGNOSTICS, diag(DiagnosticLevel.OK, 1, "")),
        (us(2.5), ch.DIAGNOSTICS, diag(DiagnosticLevel.ERROR, 2)),
        (us(3.0), ch.EXPLORATION_STATUS, explore(ExplorationState.INITIALIZING)),
        (us(3.5), ch.EXPLORATION_STATUS, explore(ExplorationState.EXPLORING_MAP)),
        (us(4.0), ch.GUIDANCE_STATUS, guide(GuidanceState.FOLLOWING)),  # the explorer's: none
        (us(5.0), ch.SLAM_TRAJECTORY, codec.PATH.encode(Path2D((Pose2D(0, 0, 0),)))),
        (us(6.0), ch.EXPLORATION_STATUS, explore(ExplorationState.COMPLETED_EXPLORATION)),
        (us(6.1), ch.GUIDANCE_STATUS, guide(GuidanceState.IDLE)),
        (us(7.0), ch.GUIDANCE_STATUS, guide(GuidanceState.FOLLOWING)),
        (us(7.5), ch.GUIDANCE_STATUS, guide(GuidanceState.FOLLOWING)),
        (us(8.0), ch.GUIDANCE_STATUS, guide(GuidanceState.REACHED)),
        (us(9.0), ch.DIAGNOSTICS, b"\x00not a diagnostic"),
    ]
    write_log(path, events)


def test_markers_are_the_recordings_alerts_missions_and_loop_closures(tmp_path: Path) -> None:
    write_events_log(tmp_path / "events.lcm")
    with Timeline(tmp_path / "events.lcm") as timeline:
        found = find_events(timeline)
    got = [(e.t_s, e.kind) for e in found.events]
    assert got == [
        (1.0, "alert"),
        (2.5, "alert"),
        (3.0, "mission_start"),
        (5.0, "loop_closure"),
        (6.0, "mission_end"),
        (7.0, "mission_start"),
        (8.0, "mission_end"),
    ]
    labels = [e.label for e in found.events]
    assert labels[0] == "slam match: scan match poor"
    assert labels[4] == "exploration completed"
    assert labels[5] == "goal (1.50, -0.25) started"
    assert labels[6] == "goal reached"
    assert found.undecodable == 1  # the bad message is counted, the rest still found
    assert found.dropped == 0


def test_markers_past_the_cap_are_counted(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(replay_events, "MAX_EVENTS", 3)
    write_events_log(tmp_path / "events.lcm")
    with Timeline(tmp_path / "events.lcm") as timeline:
        found = find_events(timeline)
    assert len(found.events) == 3
    assert found.dropped == 4
