"""`botlab calibrate`: UMBmark odometry calibration (c_L, c_R, track), fake or real bot.

    botlab calibrate                                  # fake bot, square world, 5 runs each way
    botlab calibrate --runs 5 --passes 2 --seed 3 --apply-to-url udpm://239.255.76.67:7667?ttl=0
    botlab calibrate --bot-url udpm://239.255.76.67:7667?ttl=0 --apply      # a bot on LCM
    botlab calibrate --measurements runs.csv --c-left 1 --c-right 1 --track 0.080

Without `--bot-url`/`--measurements` the squares are driven on an in-process fake bot with its
own motion commands, the true ends come from ground truth, and the report shows E_max,syst before
and after. `--bot-url` drives the squares on a running bot over LCM (MOTION_CMD, MBOT_ODOMETRY;
the factors in force are read from ODOMETRY_STATUS): before each run you put the robot on its
start mark and press Enter, after it you type the measured end "x y" (m, start frame); with
`--truth-from-lcm` (`botlab sim`) the ends come from TRUE_POSE and nothing is asked. With
`--measurements` the runs come from a file: one line per run,
`direction,true_x_m,true_y_m[,odometry_x_m,odometry_y_m]` (direction cw or ccw; `#` starts a
comment), and `--c-left/--c-right/--track` give the factors the bot used. `--apply-to-url` (or
`--apply` with `--bot-url`) publishes the new factors on ODOMETRY_CONFIG and waits until
ODOMETRY_STATUS shows them in force (gyrodometry is left enabled).
"""

from __future__ import annotations

import argparse
import logging
import math
import sys
from pathlib import Path
from typing import cast

from bot.calibration.node import BusSquareDriver
from bot.calibration.procedure import measure_runs
from bot.calibration.umbmark import (
    CalibrationError,
    CalibrationResult,
    Direction,
    SquareRun,
    UmbmarkErrors,
    calibrate,
)
from botlab.bus import Bus

log = logging.getLogger(__name__)


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--world", default="square", help="world of the fake bot (default square)")
    parser.add_argument("--runs", type=int, default=5, help="runs per direction (default 5)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the fake bot (default 0)")
    parser.add_argument("--side", type=float, default=1.0, help="side of the square, m (default 1)")
    parser.add_argument(
        "--passes",
        type=int,
        default=2,
        help="calibration passes; each refines the last one's factors (default 2)",
    )
    parser.add_argument(
        "--measurements",
        type=Path,
        default=None,
        help="CSV of measured runs of a real bot: direction,true_x_m,true_y_m[,odo_x,odo_y]",
    )
    parser.add_argument(
        "--bot-url",
        default=None,
        metavar="LCM_URL",
        help="drive the squares on the bot at this LCM URL (real bot: you type the measured ends)",
    )
    parser.add_argument(
        "--truth-from-lcm",
        action="store_true",
        help="with --bot-url: take the true ends from TRUE_POSE (botlab sim), ask nothing",
    )
    parser.add_argument(
        "--apply", action="store_true", help="with --bot-url: send the factors to that bot"
    )
    parser.add_argument("--c-left", type=float, default=1.0, help="c_L in force (--measurements)")
    parser.add_argument("--c-right", type=float, default=1.0, help="c_R in force (--measurements)")
    parser.add_argument("--track", type=float, default=0.080, help="track in force, m")
    parser.add_argument(
        "--apply-to-url",
        default=None,
        metavar="LCM_URL",
        help="publish the factors on ODOMETRY_CONFIG at this LCM URL and wait for ODOMETRY_STATUS",
    )
    parser.add_argument(
        "--confirm-timeout",
        type=float,
        default=5.0,
        help="seconds to wait for ODOMETRY_STATUS to show the factors (default 5)",
    )


def run(args: argparse.Namespace) -> int:
    try:
        if args.measurements:
            result = _from_measurements(args)
        elif args.bot_url:
            result = _over_bus(args)
        else:
            result = _on_fake_bot(args)
    except (CalibrationError, OSError, RuntimeError) as exc:
        log.error("calibration failed: %s", exc)
        return 2
    url = args.bot_url if args.apply and args.bot_url else args.apply_to_url
    if url:
        return _apply(url, result, args.confirm_timeout)
    return 0


