"""Cost of one 3D-view scene refresh with full trajectories (3 sources x 20 000 points).

Baseline: converting every trajectory point to line segments on each refresh (what a naive
view does). Measured: `Viz3D.refresh()` (thins the traces to `trajectory_max_segments` before
converting, and redraws them at about 1 Hz), with viser replaced by a stub so that only our
work is timed. Prints medians and the ratio.
"""

from __future__ import annotations

import statistics
import time
from unittest import mock

import numpy as np

from botlab.types import LidarScan, OccupancyGrid, Pose2D
from server.feed.viz3d import Viz3D, polyline_segments
from server.station.state import GroundState

N_POINTS = 20_000
SOURCES = ("slam", "odometry", "truth")
REPEATS = 50


def make_state() -> GroundState:
    state = GroundState(trajectory_max_points=N_POINTS)
    th = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    with state.lock:
        state.set_map(OccupancyGrid(np.zeros((400, 400), np.int8), -5.0, -5.0, 0.025, 0.0))
        for i in range(N_POINTS):
            for s in SOURCES:
                state.set_pose(s, Pose2D(0.03 * i, 0.01 * i, 0.0, float(i)))  # type: ignore[arg-type]
        state.scan = LidarScan(0.0, np.ones(360), th, np.zeros(360), np.zeros(360))
        state.scan_pose = Pose2D(0.0, 0.0, 0.0, 0.0)
    return state


def step(state: GroundState, k: int) -> None:
    th = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    with state.lock:
        for s in SOURCES:
            state.set_pose(s, Pose2D(1e3 + k, 0.0, 0.0, 1e5 + k))  # type: ignore[arg-type]
        state.scan = LidarScan(k + 1.0, np.ones(360), th, np.zeros(360), np.zeros(360))


def baseline(state: GroundState) -> list[float]:
    times = []
    for k in range(REPEATS):
        step(state, k)
        t0 = time.perf_counter()
        for s in SOURCES:
            pts = state.trajectory(s)  # type: ignore[arg-type]
            xy = np.array([(p[1], p[2]) for p in pts], dtype=np.float64)
            polyline_segments(xy, 0.01)
        times.append(time.perf_counter() - t0)
    return times


def measured(state: GroundState) -> list[float]:
    viz = Viz3D(state, lambda *_: None, port=0)
    viz._server = mock.MagicMock()
    viz._robot = mock.MagicMock()
    viz.refresh()  # the first refresh sends the map image
    times = []
    for k in range(REPEATS):
        step(state, REPEATS + k)
        t0 = time.perf_counter()
        viz.refresh()
        times.append(time.perf_counter() - t0)
    return times


def main() -> None:
    state = make_state()
    base, ours = baseline(state), measured(state)
    b_med, o_med = statistics.median(base), statistics.median(ours)
    # the traces are redrawn on one refresh in five: the mean is the fair per-refresh cost
    b_mean, o_mean = statistics.fmean(base), statistics.fmean(ours)
    n = f"{len(SOURCES)} x {N_POINTS}"
    print(f"baseline (all {n} points): median {b_med * 1e3:.2f} ms, mean {b_mean * 1e3:.2f} ms")
    print(
        f"Viz3D.refresh():                 median {o_med * 1e3:.2f} ms, mean {o_mean * 1e3:.2f} ms"
    )
    print(f"ratio baseline / refresh: median {b_med / o_med:.1f}x, mean {b_mean / o_mean:.1f}x")
    print(f"at 5 Hz: {o_mean * 5 * 100:.2f} % of one core (baseline {b_mean * 5 * 100:.1f} %)")


if __name__ == "__main__":
    main()
