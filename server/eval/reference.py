"""SLAM on a log that carries its own reference trajectory (Radish "corrected" CARMEN logs).

The laser lines of such a log carry the poses of an earlier SLAM correction (the reference,
`SlamLog.laser_poses`); the ODOM lines carry the wheel odometry. `score_trajectory` gives what
users of Cartographer or slam_toolbox compare on these logs: ATE after an SE(2) alignment, and
the relation metric of Kümmerle et al. 2009 on relations made from the reference, both between
consecutive scans and across loops (reference poses less than `LOOP_MAX_DISTANCE_M` apart and
at least `LOOP_MIN_APART_S` apart in time; for a log read in line order, its times are one
second per scan), with the share of relations off by more than `BAD_RELATION_M`.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from botlab.types import Pose2D
from server.eval.metrics import Relation, ate, relation_errors
from server.slam.backend import OfflineRun, run_failure, run_log
from server.slam.config import SlamConfig
from server.slam.logs import SlamLog, read_log, without_odometry

LOOP_MAX_DISTANCE_M = 2.0
"""Two reference poses this close in space ..."""
LOOP_MIN_APART_S = 60.0
"""... and at least this far apart in time make a relation across a loop."""
BAD_RELATION_M = 0.5
"""A relation whose translation error exceeds this is counted as bad, m."""
CLOSURE_WRONG_M = 0.3
"""A loop closure is wrong when the reference poses of its two ends disagree with it by more
than this, m (issue 17)."""
MAX_GAP_S = 100.0
"""Poses of a keyframe log can be this far apart in time (interpolated between), s."""


@dataclass(frozen=True)
class RelationSummary:
    """Translation errors of a set of relations.

    Attributes:
        count: Relations evaluated.
        mean_m: Mean translation error, m (nan without relations).
        median_m: Median, m.
        max_m: Largest, m.
        share_bad: Share of relations with an error above `BAD_RELATION_M`.
    """

    count: int
    mean_m: float
    median_m: float
    max_m: float
    share_bad: float


@dataclass(frozen=True)
class ReferenceScore:
    """A trajectory scored against a reference.

    Attributes:
        ate_m: ATE RMSE after SE(2) alignment, m.
        ate_max_m: Largest aligned position error, m.
        consecutive: Relations between consecutive reference poses.
        loops: Relations across loops.
    """

    ate_m: float
    ate_max_m: float
    consecutive: RelationSummary
    loops: RelationSummary


@dataclass(frozen=True)
class ReferenceRun:
    """`botlab slam run`'s SLAM on one log, scored.

    Attributes:
        name: The log's name.
        scans: Scans in the log.
        seconds: Wall time of the SLAM run (reading the log excluded), s.
        slam: The SLAM's score (None when the run failed).
        odometry: The odometry's score (None without odometry).
        closures_accepted: Loop closures accepted.
        closures_rejected: Loop candidates rejected (poor fit, ambiguous or inconsistent).
        failure: Why the run is no SLAM result (`run_failure`), or None.
        repairs: What the reader repaired (`SlamLog.repairs`).
        closures_checked: Closures in the final graph whose two ends have reference poses.
        closures_right: Of those, how many agree with the reference (within
            `CLOSURE_WRONG_M`).
        skipped_repeat: Loop candidates not searched again (`loop_skipped_repeat`).
    """

    name: str
    scans: int
    seconds: float
    slam: ReferenceScore | None
    odometry: ReferenceScore | None
    closures_accepted: int
    closures_rejected: int
    failure: str | None
    repairs: dict[str, int]
    closures_checked: int = 0
    closures_right: int = 0
    skipped_repeat: int = 0

    @property
    def scans_per_s(self) -> float:
        return self.scans / max(self.seconds, 1e-9)


def consecutive_relations(reference: Sequence[Pose2D]) -> list[Relation]:
    """Relations between each reference pose and the next."""
    out = []
    for a, b in itertools.pairwise(reference):
        d = b.relative_to(a)
        out.append(Relation(a.t, b.t, d.x, d.y, d.theta))
    return out


def loop_relations(
    reference: Sequence[Pose2D],
    *,
    max_distance_m: float = LOOP_MAX_DISTANCE_M,
    min_apart_s: float = LOOP_MIN_APART_S,
) -> list[Relation]:
    """Relations across loops: pairs of reference poses less than `max_distance_m` apart and at
    least `min_apart_s` apart in time; of each run of consecutive later poses that qualify,
    the nearest (one relation per pose and revisit)."""
    if len(reference) < 2:
        return []
    xy = np.array([(p.x, p.y) for p in reference])
    t = np.array([p.t for p in reference])
    out = []
    for i, a in enumerate(reference):
        later = np.arange(i + 1, len(reference))
        ok = (np.hypot(*(xy[later] - xy[i]).T) < max_distance_m) & (t[later] - t[i] >= min_apart_s)
        if not ok.any():
            continue
        for run in np.split(later[ok], np.flatnonzero(np.diff(later[ok]) > 1) + 1):
            j = int(run[np.argmin(np.hypot(*(xy[run] - xy[i]).T))])
            d = reference[j].relative_to(a)
            out.append(Relation(a.t, reference[j].t, d.x, d.y, d.theta))
    return out


def closure_agreement(
    closures: Sequence[tuple[float, float, Pose2D]], reference: Sequence[Pose2D]
) -> tuple[int, int]:
    """How many loop closures (old time s, new time s, new pose in old's frame) have reference
    poses at both ends (at the same times, to 1 microsecond), and how many of those agree
    with them: the reference's relative translation within `CLOSURE_WRONG_M`."""
    if not reference:
        return 0, 0
    t = np.array([p.t for p in reference])
    order = np.argsort(t, kind="stable")
    ts = t[order]

    def at(time_s: float) -> Pose2D | None:
        k = int(np.searchsorted(ts, time_s))
        for i in (k - 1, k):
            if 0 <= i < ts.size and abs(ts[i] - time_s) <= 1e-6:
                return reference[int(order[i])]
        return None

    checked = right = 0
    for old_t, new_t, relative in closures:
        a, b = at(old_t), at(new_t)
        if a is None or b is None:
            continue
        truth = b.relative_to(a)
        checked += 1
        right += int(math.hypot(truth.x - relative.x, truth.y - relative.y) <= CLOSURE_WRONG_M)
    return checked, right


def summarize(errors: np.ndarray) -> RelationSummary:
    """`RelationSummary` of translation errors (m)."""
    if errors.size == 0:
        nan = float("nan")
        return RelationSummary(0, nan, nan, nan, 0.0)
    return RelationSummary(
        count=int(errors.size),
        mean_m=float(errors.mean()),
        median_m=float(np.median(errors)),
        max_m=float(errors.max()),
        share_bad=float(np.mean(errors > BAD_RELATION_M)),
    )


def score_trajectory(estimate: Sequence[Pose2D], reference: Sequence[Pose2D]) -> ReferenceScore:
    """ATE (SE(2)-aligned) and relation errors of `estimate` against `reference` (poses at the
    same times; the estimate is interpolated between its poses)."""
    result = ate(list(estimate), list(reference), align=True, max_gap_s=MAX_GAP_S)
    consecutive, _ = relation_errors(estimate, consecutive_relations(reference), MAX_GAP_S)
    loops, _ = relation_errors(estimate, loop_relations(reference), MAX_GAP_S)
    return ReferenceScore(result.rmse_m, result.max_m, summarize(consecutive), summarize(loops))


def run_reference_log(
    path: Path,
    *,
    overrides: dict[str, str] | None = None,
    log: SlamLog | None = None,
    drop_odometry: bool = False,
) -> tuple[ReferenceRun, OfflineRun]:
    """Run SLAM with the log's defaults (and `overrides`) over a log with a reference, score it.

    With `drop_odometry` the log's odometry is removed first (`logs.without_odometry`): the
    scans are mapped by scan matching alone, as a log without usable odometry.

    Raises:
        ValueError: the log carries no reference (no laser poses beside ODOM lines).
    """
    log = log or read_log(path)
    if drop_odometry:
        log = without_odometry(log)
    if not log.laser_poses:
        raise ValueError(f"{path}: no reference poses (laser poses beside ODOM lines)")
    config: SlamConfig = log.config.with_overrides(overrides or {})
    start = time.perf_counter()
    run = run_log(log, config)
    seconds = time.perf_counter() - start
    to_map = run.map_in_log.inverse()
    reference = [dataclasses.replace(to_map.compose(p), t=p.t) for p in log.laser_poses]
    failure = run_failure(run)
    stats = run.stats
    rejected = sum(
        int(getattr(stats, name, 0))
        for name in ("loop_rejected_ratio", "loop_rejected_ambiguous", "loop_rejected_inconsistent")
    )
    has_odometry = any(r.odom is not None for r in log.records)
    checked, right = closure_agreement(run.closures, reference)
    name = path.name.removesuffix(".gz").removesuffix(".log").removesuffix("-corrected")
    return (
        ReferenceRun(
            name=name,
            scans=len(log),
            seconds=seconds,
            slam=None if failure else score_trajectory(run.trajectory, reference),
            odometry=score_trajectory(run.odometry, reference) if has_odometry else None,
            closures_accepted=int(getattr(stats, "loop_closures", 0)),
            closures_rejected=rejected,
            failure=failure,
            repairs=dict(log.repairs),
            closures_checked=checked,
            closures_right=right,
            skipped_repeat=int(getattr(stats, "loop_skipped_repeat", 0)),
        ),
        run,
    )


def format_run(result: ReferenceRun) -> str:
    """One line per log: the SLAM's ATE and relations, speed, closures, odometry's ATE."""
    odometry = "none" if result.odometry is None else f"{result.odometry.ate_m:.3f} m"
    head = f"{result.name}: {result.scans} scans, {result.scans_per_s:.0f} scans/s"
    if result.slam is None:
        return f"{head}; FAILED: {result.failure}; odometry ATE {odometry}"
    s = result.slam
    c, lp = s.consecutive, s.loops
    if result.closures_checked:
        precision = (
            f"precision {result.closures_right / result.closures_checked:.1%} "
            f"({result.closures_right} of {result.closures_checked} agree with the reference "
            f"within {CLOSURE_WRONG_M:g} m)"
        )
    else:
        precision = "precision: no closure to check"
    return (
        f"{head}; ATE {s.ate_m:.3f} m (max {s.ate_max_m:.2f}); "
        f"consecutive {c.count}: mean {c.mean_m:.3f} m, >0.5 m {c.share_bad:.1%}; "
        f"loops {lp.count}: mean {lp.mean_m:.3f} m, >0.5 m {lp.share_bad:.1%} "
        f"(max {lp.max_m:.2f} m); closures {result.closures_accepted} accepted / "
        f"{result.closures_rejected} rejected, {precision}, "
        f"{result.skipped_repeat} skipped as repeats; odometry ATE {odometry}"
    )
