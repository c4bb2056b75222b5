"""How well the tuning assistant predicts the fake bot, and what its gains change.

    .venv/bin/python bench/workbench.py [--seeds 5] [--rule simc] [--feedforward none]

For each seed a fresh fake bot (in process, no LCM, deterministic) with motors of its own
(seed 0: the stock fake bot; others: gain 28–48 rad/s, τ 50–160 ms, deadband 0.03–0.12 per
wheel, drawn from the seed) drives the identification staircase with its default gains. Both
wheels are identified, gains proposed by the rule, and the closed loop predicted with the
default and the proposed gains. Then the bot steps to each of several speeds with each gain
set, and the measured response is compared with the prediction. Printed: the fit error (K, τ,
u₀ against the sim's true motors; τ₂ is the bot's speed filter, about 22 ms), the wall time of
the identification, RMS(measured − predicted) per step speed, and measured overshoot / settling
time with the default gains (the baseline, same run) and with the proposed ones; medians (max)
over seeds and wheels.
"""

from __future__ import annotations

import argparse
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import statistics  # noqa: E402
import time  # noqa: E402
from collections import defaultdict  # noqa: E402

import numpy as np  # noqa: E402

from bot.sim import FakeBot, SimConfig  # noqa: E402
from bot.sim.physics import PlantConfig  # noqa: E402
from bot.world import load_world  # noqa: E402
from botlab.messages import PidGains, WheelTelemetry  # noqa: E402
from server.workbench.metrics import step_metrics  # noqa: E402
from server.workbench.runs import WHEELS, Run, StaircaseSpec, wheel_traces  # noqa: E402
from server.workbench.tuning import identify_run, predict_step, tuning_proposal  # noqa: E402

DT = 0.02
SPEEDS_M_S = (0.15, 0.3, 0.45)
HOLD_S = 1.5


def hold(bot: FakeBot, level: float, duration_s: float, out: list[WheelTelemetry]) -> None:
    for _ in range(round(duration_s / DT)):
        bot.command_wheel_speeds(level, level)
        out += bot.advance(DT).telemetry


def staircase(bot: FakeBot, spec: StaircaseSpec) -> Run:
    samples: list[WheelTelemetry] = []
    hold(bot, 0.0, spec.pre_s, samples)
    start = bot.t
    for level in spec.levels_m_s:
        hold(bot, level, spec.dwell_s, samples)
    hold(bot, 0.0, spec.rest_s, samples)
    t, left, right = wheel_traces(samples, start)
    return Run("identify", "staircase", spec, start, t, left, right, bot.gains)


