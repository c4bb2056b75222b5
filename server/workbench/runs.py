"""A workbench run's record (wheel telemetry and poses around one test), its CSV, and the store.

A run is what the bot reported while one test ran: a wheel-speed step (MBOT_MOTOR_VEL_CMD), an
identification staircase, or a motion test (MOTION_CMD "forward d" / "turn θ"). Times are the
bot's clock, kept relative to the run's start (`t_s = 0` at the step, or at the motion command's
first tick), so runs line up when overlaid. Every array of a `WheelTrace` shares the run's
`t_s`; pose traces have their own times (SLAM_POSE comes at scan rate).

Pure: numpy and dataclasses, no I/O but building a CSV string.
"""

from __future__ import annotations

import io
import math
from collections import OrderedDict
from collections.abc import Sequence
from dataclasses import dataclass, replace
from typing import Literal

import numpy as np
import numpy.typing as npt

from botlab.messages import PidGains, WheelTelemetry
from botlab.types import Pose2D

FloatArray = npt.NDArray[np.float64]
Wheel = Literal["left", "right"]
WHEELS: tuple[Wheel, Wheel] = ("left", "right")
RunKind = Literal["wheel_step", "identify", "forward", "turn"]
PoseSource = Literal["truth", "slam", "odometry"]


class RunError(ValueError):
    """A run cannot be built or looked up (no samples, unknown id)."""


@dataclass(frozen=True)
class StepSpec:
    """A true wheel-speed step (no ramp) on one wheel or both.

    The setpoint jumps from 0 to `speed_m_s` on the chosen wheels (the other stays at 0), is held
    for `hold_s`, then drops to 0 for `rest_s` (so the step down is recorded too). The robot moves
    `speed_m_s · hold_s` (both wheels) or turns on the spot about the still wheel (one wheel):
    give it that much room.

    Attributes:
        wheels: "left", "right" or "both".
        speed_m_s: Step height, wheel ground speed, m/s (forward positive; negative backs up).
        hold_s: Time at the step, s (bot clock).
        rest_s: Time at 0 after it, s.
        pre_s: Time recorded at rest before the step, s.
    """

    wheels: Literal["left", "right", "both"] = "both"
    speed_m_s: float = 0.3
    hold_s: float = 1.5
    rest_s: float = 0.8
    pre_s: float = 0.2

    def __post_init__(self) -> None:
        if self.wheels not in ("left", "right", "both"):
            raise RunError(f"wheels must be left, right or both, not {self.wheels!r}")
        if not (math.isfinite(self.speed_m_s) and 0.0 < abs(self.speed_m_s) <= 1.0):
            raise RunError(
                f"step speed must be finite, nonzero and at most 1 m/s: {self.speed_m_s}"
            )
        if not (self.hold_s > 0.0 and self.rest_s >= 0.0 and self.pre_s >= 0.0):
            raise RunError("hold_s must be > 0, rest_s and pre_s >= 0")
        if self.hold_s + self.rest_s + self.pre_s > 30.0:
            raise RunError("a step run is at most 30 s long")

    def setpoints_m_s(self, level: float) -> tuple[float, float]:
        """(left, right) setpoints when the stepped wheels are at `level`, m/s."""
        return (
            level if self.wheels in ("left", "both") else 0.0,
            level if self.wheels in ("right", "both") else 0.0,
        )

    @property
    def stepped(self) -> tuple[Wheel, ...]:
        """The wheels that step."""
        return WHEELS if self.wheels == "both" else (self.wheels,)


