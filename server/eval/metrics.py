"""Trajectory error metrics: ATE and the relation metric of Kümmerle et al. 2009.

ATE (absolute trajectory error): each estimated pose is paired with the true pose at its time
(truth interpolated), and the position errors summarised as RMSE, mean and max. By default no
alignment is applied: a SLAM run started at the true start pose is judged in the true frame,
which is the honest figure. `align_se2` gives the best rigid alignment (rotation + translation,
Umeyama/Kabsch in 2-D) for comparison.

Relation metric (R. Kümmerle et al., "On measuring the accuracy of SLAM algorithms",
Autonomous Robots 27(4), 2009): for each relation (t1, t2, true motion δ in the frame of the
pose at t1), the estimated motion ε = x1⁻¹ ⊕ x2 is compared with δ; the error is δ⁻¹ ⊕ ε,
reported as the mean ± std of its translation norm (m) and of its absolute rotation (deg),
and of their squares.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from botlab.pose_timeline import PoseTimeline
from botlab.types import OccupancyGrid, Pose2D, wrap_angle


@dataclass(frozen=True)
class AteResult:
    """Absolute trajectory error.

    Attributes:
        rmse_m: Root mean square of the position errors, m.
        mean_m: Mean position error, m.
        max_m: Largest position error, m.
        heading_rmse_rad: RMS heading error, rad.
        count: Poses paired with the truth.
        aligned: Whether an SE(2) alignment was applied first.
    """

    rmse_m: float
    mean_m: float
    max_m: float
    heading_rmse_rad: float
    count: int
    aligned: bool = False


@dataclass(frozen=True)
class Relation:
    """The true motion from the pose at t1 to the pose at t2, in t1's frame (m, rad)."""

    t1: float
    t2: float
    x: float
    y: float
    theta: float


@dataclass(frozen=True)
class RelationResult:
    """Relation-metric summary (Kümmerle et al. 2009).

    Attributes:
        trans_mean_m, trans_std_m: Translational error norm, m.
        trans_sq_mean_m2, trans_sq_std_m2: Its square, m².
        rot_mean_deg, rot_std_deg: Absolute rotational error, deg.
        rot_sq_mean_deg2, rot_sq_std_deg2: Its square, deg².
        count: Relations evaluated (those whose two times the estimate covers).
    """

    trans_mean_m: float
    trans_std_m: float
    trans_sq_mean_m2: float
    trans_sq_std_m2: float
    rot_mean_deg: float
    rot_std_deg: float
    rot_sq_mean_deg2: float
    rot_sq_std_deg2: float
    count: int


def timeline_of(poses: Sequence[Pose2D], max_gap_s: float = 1.0) -> PoseTimeline:
    """A timeline of poses (sorted by time; repeated times keep the first)."""
    timeline = PoseTimeline(max_gap_s=max_gap_s, max_extrapolation_s=0.05)
    for pose in sorted(poses, key=lambda p: p.t):
        timeline.append(pose)
    return timeline


def associate(
    estimate: Sequence[Pose2D], truth: Sequence[Pose2D], max_gap_s: float = 1.0
) -> list[tuple[Pose2D, Pose2D]]:
    """Pair each estimated pose with the truth interpolated at its time (unpaired dropped)."""
    truth_line = timeline_of(truth, max_gap_s)
    pairs = []
    for pose in estimate:
        true = truth_line.at(pose.t)
        if true is not None:
            pairs.append((pose, true))
    return pairs


def align_se2(pairs: Sequence[tuple[Pose2D, Pose2D]]) -> Pose2D:
    """The rigid motion T minimising Σ |T·p_est − p_true|² (2-D Kabsch); apply with T.compose."""
    if len(pairs) < 2:
        return Pose2D()
    est = np.array([(e.x, e.y) for e, _ in pairs])
    true = np.array([(t.x, t.y) for _, t in pairs])
    mu_e, mu_t = est.mean(axis=0), true.mean(axis=0)
    a, b = est - mu_e, true - mu_t
    cross = float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]))
    dot = float(np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1]))
    theta = math.atan2(cross, dot)
    c, s = math.cos(theta), math.sin(theta)
    tx = mu_t[0] - (c * mu_e[0] - s * mu_e[1])
    ty = mu_t[1] - (s * mu_e[0] + c * mu_e[1])
    return Pose2D(tx, ty, theta)


