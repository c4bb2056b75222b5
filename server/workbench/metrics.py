"""Step-response metrics, and what the motion tests are judged by (drift, turn error).

Step metrics follow the usual definitions (as MATLAB's `stepinfo`), relative to the response's
own initial value y₀ (mean before the step) and final value y_f (mean over the last part of the
window), span Δ = y_f − y₀:
- rise time: from the first crossing of y₀ + 0.1Δ to the first crossing of y₀ + 0.9Δ after it
  (ill-conditioned for a response that creeps near 90 %, as a PI over a deadband does: then
  compare the delay time);
- delay time: from the step to the first crossing of y₀ + 0.5Δ;
- overshoot: (peak − y_f)/|Δ| · 100 %, 0 when the response never passes y_f;
- settling time: from the step to the last time |y − y_f| leaves the band (2 % of |Δ| by
  default, or a floor given by the caller for noisy signals); None if it leaves the band during
  the final window (the part averaged for y_f: what has not settled there has not settled);
- steady-state error: target − y_f (and as a share of target − y₀).
Crossing times are interpolated linearly between samples. Samples that are not finite are
dropped.

Motion tests (`forward_drift`, `turn_error`) are judged on a pose trace: the seed's check of a
1 m straight run is that it ends within ±6 cm of the line it started on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from server.workbench.runs import MotionSpec, PoseTrace, Run, StepSpec, Wheel

FloatArray = npt.NDArray[np.float64]

RISE_LOW = 0.1
RISE_HIGH = 0.9
SETTLING_BAND = 0.02
SEED_DRIFT_TOLERANCE_M = 0.06
"""The seed's check: a 1 m straight run ends within this distance of its line, m."""


class MetricsError(ValueError):
    """Too few samples, or no step, to compute a metric."""


@dataclass(frozen=True)
class StepMetrics:
    """How a response followed a step; values in the response's units (m/s for wheel speeds).

    Attributes:
        initial: y₀, mean of the response before the step.
        target: The setpoint after the step.
        final: y_f, mean of the response over the final window.
        rise_time_s: 10 → 90 % of Δ, s; None if it never gets there.
        delay_time_s: Step → 50 % of Δ, s; None if it never gets there.
        overshoot_pct: (peak − y_f)/|Δ| · 100, ≥ 0.
        peak: Extreme value in the direction of the step.
        peak_time_s: Time of the peak after the step, s.
        settling_time_s: Time after which |y − y_f| stays within the band, s; None if not
            settled before the final window.
        band: Half-width of the settling band used.
        steady_state_error: target − y_f.
        steady_state_error_pct: (target − y_f)/(target − y₀) · 100.
        noise_rms: RMS of y − y_f over the final window.
        window_s: Length of the window after the step, s.
        samples: Samples in the window.
    """

    initial: float
    target: float
    final: float
    rise_time_s: float | None
    delay_time_s: float | None
    overshoot_pct: float
    peak: float
    peak_time_s: float
    settling_time_s: float | None
    band: float
    steady_state_error: float
    steady_state_error_pct: float
    noise_rms: float
    window_s: float
    samples: int