@dataclass(frozen=True)
class StaircaseSpec:
    """An identification run: both wheels step through `levels_m_s`, `dwell_s` each, then 0.

    Several levels let the fit separate the motor's gain from its deadband (one level fixes only
    their combination).

    Attributes:
        levels_m_s: Setpoints in turn, m/s.
        dwell_s: Time at each level, s.
        pre_s: Time recorded at rest before the first level, s.
        rest_s: Time at 0 after the last level, s.
    """

    levels_m_s: tuple[float, ...] = (0.12, 0.3, 0.2)
    dwell_s: float = 0.8
    pre_s: float = 0.2
    rest_s: float = 0.6

    def __post_init__(self) -> None:
        if not self.levels_m_s or not all(
            math.isfinite(v) and abs(v) <= 1.0 for v in self.levels_m_s
        ):
            raise RunError("levels must be finite speeds of at most 1 m/s")
        if not (self.dwell_s > 0.0 and self.pre_s >= 0.0 and self.rest_s >= 0.0):
            raise RunError("dwell_s must be > 0, pre_s and rest_s >= 0")
        if self.pre_s + self.rest_s + self.dwell_s * len(self.levels_m_s) > 30.0:
            raise RunError("an identification run is at most 30 s long")


@dataclass(frozen=True)
class MotionSpec:
    """A motion test through MOTION_CMD: "forward d" or "turn θ".

    Attributes:
        kind: "forward" (amount in m) or "turn" (amount in rad, CCW positive).
        amount: Distance, m, or angle, rad.
        speed: Cruise speed, m/s or rad/s (0: the bot's default).
        settle_s: Time recorded after the command is done, s.
    """

    kind: Literal["forward", "turn"] = "forward"
    amount: float = 1.0
    speed: float = 0.0
    settle_s: float = 0.5

    def __post_init__(self) -> None:
        if self.kind not in ("forward", "turn"):
            raise RunError(f"a motion test is forward or turn, not {self.kind!r}")
        if not (math.isfinite(self.amount) and self.amount != 0.0):
            raise RunError(f"motion amount must be finite and nonzero: {self.amount}")
        if not (math.isfinite(self.speed) and self.speed >= 0.0 and self.settle_s >= 0.0):
            raise RunError("speed and settle_s must be finite and >= 0")


RunSpec = StepSpec | StaircaseSpec | MotionSpec


@dataclass(frozen=True, eq=False)
class WheelTrace:
    """One wheel's loop during a run, at the control rate; arrays (N,) on the run's `t_s`.

    Attributes:
        setpoint_m_s: Speed setpoint, m/s, forward positive.
        measured_m_s: Measured (filtered encoder) speed, m/s.
        duty: Motor duty applied, −1 … 1.
        integrator: PID integral term, duty.
    """

    setpoint_m_s: FloatArray
    measured_m_s: FloatArray
    duty: FloatArray
    integrator: FloatArray


@dataclass(frozen=True, eq=False)
class PoseTrace:
    """Poses from one source during a run; arrays (M,).

    Attributes:
        source: "truth" (TRUE_POSE, the sim), "slam" (SLAM_POSE) or "odometry" (MBOT_ODOMETRY).
        t_s: Time relative to the run's start, s.
        x_m: x, m, in the source's frame.
        y_m: y, m.
        theta_rad: Heading, rad (wrapped as reported).
    """

    source: PoseSource
    t_s: FloatArray
    x_m: FloatArray
    y_m: FloatArray
    theta_rad: FloatArray

    @classmethod
    def of(cls, source: PoseSource, poses: Sequence[Pose2D], t0_s: float) -> PoseTrace:
        """A trace of `poses` with times relative to `t0_s` (bot clock, s)."""
        arr = np.array([(p.t - t0_s, p.x, p.y, p.theta) for p in poses], dtype=np.float64)
        arr = arr.reshape(-1, 4)
        return cls(source, arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3])

    def __len__(self) -> int:
        return int(self.t_s.shape[0])