def _on_fake_bot(args: argparse.Namespace) -> CalibrationResult:
    from bot.calibration.sim import UmbmarkConfig, apply_calibration, benchmark, run_umbmark
    from bot.sim import FakeBot
    from bot.sim.fakebot import SimConfig
    from bot.world import WorldError, load_world

    if args.passes < 1:
        raise CalibrationError(f"--passes must be ≥ 1, got {args.passes}")
    try:
        world = load_world(args.world)
    except WorldError as exc:
        raise CalibrationError(str(exc)) from exc
    bot = FakeBot(world, seed=args.seed, config=SimConfig(lidar_enabled=False))
    _write(
        f"UMBmark on the fake bot: world {args.world}, seed {args.seed}, "
        f"{args.runs} runs each way, L = {args.side:.3f} m\n"
    )
    first = result = run_umbmark(bot, runs=args.runs, side_m=args.side)
    _write(_errors_line("before", first.errors))
    for n in range(2, args.passes + 1):
        apply_calibration(bot, result)
        result = run_umbmark(bot, runs=args.runs, side_m=args.side)
        _write(_errors_line(f"pass {n}", result.errors))
    apply_calibration(bot, result)
    after = benchmark(bot, UmbmarkConfig(runs=args.runs, side_m=args.side))
    _write(_errors_line("after", after))
    ratio = first.errors.e_max_syst_m / max(after.e_max_syst_m, 1e-9)
    _write(f"E_max,syst reduced {ratio:.0f}×\n")
    _write(_factors_text(first, result))
    plant = bot.config.plant
    mean_d = 0.5 * (plant.wheel_diameter_left_m + plant.wheel_diameter_right_m)
    nominal_d = bot.onboard.odometry.config.wheel_diameter_m
    _write(
        f"sim truth   c_L {plant.wheel_diameter_left_m / mean_d:.6f}  "
        f"c_R {plant.wheel_diameter_right_m / mean_d:.6f}  "
        f"track {plant.track_m * nominal_d / mean_d:.6f} m  (D/D_mean; track at the mean scale)\n"
    )
    return result


def _from_measurements(args: argparse.Namespace) -> CalibrationResult:
    runs = read_runs(args.measurements)
    result = calibrate(
        runs, side_m=args.side, c_left=args.c_left, c_right=args.c_right, track_m=args.track
    )
    _write(f"UMBmark from {args.measurements}: {len(runs)} runs, L = {args.side:.3f} m\n")
    _write(_errors_line("measured", result.errors))
    _write(_factors_text(result, result))
    return result


def _over_bus(args: argparse.Namespace) -> CalibrationResult:
    bus = Bus(args.bot_url)
    try:
        driver = BusSquareDriver(bus)
        force = driver.settings()
        _write(
            f"UMBmark on the bot at {args.bot_url}: {args.runs} runs each way, "
            f"L = {args.side:.3f} m; in force c_L {force.c_left:g}, c_R {force.c_right:g}, "
            f"track {force.track_m:g} m\n"
        )
        ask = None if args.truth_from_lcm else input
        runs = measure_runs(driver, runs=args.runs, side_m=args.side, ask=ask)
    finally:
        bus.stop()
    result = calibrate(
        runs,
        side_m=args.side,
        c_left=force.c_left,
        c_right=force.c_right,
        track_m=force.track_m,
    )
    _write(_errors_line("measured", result.errors))
    _write(_factors_text(result, result))
    return result


def read_runs(path: Path) -> list[SquareRun]:
    """Runs from a CSV: `direction,true_x_m,true_y_m[,odometry_x_m,odometry_y_m]` per line.

    Raises:
        CalibrationError: on a line that does not parse.
    """
    runs = []
    for number, raw in enumerate(path.read_text().splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        fields = [f.strip() for f in line.split(",")]
        direction = fields[0].lower()
        if direction in ("direction", "dir"):
            continue
        try:
            if direction not in ("cw", "ccw") or len(fields) not in (3, 5):
                raise ValueError("want direction (cw|ccw) and 2 or 4 numbers")
            values = [float(f) for f in fields[1:]]
        except ValueError as exc:
            raise CalibrationError(f"{path}:{number}: {exc}: {raw!r}") from exc
        runs.append(SquareRun(cast(Direction, direction), *values))
    return runs


def _errors_line(label: str, e: UmbmarkErrors) -> str:
    return (
        f"{label:<10}  E_max,syst {e.e_max_syst_m:.4f} m   "
        f"CW centre ({e.cw_m[0]:+.4f}, {e.cw_m[1]:+.4f}) m   "
        f"CCW centre ({e.ccw_m[0]:+.4f}, {e.ccw_m[1]:+.4f}) m   spread {e.spread_m:.4f} m\n"
    )


def _factors_text(first: CalibrationResult, final: CalibrationResult) -> str:
    c_l, c_r, b = first.previous
    return (
        f"pass 1      α {math.degrees(first.alpha_rad):+.3f}° per turn (type A, track)   "
        f"β {math.degrees(first.beta_rad):+.3f}° per leg (type B, diameters)   "
        f"E_d {first.e_d:.6f}   E_b {first.e_b:.6f}\n"
        f"factors     c_L {final.c_left:.6f}  c_R {final.c_right:.6f}  "
        f"track {final.track_m:.6f} m   (were {c_l:g}, {c_r:g}, {b:g} m)\n"
    )


def _apply(url: str, result: CalibrationResult, timeout_s: float) -> int:
    """Send the factors to the bot at `url` and wait until ODOMETRY_STATUS shows them."""
    try:
        bus = Bus(url)
    except RuntimeError as exc:
        log.error("%s", exc)
        return 2
    try:
        driver = BusSquareDriver(bus, timeout_s=timeout_s)
        driver.set_factors(result.c_left, result.c_right, result.track_m)
    except CalibrationError:
        log.error("sent on ODOMETRY_CONFIG at %s, but no ODOMETRY_STATUS showed them in force", url)
        return 1
    finally:
        bus.stop()
    _write(f"applied: ODOMETRY_STATUS at {url} shows the new factors\n")
    return 0


def _write(text: str) -> None:
    sys.stdout.write(text)
    sys.stdout.flush()