def step_metrics(
    t_s: npt.ArrayLike,
    response: npt.ArrayLike,
    *,
    target: float,
    step_time_s: float = 0.0,
    end_time_s: float | None = None,
    initial: float | None = None,
    band_fraction: float = SETTLING_BAND,
    band_floor: float = 0.0,
    final_fraction: float = 0.2,
) -> StepMetrics:
    """Metrics of the response to a step at `step_time_s`, over [step_time_s, end_time_s].

    Args:
        t_s: (N,) sample times, s, increasing.
        response: (N,) measured values.
        target: Setpoint after the step.
        step_time_s: Time of the step, s.
        end_time_s: End of the window (the next setpoint change), s; None: the last sample.
        initial: y₀ if known; None: the mean of the samples before the step (0 if none).
        band_fraction: Settling band as a share of |Δ| (0.02: the 2 % settling time).
        band_floor: Smallest band half-width (e.g. the measurement's quantum), units of y.
        final_fraction: Share of the window (at least 3 samples) averaged for y_f.

    Raises:
        MetricsError: with fewer than 4 samples in the window, or target equal to y₀.
    """
    t, y = _finite_pairs(t_s, response)
    end = t[-1] if end_time_s is None and t.size else end_time_s
    before = t < step_time_s
    if initial is None:
        initial = float(np.mean(y[before][-10:])) if np.any(before) else 0.0
    inside = (t >= step_time_s) & (t <= (end if end is not None else math.inf))
    tw, yw = t[inside] - step_time_s, y[inside]
    if tw.size < 4:
        raise MetricsError(f"{tw.size} samples after the step: too few for metrics")
    if target == initial:
        raise MetricsError("the target equals the initial value: no step")
    n_final = max(3, round(final_fraction * tw.size))
    final = float(np.mean(yw[-n_final:]))
    span = final - initial
    direction = math.copysign(1.0, target - initial)
    peak_i = int(np.argmax(direction * yw))
    moved = span * direction > 0
    band = max(band_fraction * abs(span), band_floor)
    ss_error = target - final
    return StepMetrics(
        initial=initial,
        target=target,
        final=final,
        rise_time_s=_rise_time(tw, (yw - initial) / span) if moved else None,
        delay_time_s=_delay_time(tw, (yw - initial) / span) if moved else None,
        overshoot_pct=max(0.0, float(yw[peak_i] - final) / span * 100.0) if moved else 0.0,
        peak=float(yw[peak_i]),
        peak_time_s=float(tw[peak_i]),
        settling_time_s=_settling_time(tw, yw - final, band, tw[-n_final]) if moved else None,
        band=band,
        steady_state_error=ss_error,
        steady_state_error_pct=ss_error / (target - initial) * 100.0,
        noise_rms=float(np.sqrt(np.mean((yw[-n_final:] - final) ** 2))),
        window_s=float(tw[-1]),
        samples=int(tw.size),
    )


def _finite_pairs(t_s: npt.ArrayLike, values: npt.ArrayLike) -> tuple[FloatArray, FloatArray]:
    t = np.asarray(t_s, dtype=np.float64).ravel()
    y = np.asarray(values, dtype=np.float64).ravel()
    if t.shape != y.shape:
        raise MetricsError(f"times {t.shape} and values {y.shape} differ in length")
    ok = np.isfinite(t) & np.isfinite(y)
    return t[ok], y[ok]


def _crossing(t: FloatArray, u: FloatArray, level: float, start: int = 0) -> tuple[float, int]:
    """(time, index) of the first sample at or after `start` with u ≥ level, interpolated."""
    hits = np.nonzero(u[start:] >= level)[0]
    if hits.size == 0:
        return math.nan, -1
    i = start + int(hits[0])
    if i == 0 or u[i] == u[i - 1]:
        return float(t[i]), i
    f = (level - u[i - 1]) / (u[i] - u[i - 1])
    return float(t[i - 1] + f * (t[i] - t[i - 1])), i


def _rise_time(t: FloatArray, u: FloatArray) -> float | None:
    """10 → 90 % rise time of the normalised response u (0 before, 1 at the end)."""
    t_low, i_low = _crossing(t, u, RISE_LOW)
    if i_low < 0:
        return None
    t_high, i_high = _crossing(t, u, RISE_HIGH, i_low)
    return None if i_high < 0 else t_high - t_low


def _delay_time(t: FloatArray, u: FloatArray) -> float | None:
    """Time to 50 % of the normalised response u."""
    t_half, i = _crossing(t, u, 0.5)
    return None if i < 0 else t_half


def _settling_time(t: FloatArray, error: FloatArray, band: float, latest_s: float) -> float | None:
    """Time after which |error| ≤ band to the end; None if that is later than `latest_s`.

    `latest_s` is the start of the final window: a response still outside the band there has
    not settled (an oscillation may pass through the band at the last sample).
    """
    outside = np.abs(error) > band
    if outside[t >= latest_s].any():
        return None
    idx = np.nonzero(outside)[0]
    if idx.size == 0:
        return float(t[0])
    i = int(idx[-1])
    e0, e1 = error[i], error[i + 1]
    edge = math.copysign(band, e0)
    f = min(1.0, max(0.0, (edge - e0) / (e1 - e0))) if e1 != e0 else 1.0
    return float(t[i] + f * (t[i + 1] - t[i]))


