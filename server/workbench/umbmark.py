"""UMBmark for the calibration panel: the end-point scatter before and after calibration (the
seed's Fig. 5), the angular-error table ε_θ (its Fig. 6), the factors, and progress events.

A UMBmark session drives n clockwise and n counter-clockwise squares with the factors in force
("before"), computes c_L, c_R and the track from them (`bot.calibration.umbmark.calibrate`),
and, once the user has applied them, the same squares again ("after"). For each run the panel
shows its return error ε = p_true − p_odometry (start frame, x forward, y left) as a point, the
two clusters' centres of gravity and E_max,syst, and the heading error ε_θ = Δθ_true − Δθ_odometry
(when the true heading was measured: the sim's ground truth; a tape measure gives no heading).

Pure: runs in, dataclasses out.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import numpy.typing as npt

from bot.calibration.umbmark import (
    CalibrationResult,
    Direction,
    SquareRun,
    UmbmarkErrors,
    calibrate,
    umbmark_errors,
)
from botlab.types import OccupancyGrid, Pose2D

FloatArray = npt.NDArray[np.float64]
Phase = Literal["before", "after"]
LEGS_PER_SQUARE = 8
"""A square is four "forward L" and four "turn ±90°" motion commands."""
SQUARE_CLEARANCE_M = 0.1
"""How far a UMBmark square's path must keep from walls: the MaeBot's radius (0.055 m) and a
margin for the odometry errors UMBmark measures, m."""


@dataclass(frozen=True, eq=False)
class ScatterSet:
    """One set of UMBmark runs as the panel draws it (the seed's Fig. 5, one panel).

    Attributes:
        phase: "before" (the factors in force) or "after" (the new factors applied).
        factors: (c_left, c_right, track_m) in force during the runs.
        cw_error_m: (n, 2) return errors ε (x, y) of the clockwise runs, m.
        ccw_error_m: (n, 2) return errors of the counter-clockwise runs, m.
        cw_theta_rad: (n,) heading errors ε_θ of the clockwise runs, rad (NaN: not measured).
        ccw_theta_rad: (n,) heading errors of the counter-clockwise runs, rad.
        errors: Centres of gravity, their distances, E_max,syst and the spread.
        runs: The runs themselves (true and odometry ends, headings).
    """

    phase: Phase
    factors: tuple[float, float, float]
    cw_error_m: FloatArray
    ccw_error_m: FloatArray
    cw_theta_rad: FloatArray
    ccw_theta_rad: FloatArray
    errors: UmbmarkErrors
    runs: tuple[SquareRun, ...]


@dataclass(frozen=True)
class AngularErrors:
    """One row of the ε_θ table (the seed's Fig. 6): a direction's heading errors in one phase.

    Attributes:
        phase: "before" or "after".
        direction: "cw" or "ccw".
        theta_rad: ε_θ of each run in order, rad (None: not measured).
        mean_rad: Mean of the measured ones, rad (None if none).
        std_rad: Their sample standard deviation, rad (None with fewer than two).
    """

    phase: Phase
    direction: Direction
    theta_rad: tuple[float | None, ...]
    mean_rad: float | None
    std_rad: float | None


@dataclass(frozen=True)
class CalibrationPanel:
    """Everything the calibration panel shows for one UMBmark session.

    Attributes:
        side_m: Side of the squares, m.
        before: The runs with the factors in force.
        result: α, β, E_d, E_b and the new c_L, c_R and track from `before`.
        after: The runs with the new factors, once driven.
        angular_errors: The ε_θ table: cw and ccw rows, before (and after).
        improvement: E_max,syst before / after (None until after is driven).
    """

    side_m: float
    before: ScatterSet
    result: CalibrationResult
    after: ScatterSet | None
    angular_errors: tuple[AngularErrors, ...]
    improvement: float | None


def scatter_set(
    phase: Phase, runs: Sequence[SquareRun], factors: tuple[float, float, float]
) -> ScatterSet:
    """The runs of one phase as points, heading errors and their statistics.

    Raises:
        CalibrationError: when a direction has no run or an error is not finite.
    """
    errors = umbmark_errors(runs)

    def points(direction: Direction) -> FloatArray:
        pts = [r.error_m for r in runs if r.direction == direction]
        return np.array(pts, dtype=np.float64).reshape(-1, 2)

    def thetas(direction: Direction) -> FloatArray:
        values = [r.error_theta_rad for r in runs if r.direction == direction]
        return np.array([math.nan if v is None else v for v in values], dtype=np.float64)

    return ScatterSet(
        phase, factors, points("cw"), points("ccw"), thetas("cw"), thetas("ccw"), errors,
        tuple(runs),
    )  # fmt: skip


def angular_errors(scatter: ScatterSet) -> tuple[AngularErrors, AngularErrors]:
    """The cw and ccw rows of the ε_θ table for one phase."""
    rows = []
    direction: Direction
    for direction, values in (("cw", scatter.cw_theta_rad), ("ccw", scatter.ccw_theta_rad)):
        measured = values[np.isfinite(values)]
        rows.append(
            AngularErrors(
                scatter.phase,
                direction,
                tuple(None if not math.isfinite(v) else float(v) for v in values),
                float(np.mean(measured)) if measured.size else None,
                float(np.std(measured, ddof=1)) if measured.size > 1 else None,
            )
        )
    return rows[0], rows[1]


def calibration_panel(
    before: Sequence[SquareRun],
    factors: tuple[float, float, float],
    *,
    side_m: float = 1.0,
    after: Sequence[SquareRun] | None = None,
    after_factors: tuple[float, float, float] | None = None,
) -> CalibrationPanel:
    """The panel's data from the "before" runs (and the "after" runs once driven).

    Args:
        before: Runs driven with `factors` in force.
        factors: (c_left, c_right, track_m) in force during `before`.
        side_m: Side of the squares, m.
        after: Runs driven with the new factors.
        after_factors: Factors in force during `after` (default: the result's).

    Raises:
        CalibrationError: as `bot.calibration.umbmark.calibrate`.
    """
    c_left, c_right, track = factors
    result = calibrate(before, side_m=side_m, c_left=c_left, c_right=c_right, track_m=track)
    first = scatter_set("before", before, factors)
    second = None
    if after:
        new = after_factors or (result.c_left, result.c_right, result.track_m)
        second = scatter_set("after", after, new)
    rows = angular_errors(first) + (angular_errors(second) if second is not None else ())
    improvement = None
    if second is not None and second.errors.e_max_syst_m > 0:
        improvement = first.errors.e_max_syst_m / second.errors.e_max_syst_m
    return CalibrationPanel(side_m, first, result, second, rows, improvement)


@dataclass(frozen=True)
class UmbmarkProgress:
    """Where a UMBmark session is (for a progress bar).

    Attributes:
        phase: "before" or "after".
        direction: Direction of the square being driven.
        run: The run in its direction, 1-based.
        runs: Runs per direction.
        legs_done: Motion commands of this square done (0 … 8).
        fraction: Share of the phase done, 0 … 1.
        message: What is happening, in words.
    """

    phase: Phase
    direction: Direction
    run: int
    runs: int
    legs_done: int
    fraction: float
    message: str


def progress(
    phase: Phase, direction: Direction, run: int, runs: int, legs_done: int, message: str = ""
) -> UmbmarkProgress:
    """A progress event; the fraction counts legs over both directions' squares."""
    squares_before = (0 if direction == "cw" else runs) + (run - 1)
    total = 2 * runs * LEGS_PER_SQUARE
    fraction = (squares_before * LEGS_PER_SQUARE + legs_done) / total if total else 1.0
    text = message or f"{direction.upper()} square {run}/{runs}: {square_step(legs_done)}"
    return UmbmarkProgress(
        phase, direction, run, runs, legs_done, min(1.0, max(0.0, fraction)), text
    )


def square_step(legs_done: int) -> str:
    """Where in its square the robot is, in words: "side 2 of 4", "turn 2 of 4", "square done"
    (a square's motion commands are a side, a turn, a side, ...: LEGS_PER_SQUARE of them)."""
    if legs_done >= LEGS_PER_SQUARE:
        return "square done"
    number = legs_done // 2 + 1
    return f"{'side' if legs_done % 2 == 0 else 'turn'} {number} of {LEGS_PER_SQUARE // 2}"


@dataclass(frozen=True)
class SquareBlocked:
    """Where a UMBmark square would meet a wall.

    Attributes:
        direction: The square ("cw": to the right of the start heading, "ccw": to the left).
        x_m: Map x of the first point of its path too near a wall, m.
        y_m: Map y of that point, m.
    """

    direction: Direction
    x_m: float
    y_m: float


def square_blocked(
    grid: OccupancyGrid,
    starts: Mapping[Direction, Pose2D],
    side_m: float,
    *,
    clearance_m: float,
    occupied_above: int = 0,
) -> SquareBlocked | None:
    """The first point of the CW or the CCW square, each from its start in `starts` (sides of
    `side_m`, the first along the start heading; `bot.calibration.umbmark.square_starts` gives
    the workbench's, both over one patch) whose distance to a wall of `grid` is under `clearance_m`
    (the robot's radius and a margin); None when both squares fit. Unknown cells do not block
    (a square over unmapped floor is the operator's call); off the grid does not either."""
    walls = np.asarray(grid.cells) > np.int8(occupied_above)
    radius = max(0, math.ceil(clearance_m / grid.cell_size_m))
    near = walls.copy()
    h, w = walls.shape
    for dr in range(-radius, radius + 1):
        for dc in range(-radius, radius + 1):
            if dr * dr + dc * dc > radius * radius or (dr == 0 and dc == 0):
                continue
            src = walls[max(0, -dr) : h - max(0, dr), max(0, -dc) : w - max(0, dc)]
            near[max(0, dr) : h - max(0, -dr), max(0, dc) : w - max(0, -dc)] |= src
    step_m = grid.cell_size_m / 2
    samples = max(2, math.ceil(side_m / step_m) + 1)
    for direction, start in starts.items():
        heading = np.array([math.cos(start.theta), math.sin(start.theta)])
        turn = -1.0 if direction == "cw" else 1.0
        side = np.array([-heading[1], heading[0]]) * turn
        corner = np.array([start.x, start.y])
        for edge in (heading, side, -heading, -side):
            t = np.linspace(0.0, side_m, samples)[:, None]
            points = corner + t * edge
            cols = np.floor((points[:, 0] - grid.origin_x_m) / grid.cell_size_m).astype(int)
            rows = np.floor((points[:, 1] - grid.origin_y_m) / grid.cell_size_m).astype(int)
            inside = (rows >= 0) & (rows < h) & (cols >= 0) & (cols < w)
            hit = np.zeros(len(points), dtype=bool)
            hit[inside] = near[rows[inside], cols[inside]]
            if hit.any():
                k = int(np.argmax(hit))
                return SquareBlocked(direction, float(points[k, 0]), float(points[k, 1]))
            corner = corner + side_m * edge
    return None