@dataclass(frozen=True, eq=False)
class Run:
    """One test's record.

    Attributes:
        kind: "wheel_step", "identify", "forward" or "turn".
        label: Short human description ("step both 0.30 m/s", "forward 1.00 m").
        spec: What was asked for.
        start_time_s: Bot time of `t_s = 0` (the step, or the motion command's first tick), s.
        t_s: (N,) times of the telemetry samples relative to `start_time_s`, s.
        left: Left wheel loop.
        right: Right wheel loop.
        gains: PID gains in force during the run (as PID_GAINS reported), if known.
        poses: Pose traces recorded (truth, SLAM, odometry: those that were published).
        outcome: "done", "aborted" (the bot ended the motion early), "interrupted" (the
            setpoint changed under the run: the watchdog or another command) or "cancelled".
        end_time_s: `t_s` where the test's command ended (the step's end, motion DONE), s.
        note: Why the run ended early, if it did.
        id: Number in the store (0 before it is stored).
    """

    kind: RunKind
    label: str
    spec: RunSpec
    start_time_s: float
    t_s: FloatArray
    left: WheelTrace
    right: WheelTrace
    gains: PidGains | None = None
    poses: tuple[PoseTrace, ...] = ()
    outcome: str = "done"
    end_time_s: float = 0.0
    note: str = ""
    id: int = 0

    def wheel(self, name: Wheel) -> WheelTrace:
        return self.left if name == "left" else self.right

    def pose_trace(self, source: PoseSource) -> PoseTrace | None:
        """The trace from `source`, or None if it was not recorded (or is empty)."""
        for trace in self.poses:
            if trace.source == source and len(trace) > 0:
                return trace
        return None


def wheel_traces(
    samples: Sequence[WheelTelemetry], t0_s: float
) -> tuple[FloatArray, WheelTrace, WheelTrace]:
    """(t_s relative to t0_s, left, right) from WHEEL_TELEMETRY samples in time order.

    Samples with a non-finite time, setpoint, speed or duty are dropped (the integrator may be
    NaN: a stock MBot does not report it); repeated times keep the first sample.

    Raises:
        RunError: when no sample is left.
    """
    rows = [(s.t, *s.setpoint_m_s, *s.measured_m_s, *s.duty, *s.integrator) for s in samples]
    arr = np.array(rows, dtype=np.float64).reshape(-1, 9)
    arr = arr[np.isfinite(arr[:, :7]).all(axis=1)]  # the integrator may be unknown (NaN)
    arr = arr[np.argsort(arr[:, 0], kind="stable")]
    if arr.shape[0] == 0:
        raise RunError("no wheel telemetry in the run")
    keep = np.concatenate(([True], np.diff(arr[:, 0]) > 0))
    arr = arr[keep]
    t = arr[:, 0] - t0_s
    left = WheelTrace(arr[:, 1], arr[:, 3], arr[:, 5], arr[:, 7])
    right = WheelTrace(arr[:, 2], arr[:, 4], arr[:, 6], arr[:, 8])
    return t, left, right


def setpoints_match(a: Sequence[float], b: Sequence[float]) -> bool:
    """Two (left, right) setpoints are equal to float32 precision (they cross the wire as such)."""
    return all(math.isclose(x, y, rel_tol=1e-5, abs_tol=1e-6) for x, y in zip(a, b, strict=True))


def step_start(samples: Sequence[WheelTelemetry], setpoints_m_s: tuple[float, float]) -> float:
    """Bot time of the first sample whose setpoints are `setpoints_m_s` (the step), s.

    Raises:
        RunError: when no sample shows them (the bot never took the command).
    """
    for s in samples:
        if setpoints_match(s.setpoint_m_s, setpoints_m_s):
            return s.t
    raise RunError(f"the bot never showed the setpoints {setpoints_m_s}")


# -- CSV ----------------------------------------------------------------------------------------

_WHEEL_COLUMNS = ("setpoint_m_s", "measured_m_s", "duty", "integrator")
_POSE_COLUMNS = ("x_m", "y_m", "theta_rad")