@dataclass(frozen=True)
class TrackingMetrics:
    """How a measured signal followed a setpoint that is not a step (the motion tests' ramps).

    Attributes:
        rms_error: RMS of setpoint − measured, units of the signal.
        max_abs_error: Largest |setpoint − measured|.
        lag_s: Delay that best aligns measured with the setpoint (least squares over whole
            samples, 0 … 0.5 s), s.
    """

    rms_error: float
    max_abs_error: float
    lag_s: float


def tracking_metrics(
    t_s: npt.ArrayLike, setpoint: npt.ArrayLike, measured: npt.ArrayLike
) -> TrackingMetrics:
    """Tracking error and lag of `measured` behind `setpoint` (same times, evenly sampled).

    Raises:
        MetricsError: with fewer than 4 samples.
    """
    t, sp = _finite_pairs(t_s, setpoint)
    _, me = _finite_pairs(t_s, measured)
    if t.size < 4 or me.size != sp.size:
        raise MetricsError("too few samples for tracking metrics")
    err = sp - me
    dt = float(np.median(np.diff(t)))
    max_shift = max(0, min(int(0.5 / dt) if dt > 0 else 0, t.size - 2))
    costs = [float(np.mean((sp[: sp.size - k] - me[k:]) ** 2)) for k in range(max_shift + 1)]
    return TrackingMetrics(
        rms_error=float(np.sqrt(np.mean(err**2))),
        max_abs_error=float(np.max(np.abs(err))),
        lag_s=int(np.argmin(costs)) * dt,
    )


@dataclass(frozen=True)
class ForwardDrift:
    """A straight run judged in the frame of its start pose (x along, y left of the line).

    Attributes:
        source: Pose source the figures come from ("truth", "slam", "odometry").
        distance_m: Distance along the start heading at the end, m.
        distance_error_m: distance_m − commanded, m.
        lateral_end_m: Offset from the line at the end, m (left positive).
        lateral_max_m: Largest |offset| along the way, m.
        heading_change_rad: End heading − start heading, rad.
        tolerance_m: Lateral tolerance judged against (the seed's 6 cm), m.
        within_tolerance: |lateral_end_m| ≤ tolerance_m.
    """

    source: str
    distance_m: float
    distance_error_m: float
    lateral_end_m: float
    lateral_max_m: float
    heading_change_rad: float
    tolerance_m: float
    within_tolerance: bool


def _in_start_frame(trace: PoseTrace, start_time_s: float) -> tuple[FloatArray, FloatArray]:
    """(along, lateral) positions in the frame of the pose at or just before `start_time_s`."""
    i0 = max(0, int(np.searchsorted(trace.t_s, start_time_s, side="right")) - 1)
    x0, y0, th0 = trace.x_m[i0], trace.y_m[i0], trace.theta_rad[i0]
    dx, dy = trace.x_m[i0:] - x0, trace.y_m[i0:] - y0
    c, s = math.cos(th0), math.sin(th0)
    return c * dx + s * dy, -s * dx + c * dy


def _unwrapped_change(trace: PoseTrace, start_time_s: float) -> float:
    i0 = max(0, int(np.searchsorted(trace.t_s, start_time_s, side="right")) - 1)
    theta = np.unwrap(trace.theta_rad[i0:])
    return float(theta[-1] - theta[0])


def forward_drift(
    trace: PoseTrace,
    commanded_m: float,
    *,
    start_time_s: float = 0.0,
    tolerance_m: float = SEED_DRIFT_TOLERANCE_M,
) -> ForwardDrift:
    """Drift of a "forward d" run from its line (the start pose's heading).

    Raises:
        MetricsError: when the trace has fewer than 2 poses from `start_time_s` on.
    """
    if len(trace) < 2 or trace.t_s[-1] < start_time_s:
        raise MetricsError(f"too few {trace.source} poses for the drift")
    along, lateral = _in_start_frame(trace, start_time_s)
    return ForwardDrift(
        source=trace.source,
        distance_m=float(along[-1]),
        distance_error_m=float(along[-1] - commanded_m),
        lateral_end_m=float(lateral[-1]),
        lateral_max_m=float(np.max(np.abs(lateral))),
        heading_change_rad=_unwrapped_change(trace, start_time_s),
        tolerance_m=tolerance_m,
        within_tolerance=bool(abs(lateral[-1]) <= tolerance_m),
    )


