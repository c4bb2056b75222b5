"""Tuning assistant: identify a wheel from a run, propose PI gains by a named rule, predict.

Model (per wheel): two lags plus dead time, behind a deadband, from duty u to measured speed y,

    τ · dv/dt = K · dz(u(t − θ)) − v,   τ₂ · dy/dt = v − y,   dz(u) = sign(u) · max(|u| − u₀, 0),

K the speed per unit of duty beyond the deadband (m/s), τ the motor's time constant (s), τ₂ the
measurement's lag (s: the bot's encoder speed is low-pass filtered), θ the dead time (s), u₀ the
deadband (duty); τ₂ = 0 is first order plus dead time. The duty is held over each control
period, so the model is discretised exactly (zero-order hold, θ split into whole periods and a
fraction). The fit is output-error least squares (`scipy.optimize.least_squares`) from an ARX
first guess and several starting dead times; it needs a run whose duty visits several levels
(one level only fixes K·(u − u₀)): `runs.StaircaseSpec`'s staircase, or any step run with a step
up and down. On the fake bot the fit finds the motors' K, τ and u₀ and τ₂ ≈ 20 ms (its speed
filter, 0.6 per 20 ms tick: −20 ms / ln 0.4 = 22 ms); a first-order fit lumps τ₂ into θ, which
is enough for slow motors but under-predicts the overshoot of fast ones (RMS prediction error
up to 13 mm/s against at most 5 for this model, `bench/workbench.py`).

Rules (Skogestad 2003, "Simple analytic rules for model reduction and PID controller tuning";
lambda / IMC tuning as in Åström & Hägglund, "Advanced PID Control", 2006), for a PI on e in m/s,
on the first-order-plus-dead-time equivalent by Skogestad's half rule (the smaller lag's half
goes to the time constant, half to the dead time: τ ← τ + τ₂/2, θ ← θ + τ₂/2, with τ ≥ τ₂):
- SIMC: kp = τ / (K (τc + θ)), τI = min(τ, 4 (τc + θ)), ki = kp / τI; τc = θ by default
  (Skogestad's "tight control" choice);
- lambda: kp = τ / (K (λ + θ)), τI = τ; λ = τ by default (closed loop as fast as the open loop).
Both rules design a feedback PI (kd = 0), so by default the proposal has no feed-forward
(trim 0: the rule as published). `feedforward="model"` proposes trim 1/K (the model's inverse
gain; the integral makes up the deadband) and `"keep"` the trim in force; the predictions show
what that does (on the fake bot the model's trim with SIMC's gains overshoots about twice as
much: the integral still acts as if it alone drove the speed).

Prediction: the bot's own `bot.pid.WheelPid` run at the control rate on the identified model,
with the gains in force and with the proposed ones, so predicted and measured responses can be
shown side by side. Gains are only proposed: applying them is PID_GAINS_SET, the user's call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numba
import numpy as np
import numpy.typing as npt
from scipy.optimize import least_squares

from bot.pid import WheelPid
from botlab.messages import PidGains, WheelGains
from server.workbench.metrics import MetricsError, StepMetrics, step_metrics
from server.workbench.runs import WHEELS, Run, Wheel, WheelTrace

FloatArray = npt.NDArray[np.float64]
TuningRule = Literal["simc", "lambda"]
TUNING_RULES: tuple[TuningRule, ...] = ("simc", "lambda")
Feedforward = Literal["none", "model", "keep"]
FEEDFORWARDS: tuple[Feedforward, ...] = ("none", "model", "keep")

MAX_DEAD_TIME_S = 0.5
MAX_TAU_S = 5.0
MAX_TAU2_S = 0.3
DEAD_TIME_STARTS = (0.25, 0.75, 1.5, 2.5)
"""Dead times the fit starts from, in control periods (besides the ARX guess)."""
MAX_MISSING_SHARE = 0.05
"""A run missing more of its samples than this (telemetry lost) is refused."""
MIN_FIT_R2 = 0.9
"""Below this share of the variance explained, a fit is flagged as poor."""


class IdentificationError(ValueError):
    """The run cannot identify the wheel (too short, no excitation, the fit failed)."""


@dataclass(frozen=True)
class WheelModel:
    """A wheel's identified model: two lags plus dead time, with a deadband.

    Attributes:
        wheel: "left" or "right".
        gain_m_s: K, steady speed per unit of duty beyond the deadband, m/s.
        tau_s: τ, the motor's time constant (the larger lag), s.
        dead_time_s: θ, dead time, s.
        deadband: u₀, duty below which the wheel does not turn.
        dt_s: Control period the model was fitted at, s.
        rmse_m_s: RMS of measured − simulated speed over the run, m/s.
        r2: Share of the measured speed's variance the model explains.
        samples: Samples fitted.
        warnings: Reasons to distrust the fit (poor fit, parameter at a bound).
        tau2_s: τ₂, the measurement's lag (the smaller lag), s; 0: first order.
    """

    wheel: Wheel
    gain_m_s: float
    tau_s: float
    dead_time_s: float
    deadband: float
    dt_s: float
    rmse_m_s: float
    r2: float
    samples: int
    warnings: tuple[str, ...] = ()
    tau2_s: float = 0.0

    def first_order(self) -> tuple[float, float]:
        """(τ, θ) of the first-order-plus-dead-time equivalent by the half rule, s."""
        return self.tau_s + 0.5 * self.tau2_s, self.dead_time_s + 0.5 * self.tau2_s


def deadzone(duty: npt.ArrayLike, deadband: float) -> FloatArray:
    """dz(u) = sign(u) · max(|u| − u₀, 0) for duties clipped to [−1, 1]."""
    u = np.clip(np.asarray(duty, dtype=np.float64), -1.0, 1.0)
    out: FloatArray = np.sign(u) * np.maximum(np.abs(u) - deadband, 0.0)
    return out


@dataclass(frozen=True)
class _Discrete:
    """The model over one period: the older input for `h[0]`, then the newer one for `h[1]`.

    Per sub-interval i with the drive w = K·dz(u) held: v ← a[i] v + (1 − a[i]) w and
    y ← a2[i] y + g[i] (v − w) + (1 − a2[i]) w (v before its update); y = v when τ₂ = 0.
    """

    delay: int
    a: tuple[float, float]
    a2: tuple[float, float]
    g: tuple[float, float]
    second: bool


def _discretise(tau_s: float, tau2_s: float, dead_s: float, dt_s: float) -> _Discrete:
    m = math.floor(dead_s / dt_s + 1e-9)
    frac = dead_s / dt_s - m
    h = (frac * dt_s, (1.0 - frac) * dt_s)
    a = (math.exp(-h[0] / tau_s), math.exp(-h[1] / tau_s))
    if tau2_s <= 0.0:
        return _Discrete(m, a, (0.0, 0.0), (0.0, 0.0), False)
    if abs(tau_s - tau2_s) < 1e-6 * tau_s:  # equal lags: the limit, nudged
        tau2_s = tau_s * (1.0 - 1e-6)
    a2 = (math.exp(-h[0] / tau2_s), math.exp(-h[1] / tau2_s))
    g = tuple(tau_s * (a[i] - a2[i]) / (tau_s - tau2_s) for i in range(2))
    return _Discrete(m, a, a2, (g[0], g[1]), True)


@numba.njit(cache=True)
def _period(
    v: float, y: float, w_old: float, w_new: float, a: FloatArray, a2: FloatArray,
    g: FloatArray, second: bool,
) -> tuple[float, float]:  # fmt: skip
    """(v, y) one period on: the older drive, then the newer one (see `_Discrete`)."""
    for i in range(2):
        w = w_old if i == 0 else w_new
        if second:
            y = a2[i] * y + g[i] * (v - w) + (1.0 - a2[i]) * w
        v = a[i] * v + (1.0 - a[i]) * w
        if not second:
            y = v
    return v, y


@numba.njit(cache=True)
def _run(
    w: FloatArray, delay: int, a: FloatArray, a2: FloatArray, g: FloatArray, second: bool,
    y0: float,
) -> FloatArray:  # fmt: skip
    """Model output at each sample for drives w (prefixed with delay + 1 earlier ones)."""
    n = w.shape[0] - delay - 1
    out = np.empty(n)
    v = y = y0
    for k in range(n):
        out[k] = y
        v, y = _period(v, y, w[k], w[k + 1], a, a2, g, second)
    return out


def _arrays(d: _Discrete) -> tuple[FloatArray, FloatArray, FloatArray]:
    return np.array(d.a), np.array(d.a2), np.array(d.g)


def simulate_open_loop(
    gain_m_s: float,
    tau_s: float,
    dead_time_s: float,
    deadband: float,
    duty: npt.ArrayLike,
    dt_s: float,
    v0_m_s: float = 0.0,
    tau2_s: float = 0.0,
) -> FloatArray:
    """Model speed at each sample for duties held over each period, (N,), m/s.

    Before the first sample the duty is taken as duty[0] and the model at rest at v0_m_s.
    """
    u = np.asarray(duty, dtype=np.float64)
    d = _discretise(tau_s, tau2_s, dead_time_s, dt_s)
    w = gain_m_s * deadzone(np.concatenate([np.full(d.delay + 1, u[0]), u]), deadband)
    out: FloatArray = _run(w, d.delay, *_arrays(d), d.second, v0_m_s)
    return out


class ModelSim:
    """The model stepped one control period at a time (for closed-loop prediction)."""

    def __init__(self, model: WheelModel, dt_s: float, v0_m_s: float = 0.0) -> None:
        self.model = model
        self._d = _discretise(model.tau_s, model.tau2_s, model.dead_time_s, dt_s)
        self._coef = _arrays(self._d)
        self._drives = [0.0] * (self._d.delay + 2)
        self._v = self.v_m_s = v0_m_s

    def step(self, duty: float) -> float:
        """Apply `duty` for one period; the speed at the next sample, m/s."""
        m = self.model
        self._drives.append(m.gain_m_s * float(deadzone(duty, m.deadband)))
        self._drives.pop(0)
        delay = self._d.delay
        w_new, w_old = self._drives[-1 - delay], self._drives[-2 - delay]
        self._v, self.v_m_s = _period(
            self._v, self.v_m_s, w_old, w_new, *self._coef, self._d.second
        )
        return self.v_m_s


# -- identification ------------------------------------------------------------------------------


def uniform_samples(
    t_s: FloatArray, duty: FloatArray, measured_m_s: FloatArray
) -> tuple[float, FloatArray, FloatArray]:
    """(dt, duty, measured) on a uniform grid at the median period (gaps filled: duty held)."""
    if t_s.size < 2:
        raise IdentificationError("too few samples")
    dt = float(np.median(np.diff(t_s)))
    if not dt > 0.0:
        raise IdentificationError("sample times do not increase")
    grid = t_s[0] + dt * np.arange(round((t_s[-1] - t_s[0]) / dt) + 1)
    # the sample in force at each grid time (time stamps jitter by float rounding: half a period)
    held = np.clip(np.searchsorted(t_s, grid + 0.5 * dt, side="right") - 1, 0, t_s.size - 1)
    return dt, duty[held], np.interp(grid, t_s, measured_m_s)


def _arx_guess(u: FloatArray, v: FloatArray, dt: float) -> tuple[float, float, float, float]:
    """(K, τ, θ, u₀) from v[k+1] = a v[k] + b u[k−m] + c sign(u[k−m]), the best whole m."""
    best: tuple[float, tuple[float, float, float, float]] | None = None
    for m in range(0, min(6, u.size // 4)):
        y = v[m + 1 :]
        um = u[: u.size - m - 1]
        rows = np.column_stack([v[m:-1], um, np.sign(um)])
        coef, *_ = np.linalg.lstsq(rows, y, rcond=None)
        a, b, c = (float(x) for x in coef)
        cost = float(np.sum((rows @ coef - y) ** 2))
        if 0.0 < a < 1.0 and b > 0.0 and (best is None or cost < best[0]):
            gain = b / (1.0 - a)
            best = (cost, (gain, -dt / math.log(a), m * dt, min(0.5, max(0.0, -c / b))))
    if best is None:
        raise IdentificationError("no first-order model explains the run (no excitation?)")
    return best[1]


def identify_wheel(
    wheel: Wheel,
    t_s: npt.ArrayLike,
    duty: npt.ArrayLike,
    measured_m_s: npt.ArrayLike,
    *,
    second_order: bool = True,
) -> WheelModel:
    """Fit the model to one wheel's duty → measured speed.

    Args:
        wheel: Which wheel (kept in the result).
        t_s: (N,) sample times, s.
        duty: (N,) duty applied from each sample to the next.
        measured_m_s: (N,) measured speed at each sample, m/s.
        second_order: Fit the measurement's lag τ₂ too (False: first order plus dead time).

    Raises:
        IdentificationError: with fewer than 20 samples, gaps in the telemetry, a duty that
            never leaves the deadband region, or a fit that does not converge.
    """
    t = np.asarray(t_s, dtype=np.float64)
    u_raw = np.asarray(duty, dtype=np.float64)
    v_raw = np.asarray(measured_m_s, dtype=np.float64)
    ok = np.isfinite(t) & np.isfinite(u_raw) & np.isfinite(v_raw)
    dt, u, v = uniform_samples(t[ok], u_raw[ok], v_raw[ok])
    missing = u.size - int(np.count_nonzero(ok))
    if missing > MAX_MISSING_SHARE * u.size:
        raise IdentificationError(f"{missing} of {u.size} samples missing: record again")
    if u.size < 20:
        raise IdentificationError(f"{u.size} samples: a fit needs at least 20")
    if np.ptp(v) < 0.02 or np.ptp(u) < 0.05:
        raise IdentificationError("the run hardly moved the wheel: nothing to identify")
    fit = _best_fit(u, v, dt, second_order)
    gain, tau, tau2, dead, band = (float(x) for x in fit.x)
    if tau2 > tau:  # the two lags are interchangeable: τ is the larger
        tau, tau2 = tau2, tau
    res = fit.fun
    r2 = 1.0 - float(np.sum(res**2)) / max(float(np.sum((v - v.mean()) ** 2)), 1e-12)
    warnings = []
    if missing > 0:
        warnings.append(f"{missing} samples were missing (filled with the duty held)")
    if r2 < MIN_FIT_R2:
        warnings.append(f"poor fit: the model explains {100 * r2:.0f} % of the variance")
    if dead >= MAX_DEAD_TIME_S - 1e-6 or max(tau, tau2) >= MAX_TAU_S - 1e-6:
        warnings.append("a parameter is at the bound of its range")
    return WheelModel(
        wheel, gain, tau, dead, band, dt, float(np.sqrt(np.mean(res**2))), r2, int(u.size),
        tuple(warnings), tau2,
    )  # fmt: skip


def _best_fit(u: FloatArray, v: FloatArray, dt: float, second_order: bool) -> Any:
    """The least-squares fit of (K, τ, τ₂, θ, u₀) with the lowest cost over several starts."""
    guess = _arx_guess(u, v, dt)
    tau2_max = MAX_TAU2_S if second_order else 0.0
    lower = np.array([0.01, dt / 10.0, 0.0, 0.0, 0.0])
    upper = np.array([20.0, MAX_TAU_S, tau2_max + 1e-12, MAX_DEAD_TIME_S, 0.6])

    def residual(p: FloatArray) -> FloatArray:
        sim = simulate_open_loop(p[0], p[1], p[3], p[4], u, dt, v[0], tau2_s=p[2])
        out: FloatArray = sim - v
        return out

    # The cost has local minima in θ (whole periods): start from several dead times.
    fits = []
    tau2_0 = dt if second_order else 0.0
    for dead0 in sorted({guess[2] + 0.5 * dt, *(f * dt for f in DEAD_TIME_STARTS)}):
        x0 = np.array([guess[0], guess[1], tau2_0, dead0, guess[3]])
        x0 = np.clip(x0, lower, upper - 1e-9)
        fits.append(
            least_squares(
                residual, x0, bounds=(lower, upper), x_scale=[0.5, 0.05, 0.01, 0.01, 0.05]
            )
        )
    fit = min(fits, key=lambda f: float(f.cost))
    if not fit.success:
        raise IdentificationError(f"the fit did not converge: {fit.message}")
    return fit


def identify_run(run: Run) -> tuple[WheelModel, WheelModel]:
    """(left, right) models from a run's telemetry (both wheels must have moved).

    Raises:
        IdentificationError: as `identify_wheel`, naming the wheel.
    """
    models = []
    for name in WHEELS:
        trace: WheelTrace = run.wheel(name)
        try:
            models.append(identify_wheel(name, run.t_s, trace.duty, trace.measured_m_s))
        except IdentificationError as exc:
            raise IdentificationError(f"{name} wheel: {exc}") from exc
    return models[0], models[1]


# -- tuning rules --------------------------------------------------------------------------------


@dataclass(frozen=True)
class GainProposal:
    """Gains a tuning rule proposes for one wheel.

    Attributes:
        wheel: "left" or "right".
        rule: "simc" or "lambda".
        closed_loop_tau_s: τc (SIMC) or λ (lambda) used, s.
        feedforward: How the trim was chosen ("none": 0, "model": 1/K, "keep": as in force).
        gains: The proposed gains (kd 0; integral limit as in force, or widened to cover the
            deadband).
    """

    wheel: Wheel
    rule: TuningRule
    closed_loop_tau_s: float
    feedforward: Feedforward
    gains: WheelGains


def propose_gains(
    model: WheelModel,
    current: WheelGains,
    *,
    rule: TuningRule = "simc",
    closed_loop_tau_s: float | None = None,
    feedforward: Feedforward = "none",
) -> GainProposal:
    """PI gains for `model` by `rule` (see the module docstring).

    Args:
        model: The identified wheel.
        current: Gains in force (the integral limit is kept unless it cannot cover the deadband).
        rule: "simc" or "lambda".
        closed_loop_tau_s: τc / λ, s (> 0); None: the rule's default (θ for SIMC, but at least
            one control period; τ for lambda).
        feedforward: Trim: "none" (0), "model" (1/K) or "keep" (as in force).

    Raises:
        ValueError: for an unknown rule or feed-forward, or a τc that is not positive.
    """
    tau, theta = model.first_order()
    k = model.gain_m_s
    if rule == "simc":
        tc = closed_loop_tau_s if closed_loop_tau_s is not None else max(theta, model.dt_s)
        tau_i = min(tau, 4.0 * (tc + theta))
    elif rule == "lambda":
        tc = closed_loop_tau_s if closed_loop_tau_s is not None else tau
        tau_i = tau
    else:
        raise ValueError(f"unknown tuning rule {rule!r}; known: {TUNING_RULES}")
    if not tc > 0.0:
        raise ValueError(f"closed_loop_tau_s must be > 0, got {tc}")
    trims = {"none": 0.0, "model": 1.0 / k, "keep": current.trim}
    if feedforward not in trims:
        raise ValueError(f"unknown feedforward {feedforward!r}; known: {FEEDFORWARDS}")
    kp = tau / (k * (tc + theta))
    # Without feed-forward the integral carries the whole steady duty (up to 1).
    need = 1.0 if feedforward == "none" else 1.5 * model.deadband + 0.05
    limit = max(abs(current.integral_limit), need)
    gains = WheelGains(kp=kp, ki=kp / tau_i, kd=0.0, trim=trims[feedforward], integral_limit=limit)
    return GainProposal(model.wheel, rule, tc, feedforward, gains)


# -- prediction ----------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class PredictedResponse:
    """The closed loop (bot.pid.WheelPid on the model) after a setpoint step at t = 0.

    Attributes:
        wheel: "left" or "right".
        gains: Gains simulated.
        t_s: (N,) times, s (0 at the step; negative before).
        setpoint_m_s: (N,) setpoint, m/s.
        measured_m_s: (N,) model speed, m/s.
        duty: (N,) PID duty.
        metrics: Step metrics of the prediction (None if it never moved).
    """

    wheel: Wheel
    gains: WheelGains
    t_s: FloatArray
    setpoint_m_s: FloatArray
    measured_m_s: FloatArray
    duty: FloatArray
    metrics: StepMetrics | None


def predict_step(
    model: WheelModel,
    gains: WheelGains,
    *,
    setpoint_m_s: float,
    hold_s: float,
    pre_s: float = 0.2,
    dt_s: float | None = None,
) -> PredictedResponse:
    """The bot's PID (`bot.pid.WheelPid`) with `gains` on `model`, stepped to `setpoint_m_s`.

    Args:
        model: The identified wheel.
        gains: Gains to simulate.
        setpoint_m_s: Step height, m/s.
        hold_s: Time after the step, s.
        pre_s: Time at rest before it, s.
        dt_s: Control period, s (None: the model's).
    """
    dt = model.dt_s if dt_s is None else dt_s
    n_pre, n = round(pre_s / dt), round((pre_s + hold_s) / dt) + 1
    t = (np.arange(n, dtype=np.float64) - n_pre) * dt
    sp = np.where(np.arange(n) >= n_pre, setpoint_m_s, 0.0)
    pid, plant = WheelPid(gains), ModelSim(model, dt)
    meas, duty = np.empty(n), np.empty(n)
    for k in range(n):
        meas[k] = plant.v_m_s
        duty[k] = pid.update(float(sp[k]), float(meas[k]), dt)
        plant.step(float(duty[k]))
    try:
        metrics: StepMetrics | None = step_metrics(t, meas, target=setpoint_m_s, initial=0.0)
    except MetricsError:
        metrics = None
    return PredictedResponse(model.wheel, gains, t, sp, meas, duty, metrics)


@dataclass(frozen=True)
class TuningProposal:
    """What the tuning panel shows: models, proposed gains, predictions with both gain sets.

    Attributes:
        models: (left, right) identified models.
        proposals: (left, right) proposed gains.
        gains: The proposal as one PidGains (what PID_GAINS_SET would send).
        current: The gains in force.
        predicted_current: (left, right) predicted step responses with the gains in force.
        predicted_proposed: (left, right) predicted step responses with the proposed gains.
        setpoint_m_s: Step height predicted, m/s.
    """

    models: tuple[WheelModel, WheelModel]
    proposals: tuple[GainProposal, GainProposal]
    gains: PidGains
    current: PidGains
    predicted_current: tuple[PredictedResponse, PredictedResponse]
    predicted_proposed: tuple[PredictedResponse, PredictedResponse]
    setpoint_m_s: float


def tuning_proposal(
    models: tuple[WheelModel, WheelModel],
    current: PidGains,
    *,
    rule: TuningRule = "simc",
    closed_loop_tau_s: float | None = None,
    feedforward: Feedforward = "none",
    setpoint_m_s: float = 0.3,
    hold_s: float = 1.5,
) -> TuningProposal:
    """Gains for both wheels by `rule`, and predicted steps with the current and proposed gains.

    Arguments as `propose_gains` and `predict_step`.
    """
    cur = (current.left, current.right)
    proposals = tuple(
        propose_gains(m, g, rule=rule, closed_loop_tau_s=closed_loop_tau_s, feedforward=feedforward)
        for m, g in zip(models, cur, strict=True)
    )
    left, right = proposals

    def predict(m: WheelModel, g: WheelGains) -> PredictedResponse:
        return predict_step(m, g, setpoint_m_s=setpoint_m_s, hold_s=hold_s)

    return TuningProposal(
        models=models,
        proposals=(left, right),
        gains=PidGains(left.gains, right.gains),
        current=current,
        predicted_current=(predict(models[0], cur[0]), predict(models[1], cur[1])),
        predicted_proposed=(predict(models[0], left.gains), predict(models[1], right.gains)),
        setpoint_m_s=setpoint_m_s,
    )
