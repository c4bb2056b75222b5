"""Compile the SLAM kernels into numba's cache (`python -m server.slam.warmup`).

`make venv` runs this once after installing, so that the first `botlab slam run` or SLAM node
loads compiled kernels instead of compiling them (seconds of JIT). Both methods run a few
scans of a made-up room; nothing is written but numba's cache files.
"""

from __future__ import annotations

import math

import numpy as np

from botlab.types import LidarScan, Pose2D
from server.slam.backend import make_slam
from server.slam.config import MAEBOT_NODE


def _room_scan(x_m: float, t_s: float, beams: int = 180) -> LidarScan:
    """A scan from (x, 0) in a 6 m x 4 m box with a pillar: ranges by ray-box intersection."""
    thetas = np.linspace(0.0, 2 * math.pi, beams, endpoint=False)
    c, s = np.cos(thetas), np.sin(thetas)
    with np.errstate(divide="ignore"):
        tx = np.where(c > 0, (3.0 - x_m) / c, np.where(c < 0, (-3.0 - x_m) / c, np.inf))
        ty = np.where(s > 0, 2.0 / s, np.where(s < 0, -2.0 / s, np.inf))
    ranges = np.minimum(tx, ty)
    pillar = np.abs(thetas - 0.6) < 0.05
    ranges[pillar] = np.minimum(ranges[pillar], 1.5)
    return LidarScan(t_s, ranges, thetas, np.full(beams, t_s))


def warm_up() -> None:
    """Run both methods (and the grid search, the fit and a loop verification) briefly."""
    for method in ("graph", "rmhc"):
        config = MAEBOT_NODE.with_overrides(
            {"method": method, "map_size_pixels": "400", "map_size_meters": "10"}
        )
        slam = make_slam(config, initial_pose=Pose2D())
        for k in range(12):
            t = 0.5 * k
            x = 0.1 * k if k < 6 else 0.6 - 0.1 * (k - 6)
            slam.update(_room_scan(x, t), Pose2D(x * 1.2, 0.0, 0.0, t))
        slam.occupancy_grid(factor=2)
    from server.slam.graphslam import GraphSlam, verify_loop
    from server.slam.matcher import Window

    graph = make_slam(MAEBOT_NODE, initial_pose=Pose2D())
    assert isinstance(graph, GraphSlam)
    for k in range(3):
        graph.update(_room_scan(0.0, float(k)), Pose2D(t=float(k)))
    hits = graph.keyframes[0].hits
    verify_loop(graph.rendered_map(), hits, (0.05, 0.0, 0.0), Window(0.3, 0.1), graph.config.graph)


if __name__ == "__main__":
    warm_up()
