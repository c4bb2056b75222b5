"""What UMBmark calibration buys the fake bot: return error and 3-minute maze-tour odometry ATE.

    .venv/bin/python bench/calibration.py [--seeds 3] [--duration 180]

Calibrates the fake bot in the `square` world (UMBmark, 5 runs each way, two passes), then drives
the scripted maze tour (`bot.sim.tour`, steered on ground truth) for `--duration` sim seconds per
seed with the uncalibrated odometry (the baseline: the fake bot's defaults) and with the
calibrated one, both with gyrodometry (the default) and wheels only. Prints medians over the
seeds and the baseline/calibrated ratio.

Wheels only, the tour's abrupt velocity steps make the wheels slip (a systematic heading error
the gyro catches and UMBmark cannot see), which happens to cancel part of the uncalibrated
bot's error: that row shows why the bot keeps gyrodometry on.
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time

from bot.calibration.sim import apply_calibration, benchmark, run_umbmark
from bot.calibration.umbmark import CalibrationResult
from bot.sim import FakeBot
from bot.sim.fakebot import SimConfig
from bot.sim.tour import drive_tour, plan_tour
from bot.world import load_world
from server.eval.metrics import ate


def tour_errors(
    result: CalibrationResult | None, *, seed: int, gyro: bool, duration_s: float
) -> tuple[float, float, float]:
    """(ATE RMSE m, heading RMSE rad, |final heading error| rad) of one maze tour."""
    maze = load_world("maze")
    bot = FakeBot(maze, seed=seed, config=SimConfig(lidar_enabled=False))
    if result is not None:
        apply_calibration(bot, result)
    bot.configure_odometry(gyrodometry=gyro)
    out = drive_tour(bot, plan_tour(maze), duration_s)
    odometry = [maze.start.compose(p) for p in out.odometry]
    a = ate(odometry, out.truth)
    final = abs(math.remainder(odometry[-1].theta - out.truth[-1].theta, 2 * math.pi))
    return a.rmse_m, a.heading_rmse_rad, final


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=3, help="tour seeds (default 3)")
    parser.add_argument("--duration", type=float, default=180.0, help="tour length, sim s")
    args = parser.parse_args()
    out = sys.stdout
    t0 = time.perf_counter()
    bot = FakeBot(load_world("square"), seed=0, config=SimConfig(lidar_enabled=False))
    first = run_umbmark(bot, runs=5)
    apply_calibration(bot, first)
    second = run_umbmark(bot, runs=5)
    apply_calibration(bot, second)
    after = benchmark(bot)
    cal_s = time.perf_counter() - t0
    before_m = first.errors.e_max_syst_m
    out.write(
        f"UMBmark E_max,syst: before {before_m:.4f} m, after 1 pass "
        f"{second.errors.e_max_syst_m:.4f} m, after 2 passes {after.e_max_syst_m:.5f} m "
        f"(ratio {before_m / max(after.e_max_syst_m, 1e-9):.0f}×; "
        f"{cal_s:.1f} s wall for 30 squares)\n"
        f"factors c_L {second.c_left:.6f} c_R {second.c_right:.6f} track {second.track_m:.6f} m\n"
    )
    for gyro in (True, False):
        rows = {
            name: [
                tour_errors(res, seed=s, gyro=gyro, duration_s=args.duration)
                for s in range(args.seeds)
            ]
            for name, res in (("uncalibrated", None), ("calibrated", second))
        }
        med = {k: [statistics.median(col) for col in zip(*v, strict=True)] for k, v in rows.items()}
        base, cal = med["uncalibrated"], med["calibrated"]
        mode = "gyrodometry (default)" if gyro else "wheels only"
        out.write(f"maze tour {args.duration:.0f} s, {mode}, median of {args.seeds} seeds:\n")
        for label, i, unit in (
            ("ATE RMSE", 0, "m"),
            ("heading RMSE", 1, "rad"),
            ("final |Δθ|", 2, "rad"),
        ):
            out.write(
                f"  {label:<13} baseline {base[i]:.3f} {unit}  calibrated {cal[i]:.3f} {unit}  "
                f"ratio {base[i] / max(cal[i], 1e-9):.1f}×\n"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