def run_csv(run: Run) -> str:
    """The run as CSV: `#` comment lines (kind, label, gains), a header, one row per time.

    Rows are the union of the telemetry and pose times (`t_s`, relative to the start); a column
    is empty where its source has no sample at that time (SLAM poses come at scan rate).
    Columns: t_s, left_/right_ setpoint_m_s, measured_m_s, duty, integrator, then x_m, y_m,
    theta_rad per pose source (`truth_x_m`, ...).
    """
    out = io.StringIO()
    out.write(f"# run {run.id}: {run.kind}, {run.label}, outcome {run.outcome}\n")
    out.write(
        f"# start_time_s {run.start_time_s:.6f} (bot clock), end at t_s {run.end_time_s:.3f}\n"
    )
    if run.gains is not None:
        for name in WHEELS:
            g = run.gains.left if name == "left" else run.gains.right
            out.write(
                f"# gains {name}: kp {g.kp:g} ki {g.ki:g} kd {g.kd:g} trim {g.trim:g} "
                f"integral_limit {g.integral_limit:g}\n"
            )
    columns: list[tuple[str, FloatArray, FloatArray]] = []
    for name in WHEELS:
        trace = run.wheel(name)
        columns += [(f"{name}_{c}", run.t_s, getattr(trace, c)) for c in _WHEEL_COLUMNS]
    for pose in run.poses:
        columns += [(f"{pose.source}_{c}", pose.t_s, getattr(pose, c)) for c in _POSE_COLUMNS]
    times = np.unique(np.concatenate([run.t_s, *(p.t_s for p in run.poses)]))
    out.write(",".join(["t_s", *(c[0] for c in columns)]) + "\n")
    cells = [_column_cells(times, t, v) for _, t, v in columns]
    for i, t in enumerate(times):
        out.write(",".join([f"{t:.4f}", *(col[i] for col in cells)]) + "\n")
    return out.getvalue()


def _column_cells(times: FloatArray, t: FloatArray, values: FloatArray) -> list[str]:
    cells = [""] * len(times)
    for i, v in zip(np.searchsorted(times, t), values, strict=True):
        cells[int(i)] = f"{v:.6g}" if math.isfinite(v) else ""
    return cells


# -- the store ----------------------------------------------------------------------------------


class RunStore:
    """Runs kept for overlay and export, newest last; the oldest go beyond `capacity`.

    Args:
        capacity: Largest number of runs kept (≥ 1).
    """

    def __init__(self, capacity: int = 50) -> None:
        self.capacity = max(1, capacity)
        self._runs: OrderedDict[int, Run] = OrderedDict()
        self._next_id = 1

    def add(self, run: Run) -> Run:
        """Store `run` under a new id; returns the stored run (with its id)."""
        stored = replace(run, id=self._next_id)
        self._next_id += 1
        self._runs[stored.id] = stored
        while len(self._runs) > self.capacity:
            self._runs.popitem(last=False)
        return stored

    def get(self, run_id: int) -> Run:
        """The run stored under `run_id`.

        Raises:
            RunError: when there is none (never stored, or dropped as the oldest).
        """
        try:
            return self._runs[run_id]
        except KeyError:
            raise RunError(f"no run {run_id} (kept: {list(self._runs)})") from None

    def remove(self, run_id: int) -> None:
        self.get(run_id)
        del self._runs[run_id]

    def runs(self) -> list[Run]:
        """All kept runs, oldest first."""
        return list(self._runs.values())

    def previous(self, run_id: int) -> Run | None:
        """The latest run before `run_id` of the same kind and shape, to overlay with it.

        Same kind, and the same stepped wheels (steps) or motion kind and direction: the
        before/after pair of a gain change.
        """
        run = self.get(run_id)
        earlier = [r for r in self._runs.values() if r.id < run_id and _comparable(r, run)]
        return earlier[-1] if earlier else None

    def __len__(self) -> int:
        return len(self._runs)


def _comparable(a: Run, b: Run) -> bool:
    if a.kind != b.kind:
        return False
    if isinstance(a.spec, StepSpec) and isinstance(b.spec, StepSpec):
        return a.spec.wheels == b.spec.wheels
    if isinstance(a.spec, MotionSpec) and isinstance(b.spec, MotionSpec):
        return a.spec.kind == b.spec.kind and math.copysign(1, a.spec.amount) == math.copysign(
            1, b.spec.amount
        )
    return True