@dataclass(frozen=True)
class TurnError:
    """A turn on the spot judged on a pose trace.

    Attributes:
        source: Pose source the figures come from.
        turned_rad: Heading change (unwrapped, CCW positive), rad.
        error_rad: turned_rad − commanded, rad.
        displacement_m: How far the centre moved during the turn, m.
    """

    source: str
    turned_rad: float
    error_rad: float
    displacement_m: float


def turn_error(trace: PoseTrace, commanded_rad: float, *, start_time_s: float = 0.0) -> TurnError:
    """How far a "turn θ" run truly turned.

    Raises:
        MetricsError: when the trace has fewer than 2 poses from `start_time_s` on.
    """
    if len(trace) < 2 or trace.t_s[-1] < start_time_s:
        raise MetricsError(f"too few {trace.source} poses for the turn")
    along, lateral = _in_start_frame(trace, start_time_s)
    turned = _unwrapped_change(trace, start_time_s)
    return TurnError(
        trace.source, turned, turned - commanded_rad, float(math.hypot(along[-1], lateral[-1]))
    )


# -- per run -------------------------------------------------------------------------------------


@dataclass(frozen=True)
class WheelMetrics:
    """One wheel's figures in a run.

    Attributes:
        wheel: "left" or "right".
        step: Response to the step up (step and identification runs; the first level).
        step_down: Response to the step back to 0 (step runs with a rest).
        tracking: Tracking of the setpoint over the whole run.
    """

    wheel: Wheel
    step: StepMetrics | None
    step_down: StepMetrics | None
    tracking: TrackingMetrics | None


@dataclass(frozen=True)
class RunMetrics:
    """Everything the panel shows for one run.

    Attributes:
        run_id: The run's id.
        wheels: Per wheel (the stepped wheels for a step run, both otherwise).
        drift: Forward tests: the drift from truth (sim) or SLAM, whichever was recorded.
        turn: Turn tests: the turn by truth or SLAM.
    """

    run_id: int
    wheels: tuple[WheelMetrics, ...]
    drift: ForwardDrift | None = None
    turn: TurnError | None = None


def run_metrics(run: Run, *, band_floor_m_s: float = 0.0) -> RunMetrics:
    """The metrics of a run: step figures per wheel, tracking, and the motion tests' drift.

    Args:
        run: The run.
        band_floor_m_s: Smallest settling band, m/s (the speed measurement's quantum).
    """
    wheels: list[WheelMetrics] = []
    names: tuple[Wheel, ...] = ("left", "right")
    if isinstance(run.spec, StepSpec):
        names = run.spec.stepped
    for name in names:
        wheels.append(_wheel_metrics(run, name, band_floor_m_s))
    drift: ForwardDrift | None = None
    turn: TurnError | None = None
    pose = run.pose_trace("truth") or run.pose_trace("slam")
    spec = run.spec
    if pose is not None and isinstance(spec, MotionSpec):
        try:
            if spec.kind == "forward":
                drift = forward_drift(pose, spec.amount)
            else:
                turn = turn_error(pose, spec.amount)
        except MetricsError:
            pass
    return RunMetrics(run.id, tuple(wheels), drift, turn)


def _wheel_metrics(run: Run, name: Wheel, band_floor: float) -> WheelMetrics:
    trace = run.wheel(name)
    t, sp = run.t_s, trace.setpoint_m_s
    step = step_down = None
    if run.kind in ("wheel_step", "identify"):
        edges = np.nonzero(np.diff(sp) != 0.0)[0] + 1
        if edges.size:
            i = int(edges[0])
            end = float(t[edges[1]]) if edges.size > 1 else None
            step = _step_or_none(t, trace.measured_m_s, float(sp[i]), float(t[i]), end, band_floor)
        if run.kind == "wheel_step" and edges.size > 1:
            i = int(edges[-1])
            step_down = _step_or_none(
                t, trace.measured_m_s, float(sp[i]), float(t[i]), None, band_floor
            )
    tracking = None
    active = t >= 0.0
    if np.count_nonzero(active) >= 4:
        tracking = tracking_metrics(t[active], sp[active], trace.measured_m_s[active])
    return WheelMetrics(name, step, step_down, tracking)


def _step_or_none(
    t: FloatArray,
    y: FloatArray,
    target: float,
    step_time: float,
    end: float | None,
    band_floor: float,
) -> StepMetrics | None:
    try:
        return step_metrics(
            t, y, target=target, step_time_s=step_time, end_time_s=end, band_floor=band_floor
        )
    except MetricsError:
        return None