def ate(
    estimate: Sequence[Pose2D],
    truth: Sequence[Pose2D],
    *,
    align: bool = False,
    max_gap_s: float = 1.0,
) -> AteResult:
    """ATE of `estimate` against `truth` (paired by time, truth interpolated).

    Raises:
        ValueError: when no estimated pose falls inside the truth's time span.
    """
    pairs = associate(estimate, truth, max_gap_s)
    if not pairs:
        raise ValueError("no estimated pose overlaps the ground truth in time")
    if align:
        transform = align_se2(pairs)
        pairs = [(transform.compose(e), t) for e, t in pairs]
    errors = np.array([math.hypot(e.x - t.x, e.y - t.y) for e, t in pairs])
    headings = np.array([wrap_angle(e.theta - t.theta) for e, t in pairs])
    return AteResult(
        rmse_m=float(np.sqrt(np.mean(errors**2))),
        mean_m=float(np.mean(errors)),
        max_m=float(np.max(errors)),
        heading_rmse_rad=float(np.sqrt(np.mean(headings**2))),
        count=len(pairs),
        aligned=align,
    )


def relation_errors(
    estimate: Sequence[Pose2D], relations: Sequence[Relation], max_gap_s: float = 1.0
) -> tuple[np.ndarray, np.ndarray]:
    """Per relation: (translation error norm m, absolute rotation error rad), (K,) each."""
    line = timeline_of(estimate, max_gap_s)
    trans, rot = [], []
    for rel in relations:
        p1, p2 = line.at(rel.t1), line.at(rel.t2)
        if p1 is None or p2 is None:
            continue
        motion = p2.relative_to(p1)
        error = motion.relative_to(Pose2D(rel.x, rel.y, rel.theta))
        trans.append(math.hypot(error.x, error.y))
        rot.append(abs(wrap_angle(error.theta)))
    return np.array(trans), np.array(rot)


def relation_metric(
    estimate: Sequence[Pose2D], relations: Sequence[Relation], max_gap_s: float = 1.0
) -> RelationResult:
    """The Kümmerle et al. 2009 summary over `relations`.

    Raises:
        ValueError: when no relation falls inside the estimate's time span.
    """
    trans, rot = relation_errors(estimate, relations, max_gap_s)
    if trans.size == 0:
        raise ValueError("no relation falls inside the estimated trajectory")
    rot_deg = np.degrees(rot)
    return RelationResult(
        trans_mean_m=float(trans.mean()),
        trans_std_m=float(trans.std()),
        trans_sq_mean_m2=float((trans**2).mean()),
        trans_sq_std_m2=float((trans**2).std()),
        rot_mean_deg=float(rot_deg.mean()),
        rot_std_deg=float(rot_deg.std()),
        rot_sq_mean_deg2=float((rot_deg**2).mean()),
        rot_sq_std_deg2=float((rot_deg**2).std()),
        count=int(trans.size),
    )


def relations_from_truth(
    truth: Sequence[Pose2D], *, spacing_s: float = 1.0, max_span_s: float | None = None
) -> list[Relation]:
    """Relations between true poses `spacing_s` apart (consecutive pairs of a resampling).

    Args:
        truth: True poses in time order.
        spacing_s: Time between the two poses of a relation, s.
        max_span_s: Stop after this much time from the first pose (None: all).
    """
    line = timeline_of(truth)
    if len(line) < 2:
        return []
    poses = line.poses()
    t0, t_end = poses[0].t, poses[-1].t
    if max_span_s is not None:
        t_end = min(t_end, t0 + max_span_s)
    relations = []
    t = t0
    while t + spacing_s <= t_end + 1e-9:
        a, b = line.at(t), line.at(t + spacing_s)
        if a is not None and b is not None:
            d = b.relative_to(a)
            relations.append(Relation(t, t + spacing_s, d.x, d.y, d.theta))
        t += spacing_s
    return relations


def loop_relations_from_truth(
    truth: Sequence[Pose2D],
    *,
    spacing_s: float = 1.0,
    max_distance_m: float = 2.0,
    min_path_m: float = 20.0,
) -> list[Relation]:
    """Loop relations: true poses sampled every `spacing_s`, paired when they are less than
    `max_distance_m` apart in space but more than `min_path_m` apart along the path.

    One relation per pose and revisit: of each run of consecutive later samples that qualify,
    the nearest in space. These relations measure whether SLAM puts a place it passes twice
    in the same spot (what loop closure is for); odometry and pure scan matching drift here.
    """
    line = timeline_of(truth)
    if len(line) < 2:
        return []
    poses = line.poses()
    times = np.arange(poses[0].t, poses[-1].t + 1e-9, spacing_s)
    samples = [p for p in (line.at(float(t)) for t in times) if p is not None]
    if len(samples) < 2:
        return []
    xy = np.array([(p.x, p.y) for p in samples])
    step = np.hypot(*np.diff(xy, axis=0).T)
    path = np.concatenate([[0.0], np.cumsum(step)])
    relations = []
    for i, a in enumerate(samples):
        later = np.arange(i + 1, len(samples))
        ok = (np.hypot(*(xy[later] - xy[i]).T) < max_distance_m) & (
            path[later] - path[i] > min_path_m
        )
        if not ok.any():
            continue
        runs = np.split(later[ok], np.flatnonzero(np.diff(later[ok]) > 1) + 1)
        for run in runs:
            j = int(run[np.argmin(np.hypot(*(xy[run] - xy[i]).T))])
            d = samples[j].relative_to(a)
            relations.append(Relation(a.t, samples[j].t, d.x, d.y, d.theta))
    return relations


