"""SLAM's health reports from its counters, on a stepped clock."""

from __future__ import annotations

from dataclasses import dataclass

import pytest

from botlab.codes import DiagnosticLevel
from server.slam.health import HealthConfig, SlamHealth


@dataclass
class Stats:
    processed: int = 0
    sparse: int = 0
    poor_matches: int = 0
    relocalizations: int = 0
    last_match_ratio: float = 0.8


def drive(health: SlamHealth, stats: Stats, t: float, good: int, poor: int) -> list:  # type: ignore[type-arg]
    """One second of scans (`good` + `poor` matches), then the report at `t`."""
    stats.processed += good + poor
    stats.poor_matches += poor
    stats.last_match_ratio = 0.2 if poor > good else 0.8
    return health.update(stats, t)


def test_good_matching_reports_ok_rarely_poor_warns_and_all_poor_for_long_is_lost() -> None:
    health, stats = SlamHealth(HealthConfig(lost_after_s=3.0, ok_period_s=10.0)), Stats()
    assert health.update(stats, 0.0) == []  # the first call sets the baseline
    (ok,) = drive(health, stats, 1.0, good=8, poor=0)
    assert (ok.source, ok.name, ok.level) == ("slam", "match", DiagnosticLevel.OK)
    assert drive(health, stats, 2.0, good=8, poor=0) == []  # OK is not repeated every second
    (warn,) = drive(health, stats, 3.0, good=3, poor=5)
    assert warn.level == DiagnosticLevel.WARN and warn.occurrences == 1
    assert "5 of 8" in warn.message and warn.figures()["poor_matches"] == 5
    levels = [drive(health, stats, 3.0 + k, good=0, poor=8)[0].level for k in (1, 2, 3)]
    # all poor from t = 3 on (the window 3 ... 4): lost once that lasted 3 s
    assert levels == [DiagnosticLevel.WARN, DiagnosticLevel.WARN, DiagnosticLevel.ERROR]
    lost = drive(health, stats, 7.0, good=0, poor=8)[0]
    assert "lost" in lost.message and lost.figures()["poor_for_s"] == pytest.approx(4.0)
    assert lost.occurrences == 1  # still the same episode
    (back,) = drive(health, stats, 8.0, good=8, poor=0)
    assert back.level == DiagnosticLevel.OK
    assert drive(health, stats, 9.0, good=0, poor=8)[0].occurrences == 2  # a new episode


def test_no_matches_change_nothing_and_a_relocalisation_is_reported_then_cleared() -> None:
    health, stats = SlamHealth(), Stats()
    health.update(stats, 0.0)
    stats.processed, stats.sparse = 5, 5  # sparse scans are not matches
    assert health.update(stats, 1.0) == []
    stats.relocalizations = 1
    reports = drive(health, stats, 2.0, good=0, poor=6)
    assert [(r.name, r.level) for r in reports] == [
        ("match", DiagnosticLevel.WARN),
        ("relocalization", DiagnosticLevel.WARN),
    ]
    assert reports[1].occurrences == 1
    reports = drive(health, stats, 3.0, good=8, poor=0)
    assert [(r.name, r.level) for r in reports] == [
        ("match", DiagnosticLevel.OK),
        ("relocalization", DiagnosticLevel.OK),
    ]


def test_counters_that_go_back_start_a_new_baseline() -> None:
    health, stats = SlamHealth(), Stats(processed=100, poor_matches=50)
    health.update(stats, 0.0)
    assert health.update(Stats(processed=4, poor_matches=4), 1.0) == []  # a new SLAM object
    assert health.update(Stats(processed=12, poor_matches=12), 2.0)[0].level == (
        DiagnosticLevel.WARN
    )


def test_bad_thresholds_are_refused() -> None:
    with pytest.raises(ValueError):
        HealthConfig(poor_share=0.0)
    with pytest.raises(ValueError):
        HealthConfig(window_s=0.0)
