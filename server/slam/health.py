"""How well SLAM is doing, as DIAGNOSTICS reports: poor matches, relocalisation, lost.

`SlamHealth.update(stats, now_s)` reads SLAM's counters (`SlamStats`: `processed`, `sparse`,
`poor_matches`, `relocalizations`, `last_match_ratio`; a counter SLAM does not have counts as 0)
and, once per `window_s`, judges the scans matched in that window:

- `match` WARN: at least `poor_share` of them matched poorly (few hits on believed walls: the
  robot was moved, the wheels slipped, the world changed);
- `match` ERROR ("lost"): every match was poor for at least `lost_after_s`;
- `match` OK: matching is good again (sent once, then every `ok_period_s` as a heartbeat);
- `relocalization` WARN: SLAM searched a wide grid of poses after repeated poor matches; OK with
  the next good window.

Windows without matches (a robot at rest, mapping only) change nothing. Pure: the counters and
the time come in, `botlab.messages.Diagnostic`s go out; the SLAM node publishes them.
"""

from __future__ import annotations

from dataclasses import dataclass

from botlab.codes import DiagnosticLevel
from botlab.messages import Diagnostic

SOURCE = "slam"
MATCH = "match"
RELOCALIZATION = "relocalization"


@dataclass(frozen=True)
class HealthConfig:
    """When SLAM's matching counts as poor or lost.

    Attributes:
        window_s: Matches are judged per window of this length, s (reports while not OK).
        poor_share: A window with at least this share of poor matches is poor.
        lost_after_s: Every match poor for this long is "lost", s.
        ok_period_s: While all is well, `match` OK is repeated this often, s.
    """

    window_s: float = 1.0
    poor_share: float = 0.5
    lost_after_s: float = 3.0
    ok_period_s: float = 10.0

    def __post_init__(self) -> None:
        if not (self.window_s > 0 and self.lost_after_s > 0 and self.ok_period_s > 0):
            raise ValueError("window_s, lost_after_s and ok_period_s must be positive")
        if not 0 < self.poor_share <= 1:
            raise ValueError("poor_share must be in (0, 1]")


@dataclass(frozen=True)
class _Counts:
    matches: int
    poor: int
    relocalizations: int

    @classmethod
    def of(cls, stats: object) -> _Counts:
        def count(name: str) -> int:
            return int(getattr(stats, name, 0))

        return cls(
            count("processed") - count("sparse"), count("poor_matches"), count("relocalizations")
        )


class SlamHealth:
    """Judges SLAM's matching window by window (see the module docstring).

    Args:
        config: Thresholds.
    """

    def __init__(self, config: HealthConfig | None = None) -> None:
        self.config = config or HealthConfig()
        self.level = DiagnosticLevel.OK
        self.occurrences = 0
        self.relocalizations_reported = 0
        self._window_start_s: float | None = None
        self._base: _Counts | None = None
        self._all_poor_since_s: float | None = None
        self._last_ok_report_s = float("-inf")
        self._relocalizing = False

    def update(self, stats: object, now_s: float) -> list[Diagnostic]:
        """Reports due at `now_s` (s, any monotonic clock) for SLAM's counters `stats`."""
        counts = _Counts.of(stats)
        if self._base is None or self._window_start_s is None or _went_back(counts, self._base):
            self._base, self._window_start_s = counts, now_s
            return []
        if now_s - self._window_start_s < self.config.window_s:
            return []
        base, start = self._base, self._window_start_s
        self._base, self._window_start_s = counts, now_s
        matches = counts.matches - base.matches
        if matches <= 0:
            return []
        poor = min(matches, counts.poor - base.poor)
        ratio = float(getattr(stats, "last_match_ratio", 0.0))
        out = self._judge(matches, poor, ratio, start, now_s)
        relocalized = counts.relocalizations - base.relocalizations
        out += self._relocalization(relocalized, counts.relocalizations, now_s)
        return out

    def _judge(
        self, matches: int, poor: int, ratio: float, start_s: float, now_s: float
    ) -> list[Diagnostic]:
        c = self.config
        if poor < matches:
            self._all_poor_since_s = None
        elif self._all_poor_since_s is None:
            self._all_poor_since_s = start_s
        poor_for_s = 0.0 if self._all_poor_since_s is None else now_s - self._all_poor_since_s
        window_s = now_s - start_s
        if poor_for_s >= c.lost_after_s:
            level = DiagnosticLevel.ERROR
            message = (
                f"SLAM is lost: every scan matched the map poorly for {poor_for_s:.1f} s "
                f"({ratio:.0%} of hits on walls); set the pose estimate or drive back to "
                "mapped ground"
            )
        elif poor >= c.poor_share * matches:
            level = DiagnosticLevel.WARN
            message = (
                f"poor scan matches: {poor} of {matches} in the last {window_s:.1f} s "
                f"({ratio:.0%} of hits on walls); the pose may drift and the map smear"
            )
        else:
            level = DiagnosticLevel.OK
            message = f"scans match the map ({ratio:.0%} of hits on walls)"
        if level != DiagnosticLevel.OK and self.level == DiagnosticLevel.OK:
            self.occurrences += 1
        was = self.level
        self.level = level
        quiet = now_s - self._last_ok_report_s < c.ok_period_s
        if level == DiagnosticLevel.OK and was == DiagnosticLevel.OK and quiet:
            return []
        if level == DiagnosticLevel.OK:
            self._last_ok_report_s = now_s
        figures = {
            "matches": float(matches),
            "poor_matches": float(poor),
            "match_ratio": ratio,
            "poor_for_s": poor_for_s,
        }
        return [self._report(MATCH, level, message, self.occurrences, figures)]

    def _relocalization(self, new: int, total: int, now_s: float) -> list[Diagnostic]:
        if new > 0:
            self._relocalizing = True
            self.relocalizations_reported = total
            message = (
                f"SLAM relocalised: it searched a grid of poses around the prediction after "
                f"poor matches ({total} times so far)"
            )
            figures = {"relocalizations": float(total)}
            return [self._report(RELOCALIZATION, DiagnosticLevel.WARN, message, total, figures)]
        if self._relocalizing and self.level == DiagnosticLevel.OK:
            self._relocalizing = False
            message = "SLAM matches well again after relocalising"
            figures = {"relocalizations": float(total)}
            return [self._report(RELOCALIZATION, DiagnosticLevel.OK, message, total, figures)]
        return []

    @staticmethod
    def _report(
        name: str, level: DiagnosticLevel, message: str, occurrences: int, figures: dict[str, float]
    ) -> Diagnostic:
        return Diagnostic(
            SOURCE, name, level, message, occurrences, tuple(figures), tuple(figures.values())
        )


def _went_back(counts: _Counts, base: _Counts) -> bool:
    """Counters smaller than before: SLAM was replaced (a new object counts from 0)."""
    return (
        counts.matches < base.matches
        or counts.poor < base.poor
        or counts.relocalizations < base.relocalizations
    )