def step(bot: FakeBot, speed: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    samples: list[WheelTelemetry] = []
    hold(bot, 0.0, 1.0, samples)  # at rest (the wheels coast to a stop)
    start = bot.t
    hold(bot, speed, HOLD_S, samples)
    hold(bot, 0.0, 0.6, samples)
    t, left, right = wheel_traces(samples, start)
    return t, left.measured_m_s, right.measured_m_s


def plant_of(seed: int) -> PlantConfig:
    """The stock motors (seed 0) or motors drawn from the seed."""
    if seed == 0:
        return PlantConfig()
    rng = np.random.default_rng(seed)
    g, tau, band = rng.uniform(28, 48, 2), rng.uniform(0.05, 0.16, 2), rng.uniform(0.03, 0.12, 2)
    return PlantConfig(
        motor_gain_left_rad_s=g[0], motor_gain_right_rad_s=g[1], motor_tau_left_s=tau[0],
        motor_tau_right_s=tau[1], deadband_left=band[0], deadband_right=band[1],
    )  # fmt: skip


def true_motor(plant: PlantConfig, i: int) -> tuple[float, float, float]:
    """(K m/s per duty beyond the deadband, τ s, u₀) of wheel i as the bot measures it."""
    gain = (plant.motor_gain_left_rad_s, plant.motor_gain_right_rad_s)[i]
    band = (plant.deadband_left, plant.deadband_right)[i]
    tau = (plant.motor_tau_left_s, plant.motor_tau_right_s)[i]
    return gain * 0.016 / (1 - band), tau, band  # nominal 16 mm wheel


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--rule", default="simc", choices=("simc", "lambda"))
    parser.add_argument("--feedforward", default="none", choices=("none", "model", "keep"))
    args = parser.parse_args()
    world = load_world("empty")
    fit_err: dict[str, list[float]] = defaultdict(list)
    fit_s: list[float] = []
    rms: dict[tuple[str, float], list[float]] = defaultdict(list)
    figures: dict[tuple[str, str], list[float]] = defaultdict(list)
    for seed in range(args.seeds):
        plant = plant_of(seed)
        bot = FakeBot(world, seed=seed, config=SimConfig(lidar_enabled=False, plant=plant))
        default = bot.gains
        run = staircase(bot, StaircaseSpec())
        t0 = time.perf_counter()
        models = identify_run(run)
        proposal = tuning_proposal(
            models,
            default,
            rule=args.rule,
            feedforward=args.feedforward,  # type: ignore[arg-type]
        )
        fit_s.append(time.perf_counter() - t0)
        for i, m in enumerate(models):
            k, tau, band = true_motor(plant, i)
            fit_err["K %"].append(100 * abs(m.gain_m_s / k - 1))
            fit_err["τ − τ_motor ms"].append(1e3 * (m.tau_s - tau))
            fit_err["τ₂ ms"].append(1e3 * m.tau2_s)
            fit_err["θ ms"].append(1e3 * m.dead_time_s)
            fit_err["|u₀ error|"].append(abs(m.deadband - band))
        for name, gains in (("default", default), ("proposed", proposal.gains)):
            bot.set_gains(PidGains(gains.left, gains.right))
            for speed in SPEEDS_M_S:
                t, *measured = step(bot, speed)
                window = (t >= 0) & (t <= HOLD_S)
                for i in range(len(WHEELS)):
                    wheel_gains = gains.left if i == 0 else gains.right
                    pred = predict_step(models[i], wheel_gains, setpoint_m_s=speed, hold_s=HOLD_S)
                    model = np.interp(t[window], pred.t_s, pred.measured_m_s)
                    err = measured[i][window] - model
                    rms[(name, speed)].append(float(np.sqrt(np.mean(err**2))))
                    m = step_metrics(t, measured[i], target=speed, end_time_s=HOLD_S,
                                     band_floor=0.005)  # fmt: skip
                    figures[(name, "overshoot_pct")].append(m.overshoot_pct)
                    figures[(name, "settling_s")].append(m.settling_time_s or float("nan"))
    med = statistics.median
    print(f"{args.seeds} seeds (motors of their own), {args.rule}, feed-forward {args.feedforward}")
    print("  fit against the sim's motors, median (max) over wheels and seeds:")
    for key, values in fit_err.items():
        print(f"    {key:15s} {med(values):.3f} ({max(values, key=abs):.3f})")
    print(f"  identification + proposal + predictions: median {med(fit_s) * 1e3:.0f} ms wall")
    print("  RMS(measured − predicted) over 1.5 s after the step, mm/s, median (max):")
    for name in ("default", "proposed"):
        cells = "  ".join(
            f"{s:.2f} m/s: {med(rms[(name, s)]) * 1e3:.1f} ({max(rms[(name, s)]) * 1e3:.1f})"
            for s in SPEEDS_M_S
        )
        print(f"    {name:8s} {cells}")
    print("  measured, median over speeds/wheels/seeds (default gains = baseline, same run):")
    for name in ("default", "proposed"):
        os_pct = med(figures[(name, "overshoot_pct")])
        settle = [v for v in figures[(name, "settling_s")] if v == v]
        unsettled = len(figures[(name, "settling_s")]) - len(settle)
        print(
            f"    {name:8s} overshoot {os_pct:.1f} %, 2 % settling "
            f"{med(settle) * 1e3:.0f} ms ({unsettled} not settled)"
        )


if __name__ == "__main__":
    main()
