"""`botlab eval`: accuracy of SLAM and of odometry alone against ground truth.

    botlab eval sim --world maze --duration 180 --seed 1 [--out DIR]
    botlab eval log RUN.lcm [--out DIR]
    botlab eval relations TRAJECTORY.tum --relations FILE
    botlab eval reference LOG [LOG ...]

`reference` runs SLAM with no options on CARMEN logs whose laser lines carry a reference
trajectory (the Radish "corrected" logs) and prints, per log, ATE after SE(2) alignment, the
relation errors between consecutive scans and across loops (mean, share over 0.5 m), scans/s
and the loop closures accepted and rejected (`server.eval.reference`).

ATE is reported without alignment (SLAM starts at the true start pose, so this is the honest
figure) and, beside it, after the best SE(2) alignment. The relation metric (Kümmerle et al.
2009) uses relations 1 s apart made from the ground truth (or a relations file).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path

from bot.world import World
from botlab.types import OccupancyGrid, Pose2D
from server.eval.metrics import (
    OCCUPIED_LOG_ODDS,
    Relation,
    align_se2,
    associate,
    ate,
    format_relations,
    loop_relations_from_truth,
    published_cells,
    read_relations,
    relation_metric,
    relations_from_truth,
    wall_agreement,
)
from server.slam.cli import add_slam_options, build_config
from server.slam.config import MAEBOT_NODE
from server.slam.mapio import read_tum, write_map, write_tum


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="eval_command", required=True, metavar="SOURCE")
    sim = sub.add_parser("sim", help="drive the fake bot in process along a scripted route")
    sim.add_argument("--world", default="maze", help="shipped world name or map YAML")
    sim.add_argument("--duration", type=float, default=180.0, help="sim time to drive, s")
    sim.add_argument("--out", type=Path, default=None, help="write plot, map, trajectories")
    sim.add_argument(
        "--drive",
        choices=["random", "figure-eights"],
        default="random",
        help="random: a route through random goals; figure-eights: the office world's corridor "
        "loops (`--laps` of them; the drive ends with the laps or --duration)",
    )
    sim.add_argument("--laps", type=int, default=2, help="figure eights to drive (office)")
    add_slam_options(sim)
    lcm_log = sub.add_parser("log", help="run SLAM on a recorded LCM log with TRUE_POSE")
    lcm_log.add_argument("log", type=Path)
    lcm_log.add_argument("--out", type=Path, default=None)
    add_slam_options(lcm_log)
    rel = sub.add_parser("relations", help="relation metric of a TUM trajectory")
    rel.add_argument("trajectory", type=Path, help="TUM trajectory file")
    rel.add_argument("--relations", type=Path, required=True, help="t1 t2 x y z roll pitch yaw")
    ref = sub.add_parser(
        "reference", help="SLAM on CARMEN logs with a reference trajectory (Radish corrected)"
    )
    ref.add_argument("logs", type=Path, nargs="+", help="CARMEN logs (laser poses = reference)")
    ref.add_argument("--param", action="append", default=[], metavar="NAME=VALUE")
    ref.add_argument(
        "--drop-odometry",
        action="store_true",
        help="remove the logs' odometry first: map by scan matching alone",
    )


def run(args: argparse.Namespace) -> int:
    try:
        if args.eval_command == "sim":
            return _run_sim(args)
        if args.eval_command == "log":
            return _run_log(args)
        if args.eval_command == "reference":
            return _run_reference(args)
        return _run_relations(args)
    except (OSError, ValueError) as exc:
        sys.stderr.write(f"botlab eval: {exc}\n")
        return 2


def _run_sim(args: argparse.Namespace) -> int:
    from bot.world import load_world
    from server.eval.sim import run_sim

    seed = 0 if args.seed is None else args.seed
    config = build_config(MAEBOT_NODE, args)
    world = load_world(args.world)
    route = None
    if args.drive == "figure-eights":
        from bot.sim.office_drive import figure_eights

        route = figure_eights(args.laps)
    sys.stderr.write(f"driving {args.world} for {args.duration:.0f} s of sim time (seed {seed})\n")
    result = run_sim(world, duration_s=args.duration, seed=seed, config=config, route=route)
    sys.stdout.write(
        f"world {args.world}, {args.duration:.0f} s, seed {seed}: {len(result.slam)} scans, "
        f"{result.collisions} collisions, SLAM counters {vars(result.stats)}\n"
    )
    _report(result.slam, result.odometry, result.truth, args.out, result.grid, world=world)
    return 0


def _run_log(args: argparse.Namespace) -> int:
    from server.slam.backend import make_slam
    from server.slam.graphslam import GraphSlam
    from server.slam.logs import read_lcm_log

    log = read_lcm_log(args.log)
    if not log.truth:
        raise ValueError(f"{args.log} has no TRUE_POSE messages")
    slam = make_slam(build_config(log.config, args))
    estimate, odometry = [], []
    first = next((r for r in log.records if r.odom is not None and r.truth is not None), None)
    if first is None or first.odom is None or first.truth is None:
        raise ValueError(f"{args.log}: no scan with both odometry and truth")
    # Express odometry in the truth frame from the first scan on (SLAM starts there too).
    to_world = first.truth.compose(first.odom.inverse())
    for record in log.records:
        if record.odom is None:
            continue
        odom = to_world.compose(record.odom)
        estimate.append(slam.update(record.scan, odom))
        odometry.append(odom)
    if isinstance(slam, GraphSlam):
        estimate = slam.trajectory()
    _report(estimate, odometry, log.truth, args.out, slam.occupancy_grid())
    return 0


def _run_reference(args: argparse.Namespace) -> int:
    from server.eval.reference import format_run, run_reference_log
    from server.slam.cli import parse_params
    from server.slam.logs import LogFormatError

    overrides = parse_params(args.param)
    failed = False
    for path in args.logs:
        try:
            result, _ = run_reference_log(
                path, overrides=overrides, drop_odometry=args.drop_odometry
            )
        except LogFormatError as exc:
            sys.stderr.write(f"botlab eval: {exc}\n")
            return 2
        sys.stdout.write(format_run(result) + "\n")
        sys.stdout.flush()
        failed = failed or result.failure is not None
    return 3 if failed else 0


def _run_relations(args: argparse.Namespace) -> int:
    estimate = read_tum(args.trajectory)
    result = relation_metric(estimate, read_relations(args.relations))
    sys.stdout.write(_relation_line("trajectory", result) + "\n")
    return 0


def _relation_line(name: str, r: object, label: str = "relations") -> str:
    from server.eval.metrics import RelationResult

    assert isinstance(r, RelationResult)
    return (
        f"{name:9s} {label} {r.count}: trans {r.trans_mean_m:.4f} ± {r.trans_std_m:.4f} m, "
        f"trans² {r.trans_sq_mean_m2:.6f} ± {r.trans_sq_std_m2:.6f} m², "
        f"rot {r.rot_mean_deg:.3f} ± {r.rot_std_deg:.3f}°, "
        f"rot² {r.rot_sq_mean_deg2:.4f} ± {r.rot_sq_std_deg2:.4f} deg²"
    )


def _report(
    slam: Sequence[Pose2D],
    odometry: Sequence[Pose2D],
    truth: Sequence[Pose2D],
    out: Path | None,
    grid: OccupancyGrid | None,
    world: World | None = None,
) -> None:
    lines = []
    for name, poses in (("SLAM", slam), ("odometry", odometry)):
        plain, aligned = ate(poses, truth), ate(poses, truth, align=True)
        lines.append(
            f"{name:9s} ATE (no alignment) RMSE {plain.rmse_m * 1000:.1f} mm, "
            f"mean {plain.mean_m * 1000:.1f} mm, max {plain.max_m * 1000:.1f} mm, "
            f"n {plain.count} | SE(2)-aligned RMSE {aligned.rmse_m * 1000:.1f} mm"
        )
    relations = relations_from_truth(truth, spacing_s=1.0)
    for name, poses in (("SLAM", slam), ("odometry", odometry)):
        lines.append(_relation_line(name, relation_metric(poses, relations)))
    loops = loop_relations_from_truth(truth)
    for name, poses in (("SLAM", slam), ("odometry", odometry)):
        if loops:
            lines.append(_relation_line(name, relation_metric(poses, loops), "loop relations"))
    if not loops:
        lines.append("loop relations: none (no place passed twice > 20 m apart along the path)")
    if world is not None and grid is not None:
        published = published_cells(grid)
        shares = [
            wall_agreement(
                published.cells,
                (published.origin_x_m, published.origin_y_m),
                published.cell_size_m,
                world.occupied,
                (world.origin_x_m, world.origin_y_m),
                world.resolution_m,
                occupied_above=OCCUPIED_LOG_ODDS,
                transform=transform,
            )
            for transform in (None, align_se2(associate(slam, truth)))
        ]
        lines.append(
            f"map       walls: {shares[0][0] * 100:.1f} % of {shares[0][1]} occupied cells "
            f"(p > 0.65 at {published.cell_size_m * 100:.1f} cm) within one cell of a true wall, "
            f"{shares[1][0] * 100:.1f} % after the SE(2) alignment of the trajectory"
        )
    sys.stdout.write("\n".join(lines) + "\n")
    if out is not None:
        _write_outputs(out, slam, odometry, truth, relations, grid)
        sys.stdout.write(f"wrote {out}/trajectories.png, map.*, *.tum, relations.txt\n")


def _write_outputs(
    out: Path,
    slam: Sequence[Pose2D],
    odometry: Sequence[Pose2D],
    truth: Sequence[Pose2D],
    relations: Sequence[Relation],
    grid: OccupancyGrid | None,
) -> None:
    out.mkdir(parents=True, exist_ok=True)
    write_tum(slam, out / "slam.tum")
    write_tum(odometry, out / "odometry.tum")
    write_tum(truth, out / "truth.tum")
    (out / "relations.txt").write_text(format_relations(relations))
    if grid is not None:
        write_map(grid, out / "map")
    plot_trajectories(out / "trajectories.png", slam, odometry, truth, grid)


def plot_trajectories(
    path: Path,
    slam: Sequence[Pose2D],
    odometry: Sequence[Pose2D],
    truth: Sequence[Pose2D],
    grid: OccupancyGrid | None = None,
) -> None:
    """Truth, odometry and SLAM over the SLAM map (the seed's Fig. 11), as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7, 7), dpi=120)
    xs = [p.x for seq in (slam, odometry, truth) for p in seq]
    ys = [p.y for seq in (slam, odometry, truth) for p in seq]
    if grid is not None:
        extent = (
            grid.origin_x_m,
            grid.origin_x_m + grid.width * grid.cell_size_m,
            grid.origin_y_m,
            grid.origin_y_m + grid.height * grid.cell_size_m,
        )
        image = 1.0 - (grid.cells.astype(np.float64) + 127.0) / 254.0
        ax.imshow(image, cmap="gray", origin="lower", extent=extent, vmin=0.0, vmax=1.0)
    for poses, label, style in (
        (truth, "ground truth", "k-"),
        (odometry, "odometry", "r--"),
        (slam, "SLAM", "b-"),
    ):
        ax.plot([p.x for p in poses], [p.y for p in poses], style, lw=1.2, label=label)
    if xs:
        margin = 0.5
        ax.set_xlim(min(xs) - margin, max(xs) + margin)
        ax.set_ylim(min(ys) - margin, max(ys) + margin)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.legend(loc="upper right")
    ax.set_title("Trajectories: ground truth, odometry, SLAM")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