def wall_agreement(
    grid_cells: npt.NDArray[np.int8],
    grid_origin_m: tuple[float, float],
    grid_cell_m: float,
    world_solid: npt.NDArray[np.bool_],
    world_origin_m: tuple[float, float],
    world_cell_m: float,
    *,
    occupied_above: int = 0,
    transform: Pose2D | None = None,
) -> tuple[float, int]:
    """Share of the SLAM map's occupied cells within one cell of a true wall.

    A SLAM cell (int8 log-odds > `occupied_above`) agrees when its centre lies within one SLAM
    cell of a solid cell of the world (distance to the solid cell's area). Cells off the
    world's image count as disagreeing. `transform` (e.g. `align_se2` of the trajectory)
    maps SLAM-map points into the world first; None takes the map frame as the world's.

    Returns:
        (share in [0, 1], number of occupied SLAM cells).
    """
    from scipy import ndimage

    dist = ndimage.distance_transform_edt(~world_solid) * world_cell_m
    rows, cols = np.nonzero(grid_cells > occupied_above)
    if rows.size == 0:
        return 0.0, 0
    x = grid_origin_m[0] + (cols + 0.5) * grid_cell_m
    y = grid_origin_m[1] + (rows + 0.5) * grid_cell_m
    if transform is not None:
        c, s = math.cos(transform.theta), math.sin(transform.theta)
        x, y = transform.x + c * x - s * y, transform.y + s * x + c * y
    wc = np.floor((x - world_origin_m[0]) / world_cell_m).astype(np.int64)
    wr = np.floor((y - world_origin_m[1]) / world_cell_m).astype(np.int64)
    inside = (wr >= 0) & (wc >= 0) & (wr < world_solid.shape[0]) & (wc < world_solid.shape[1])
    near = np.zeros(rows.size, dtype=bool)
    near[inside] = dist[wr[inside], wc[inside]] - world_cell_m / 2 <= grid_cell_m
    return float(near.mean()), int(rows.size)


OCCUPIED_LOG_ODDS = 38
"""int8 log-odds above which a cell is occupied as ROS map_server reads a map (p > 0.65)."""


def published_cells(grid: OccupancyGrid, cell_m: float = 0.025) -> OccupancyGrid:
    """The grid merged to about `cell_m` cells, the most occupied of each block kept (the
    MBot's 2.5 cm, as the SLAM node publishes it)."""
    f = max(1, round(cell_m / grid.cell_size_m))
    h, w = grid.height // f * f, grid.width // f * f
    cells = grid.cells[:h, :w].reshape(h // f, f, w // f, f).max(axis=(1, 3))
    return OccupancyGrid(cells, grid.origin_x_m, grid.origin_y_m, f * grid.cell_size_m, grid.t)


def format_relations(relations: Sequence[Relation]) -> str:
    """Relations as file text: `t1 t2 x y z roll pitch yaw` per line."""
    return "".join(
        f"{r.t1:.6f} {r.t2:.6f} {r.x:.6f} {r.y:.6f} 0 0 0 {r.theta:.6f}\n" for r in relations
    )


def parse_relations(text: str) -> list[Relation]:
    """Parse a relations file (`t1 t2 x y z roll pitch yaw`; # comments).

    Raises:
        ValueError: for a line without eight numbers.
    """
    relations = []
    for number, line in enumerate(text.splitlines(), start=1):
        line = line.strip()
        if not line or line.startswith("#"):
            continue
        parts = line.split()
        if len(parts) < 8:
            raise ValueError(f"relations line {number}: expected 8 numbers, got {len(parts)}")
        t1, t2, x, y, _z, _roll, _pitch, yaw = (float(v) for v in parts[:8])
        relations.append(Relation(t1, t2, x, y, yaw))
    return relations


def read_relations(path: Path) -> list[Relation]:
    """Read a relations file."""
    return parse_relations(path.read_text())
