"""How many times faster than real time the fake bot runs on one core, with its LIDAR.

    .venv/bin/python bench/sim_rate.py [--runs 5] [--sim-seconds 60]

Drives a scripted zig-zag in the maze (physics 200 Hz, control 50 Hz, LIDAR 360 beams at 8 Hz)
and prints the median real-time factor (sim seconds per wall second) over several runs, for:
- the sim with the numba LIDAR (what tests and `botlab sim --speed 0` use; target ≥ 20×),
- baseline A: the sim without LIDAR (cost of everything else),
- baseline B: the sim with the same grid walk in plain Python (a naive per-beam ray caster),
and the ratios. Everything runs in this one process, on one thread.
"""

from __future__ import annotations

import argparse
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import statistics  # noqa: E402
import time  # noqa: E402
from unittest import mock  # noqa: E402

from bot.sim import FakeBot, SimConfig  # noqa: E402
from bot.sim import lidar as lidar_module  # noqa: E402
from bot.sim.raycast import cast_rays_python  # noqa: E402
from bot.world import World, load_world  # noqa: E402


def drive(world: World, sim_seconds: float, *, lidar: bool, seed: int) -> tuple[float, int]:
    """Real-time factor of one scripted drive, and the number of scans it produced."""
    bot = FakeBot(world, seed=seed, config=SimConfig(lidar_enabled=lidar))
    scans = 0
    start = time.perf_counter()
    k = 0
    while bot.t < sim_seconds:
        bot.command_velocity(0.3, 2.0 if (k // 10) % 2 else -1.0)
        scans += len(bot.advance(0.1).scans)
        k += 1
    wall = time.perf_counter() - start
    return bot.t / wall, scans


def rays_per_second(world: World, caster: object, repeats: int) -> float:
    """Beams per wall second of one 360-beam scan from the start pose, cast `repeats` times."""
    import numpy as np

    solid = np.ascontiguousarray(world.occupied, dtype=np.uint8)
    n = 360
    xs, ys = np.full(n, world.start.x), np.full(n, world.start.y)
    angles = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    args = (solid, world.origin_x_m, world.origin_y_m, world.resolution_m, xs, ys, angles, 6.5)
    start = time.perf_counter()
    for _ in range(repeats):
        caster(*args)  # type: ignore[operator]
    return n * repeats / (time.perf_counter() - start)


def median_rate(
    world: World, sim_seconds: float, runs: int, *, lidar: bool
) -> tuple[float, list[float], int]:
    rates, scans = [], 0
    for run in range(runs):
        rate, scans = drive(world, sim_seconds, lidar=lidar, seed=run)
        rates.append(rate)
    return statistics.median(rates), rates, scans


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    parser.add_argument("--sim-seconds", type=float, default=60.0)
    parser.add_argument("--world", default="maze")
    args = parser.parse_args()
    world = load_world(args.world)
    drive(world, 1.0, lidar=True, seed=0)  # compile (or load) the numba caster first

    # Interleaved, so that load from other processes hits both alike.
    fast_all, bare_all, scans = [], [], 0
    for run in range(args.runs):
        rate, scans = drive(world, args.sim_seconds, lidar=True, seed=run)
        fast_all.append(rate)
        bare_all.append(drive(world, args.sim_seconds, lidar=False, seed=run)[0])
    fast, bare = statistics.median(fast_all), statistics.median(bare_all)
    naive_seconds = max(2.0, args.sim_seconds / 10)
    with mock.patch.object(lidar_module, "cast_rays", cast_rays_python):
        naive, naive_all, _ = median_rate(world, naive_seconds, args.runs, lidar=True)

    fast_rays = statistics.median(
        rays_per_second(world, lidar_module.cast_rays, 2000) for _ in range(args.runs)
    )
    slow_rays = statistics.median(
        rays_per_second(world, cast_rays_python, 20) for _ in range(args.runs)
    )
    print(f"world {world.name}, {args.sim_seconds:.0f} s sim per run, {args.runs} runs, 1 thread")
    print(f"  scans per run: {scans} (360 beams each)")
    print(f"sim with numba LIDAR       : median {fast:8.1f}x real time  {_fmt(fast_all)}")
    print(f"baseline A, no LIDAR       : median {bare:8.1f}x real time  {_fmt(bare_all)}")
    print(f"baseline B, Python LIDAR   : median {naive:8.1f}x real time  {_fmt(naive_all)}")
    print(f"  ({naive_seconds:.0f} s sim per run for baseline B)")
    print(f"ratio numba / Python LIDAR : {fast / naive:6.1f}x")
    cost = 100 * (1 - fast / bare)
    print(f"ratio with / without LIDAR : {fast / bare:6.2f} (LIDAR costs {cost:.0f} %)")
    print(f"ray casting alone, numba   : median {fast_rays / 1e6:8.2f} M beams/s")
    print(f"ray casting alone, Python  : median {slow_rays / 1e6:8.4f} M beams/s")
    print(f"ratio numba / Python rays  : {fast_rays / slow_rays:6.0f}x")
    verdict = "meets" if fast >= 20 else "MISSES"
    print(f"target >= 20x real time    : {verdict} ({fast:.0f}x)")


def _fmt(rates: list[float]) -> str:
    return "[" + ", ".join(f"{r:.0f}" for r in rates) + "]"


if __name__ == "__main__":
    main()
