"""The workbench's procedures on the bus: true steps, motion tests, identification, gyro checks.

`Workbench(bus)` subscribes to what the bot reports (WHEEL_TELEMETRY, PID_GAINS, MOTION_STATUS,
ODOMETRY_STATUS, MBOT_ODOMETRY, MBOT_IMU, MBOT_ENCODERS, TRUE_POSE, SLAM_POSE) and starts the
bus's dispatch thread if it is not running. Each procedure blocks its caller until done and
returns dataclasses of `server.workbench`; one runs at a time.

- Wheel-speed steps and the identification staircase go out on MBOT_MOTOR_VEL_CMD (MBot signs:
  left rad/s forward-positive, right forward-negative, nominal wheel radius): the bot's
  wheel-speed mode puts the setpoint straight into its PID, so the step has no ramp. The
  schedule is kept on the bot's clock, from WHEEL_TELEMETRY: a segment starts when the bot shows
  its setpoints, and the setpoint is re-sent every `resend_s` of bot time (the watchdog stops the
  motors 0.5 s after the last command), and every `keepalive_s` of wall time as well. A
  setpoint that changes under the run (the watchdog, a teleop command) ends it as "interrupted".
- Motion tests send MOTION_CMD with a fresh id (re-sent only while MOTION_STATUS has not shown
  it: a re-send restarts a motion) and end `settle_s` after MOTION_STATUS shows DONE or ABORTED.
- Wall time is used only to notice a silent bot (`stall_timeout_s` without telemetry) and to
  give up on a command nobody answers. Those waits, and the time they count, go through one
  `Waits`: the wall's by default (the bus's thread delivers the messages), or a lockstep sim's
  (`server.lockstep.LockstepWaits`: each wait is one step of the fake bot in this thread, the
  time is sim time, and a run is the same bit for bit on an idle or a loaded machine).

WHEEL_TELEMETRY comes from the BotLab firmware (`bot/`, the fake bot). A stock MBot has none:
until one is seen, MBOT_MOTOR_VEL and MBOT_MOTOR_PWM of the same tick stand in (measured speed
and duty; the setpoint is the one last sent, from the first sample whose duty moved towards it:
an interruption goes unseen, and the integrator is unknown). A stock MBot takes no MOTION_CMD
or PID_GAINS_SET: steps and their metrics work, and the identification (but the prediction uses
the BotLab PID). A sim run as fast as the CPU allows (`--speed 0`) outruns the re-sends: use a
paced sim.
"""

from __future__ import annotations

import itertools
import logging
import math
import random
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Protocol, TypeVar

from bot.calibration.procedure import measure_runs
from bot.calibration.umbmark import (
    CalibrationError,
    CalibrationResult,
    Direction,
    SquareRun,
    square_starts,
)
from botlab import channels as ch
from botlab import codec
from botlab.bus import Bus, Encoder
from botlab.codes import MotionKind, MotionState
from botlab.messages import (
    EncoderReading,
    ImuReading,
    MotionCommand,
    MotionStatus,
    MotorPwm,
    MotorVelocities,
    OdometryCalibration,
    OdometryStatus,
    PidGains,
    WheelGains,
    WheelTelemetry,
)
from botlab.types import Pose2D, wrap_angle
from server.workbench.gyro import (
    GyroBias,
    GyroThresholdReport,
    gyro_bias,
    gyro_threshold,
    heading_increments,
)
from server.workbench.metrics import RunMetrics, run_metrics
from server.workbench.runs import (
    MotionSpec,
    PoseTrace,
    Run,
    RunError,
    RunKind,
    RunStore,
    StaircaseSpec,
    StepSpec,
    setpoints_match,
    wheel_traces,
)
from server.workbench.umbmark import (
    LEGS_PER_SQUARE,
    CalibrationPanel,
    Phase,
    UmbmarkProgress,
    calibration_panel,
    progress,
)

if TYPE_CHECKING:  # the tuning assistant (numba, scipy) is loaded when it first runs
    from server.workbench.tuning import Feedforward, TuningProposal, TuningRule

log = logging.getLogger(__name__)
QUEUE_CAPACITY = 2000
"""Messages LCM keeps per subscription (its default of 30 is half a second of one 50 Hz
channel at 1×, a few ticks at 8×, and lost telemetry leaves gaps in a run)."""
SQUARE_SETTLE_S = 0.5
"""Bot time at rest after a square before its end is read, s."""
PLACE_TOLERANCE_M = 0.02
"""The sim's robot counts as on its mark within this distance, m."""
DUTY_REACTION = 0.05
"""A stock MBot's duty moving this much towards a new setpoint shows it took it (duty)."""
T = TypeVar("T")
Setpoints = tuple[float, float]


class WorkbenchError(RuntimeError):
    """A procedure could not run (no bot, a run in progress, the bot moved, nobody answered)."""


class Waits(Protocol):
    """How a procedure waits for the bot's messages, and the clock its timeouts count on."""

    def now_s(self) -> float:
        """The time now, s (monotonic)."""
        ...

    def wait(self, cond: threading.Condition, timeout_s: float) -> None:
        """Let the bot's messages come, for `timeout_s` at most (`cond` is held by the caller
        and may be released meanwhile, as `Condition.wait` does)."""
        ...


class WallWaits:
    """The default: the bus's own thread delivers the messages; the wall clock times out."""

    def now_s(self) -> float:
        return time.monotonic()

    def wait(self, cond: threading.Condition, timeout_s: float) -> None:
        cond.wait(timeout_s)


@dataclass(frozen=True)
class WorkbenchConfig:
    """How the procedures talk to the bot.

    Attributes:
        wheel_radius_m: Wheel radius for MBOT_MOTOR_VEL_CMD's rad/s, m (the MBot's nominal).
        resend_s: Bot time between re-sends of a wheel-speed setpoint, s (watchdog 0.5 s).
        keepalive_s: Wall time between re-sends too, s: a sim catching up after a stall runs
            its clock faster than telemetry comes in, and the watchdog runs on its clock.
            (Wall time here and below: the time of the workbench's `Waits`, the wall's by
            default, a lockstep's sim time.)
        motion_resend_s: Bot time after which a MOTION_CMD not yet in MOTION_STATUS is re-sent, s
            (and `motion_resend_wall_s` of wall time: a re-send restarts the motion).
        motion_resend_wall_s: See `motion_resend_s`, wall s.
        still_speed_m_s: Both wheels slower than this count as at rest, m/s.
        stall_timeout_s: Wall time without WHEEL_TELEMETRY after which a run fails, s.
        answer_timeout_s: Wall time a setting (gains, odometry config) may take to show, s.
        band_floor_m_s: Smallest settling band of the metrics, m/s: about one encoder count per
            control period at the nominal 16 mm wheel (π · 32 mm / 480 counts · 50 Hz ≈ 10 mm/s)
            halved by the bot's speed filter.
        run_capacity: Runs kept in the store.
    """

    wheel_radius_m: float = 0.016
    resend_s: float = 0.1
    keepalive_s: float = 0.02
    motion_resend_s: float = 0.5
    motion_resend_wall_s: float = 1.0
    still_speed_m_s: float = 0.02
    stall_timeout_s: float = 5.0
    answer_timeout_s: float = 5.0
    band_floor_m_s: float = 0.005
    run_capacity: int = 50


@dataclass
class _Recording:
    """What the bot reported while a run was recorded."""

    telemetry: list[WheelTelemetry] = field(default_factory=list)
    truth: list[Pose2D] = field(default_factory=list)
    slam: list[Pose2D] = field(default_factory=list)
    odometry: list[Pose2D] = field(default_factory=list)
    imu: list[ImuReading] = field(default_factory=list)
    encoders: list[EncoderReading] = field(default_factory=list)


@dataclass
class _Schedule:
    """Setpoint segments ((left, right) m/s, duration s) followed on the bot's clock."""

    segments: list[tuple[Setpoints, float]]
    index: int = 0
    shown_at: list[float | None] = field(default_factory=list)
    last_sent_t: float | None = None
    current: Setpoints | None = None
    finished: bool = False
    interrupted: str | None = None

    def __post_init__(self) -> None:
        self.shown_at = [None] * len(self.segments)

    def advance(self, tel: WheelTelemetry, resend_s: float) -> Setpoints | None:
        """Follow the schedule at this sample; the setpoints to send now, or None."""
        if self.finished or self.interrupted:
            return None
        want, duration = self.segments[self.index]
        shown = self.shown_at[self.index]
        matches = setpoints_match(tel.setpoint_m_s, want)
        if shown is None:
            if matches and (self.index == 0 or self.last_sent_t is not None):
                self.shown_at[self.index] = shown = tel.t
        elif not matches:
            self.interrupted = (
                f"the bot's setpoints changed to {tel.setpoint_m_s} during the run "
                "(the watchdog, or another command)"
            )
            return None
        if shown is not None and tel.t - shown >= duration - 1e-6:
            self.index += 1
            if self.index == len(self.segments):
                self.finished = True
                return None
            self.last_sent_t = tel.t
            self.current = self.segments[self.index][0]
            return self.current
        if self.last_sent_t is None or tel.t - self.last_sent_t >= resend_s - 1e-6:
            self.last_sent_t = tel.t
            self.current = want
            return want
        return None


@dataclass
class _MotionJob:
    """A motion command followed through MOTION_STATUS, on the bot's clock."""

    command: MotionCommand
    settle_s: float
    sent_t: float | None = None
    sent_wall: float = 0.0
    """When it was sent, s of the workbench's `Waits` clock (the wall's by default)."""
    seen: bool = False
    state: MotionState | None = None
    end_t: float | None = None
    finished: bool = False

    def on_status(self, status: MotionStatus) -> None:
        if status.id != self.command.id:
            return
        self.seen = True
        self.state = status.state
        if status.state in (MotionState.DONE, MotionState.ABORTED) and self.end_t is None:
            self.end_t = status.t

    def advance(
        self, tel: WheelTelemetry, resend_s: float, resend_wall_s: float, now: float
    ) -> bool:
        """True when the command should be (re)sent now (`now`: the workbench's clock, s).

        A re-send restarts the motion on the bot (aborting the first, if it did arrive), so it
        goes out only for a command unseen for `resend_s` of bot time and `resend_wall_s` of
        wall time (a MOTION_STATUS merely late on a loaded machine must not trigger it).
        """
        if self.end_t is not None and tel.t - self.end_t >= self.settle_s - 1e-6:
            self.finished = True
        if self.seen or self.finished:
            return False
        if self.sent_t is None or (
            tel.t - self.sent_t >= resend_s and now - self.sent_wall >= resend_wall_s
        ):
            self.sent_t, self.sent_wall = tel.t, now
            return True
        return False


class Sender(Protocol):
    """What publishes the workbench's commands: `Bus.send`, or the server's one publisher."""

    def send(self, channel: str, codec: Encoder[T], value: T) -> None: ...


class Workbench:
    """The workbench's procedures on the bot at the other end of `bus`.

    Args:
        bus: An open bus (its dispatch thread is started if it is not running).
        config: Settings.
        store: Where runs are kept (a new one by default).
        sender: Publishes the commands (MBOT_MOTOR_VEL_CMD, MOTION_CMD, PID_GAINS_SET,
            ODOMETRY_CONFIG); the bus itself by default. A server whose publishing goes through
            one place passes that here.
        waits: How procedures wait and time out (`Waits`): by default on the wall clock, with
            the bus's dispatch thread started here; given, its owner delivers the bus's
            messages (a lockstep steps the sim and hands them over in the waiting thread).
    """

    def __init__(
        self,
        bus: Bus,
        config: WorkbenchConfig | None = None,
        store: RunStore | None = None,
        *,
        sender: Sender | None = None,
        waits: Waits | None = None,
    ) -> None:
        self.bus = bus
        self.waits: Waits = waits or WallWaits()
        self.sender: Sender = sender or bus
        self.config = config or WorkbenchConfig()
        self.store = store or RunStore(self.config.run_capacity)
        self._cond = threading.Condition()
        self._busy = threading.Lock()
        self._recording: _Recording | None = None
        self._schedule: _Schedule | None = None
        self._motion: _MotionJob | None = None
        self._telemetry: WheelTelemetry | None = None
        self._telemetry_wall = 0.0
        self._gains: PidGains | None = None
        self._odometry_status: OdometryStatus | None = None
        self._latest: dict[str, Any] = {}
        self._marks: dict[Direction, Pose2D] | None = None
        self._pwm: MotorPwm | None = None
        self._vel: MotorVelocities | None = None
        self._stand_in_t: float | None = None
        self._stand_in_duty: Setpoints | None = None
        self._taken_setpoints: Setpoints | None = None
        self._sent_setpoints: Setpoints | None = None
        self.native_telemetry = False
        """WHEEL_TELEMETRY seen; until then a stock MBot's MBOT_MOTOR_VEL / _PWM stand in."""
        self._ids = itertools.count(random.randrange(1 << 20) * 64 + 1)
        self.dropped: dict[str, int] = {}
        """Messages per channel whose handling failed (those that did not decode are counted
        in the bus's `stats`)."""
        handlers: dict[str, Callable[[Any], None]] = {
            ch.WHEEL_TELEMETRY: self._on_native_telemetry,
            ch.MBOT_MOTOR_VEL: self._on_motor_velocities,
            ch.MBOT_MOTOR_PWM: self._on_motor_pwm,
            ch.PID_GAINS: self._on_gains,
            ch.MOTION_STATUS: self._on_motion_status,
            ch.ODOMETRY_STATUS: self._on_odometry_status,
            ch.TRUE_POSE: self._recorder("truth"),
            ch.SLAM_POSE: self._recorder("slam"),
            ch.MBOT_ODOMETRY: self._recorder("odometry"),
            ch.MBOT_IMU: self._recorder("imu"),
            ch.MBOT_ENCODERS: self._recorder("encoders"),
        }
        for channel, handler in handlers.items():
            self._subscribe(channel, handler)
        if waits is None:
            bus.start()

    # -- what the bot reports (bus thread) ------------------------------------------------------
    def _subscribe(self, channel: str, handler: Callable[[Any], None]) -> None:
        """Decode with the channel's codec (once for the ground station's intake and the
        workbench: they share the bus's subscription); a deep LCM queue, so a busy moment
        loses no sample."""
        self.dropped[channel] = 0

        def on_value(value: Any) -> None:
            try:
                handler(value)
            except Exception:
                self.dropped[channel] += 1
                log.debug("dropped a %s message", channel, exc_info=True)

        message_codec = codec.channel_codec(channel)
        self.bus.subscribe(channel, message_codec, on_value, queue_capacity=QUEUE_CAPACITY)

    def _recorder(self, name: str) -> Callable[[Any], None]:
        def record(value: Any) -> None:
            self._latest[name] = value
            rec = self._recording
            if rec is not None:
                getattr(rec, name).append(value)

        return record

    def _on_native_telemetry(self, tel: WheelTelemetry) -> None:
        self.native_telemetry = True
        self._on_telemetry(tel)

    def _on_motor_pwm(self, pwm: MotorPwm) -> None:
        self._pwm = pwm
        self._stand_in()

    def _on_motor_velocities(self, vel: MotorVelocities) -> None:
        self._vel = vel
        self._stand_in()

    def _stand_in(self) -> None:
        """A stock MBot (no WHEEL_TELEMETRY): its wheel loop from MBOT_MOTOR_VEL and _PWM."""
        vel, pwm = self._vel, self._pwm
        if self.native_telemetry or vel is None or pwm is None or abs(pwm.t - vel.t) > 1e-4:
            return
        if vel.t == self._stand_in_t:
            return
        self._stand_in_t = vel.t
        r = self.config.wheel_radius_m
        measured = (vel.left_rad_s * r, -vel.right_rad_s * r)
        duty = (pwm.left, -pwm.right)
        setpoints = self._stand_in_setpoints(duty, measured)
        self._on_telemetry(WheelTelemetry(vel.t, setpoints, measured, duty, (math.nan, math.nan)))

    def _stand_in_setpoints(self, duty: Setpoints, measured: Setpoints) -> Setpoints:
        """The setpoints a stock MBot is taken to have: the last sent, once its duty reacted.

        A new setpoint counts as taken on the first sample whose duty moved its way by more
        than `DUTY_REACTION` (a PID answers a step at once), or at once when it is 0 and the
        wheels stand still with no duty (nothing to react).
        """
        sent, taken, before = self._sent_setpoints, self._taken_setpoints, self._stand_in_duty
        self._stand_in_duty = duty
        if sent is None or sent == taken:
            return taken or (math.nan, math.nan)
        at_rest = max(abs(v) for v in (*sent, *duty)) == 0.0 and max(map(abs, measured)) < (
            self.config.still_speed_m_s
        )
        old = taken or (0.0, 0.0)
        reacted = before is not None and any(
            (d - b) * math.copysign(1.0, s - o) > DUTY_REACTION
            for d, b, s, o in zip(duty, before, sent, old, strict=True)
            if s != o
        )
        if at_rest or reacted:
            self._taken_setpoints = sent
        return self._taken_setpoints or (math.nan, math.nan)

    def _on_telemetry(self, tel: WheelTelemetry) -> None:
        with self._cond:
            self._telemetry, self._telemetry_wall = tel, self.waits.now_s()
            if self._recording is not None:
                self._recording.telemetry.append(tel)
            if self._schedule is not None:
                setpoints = self._schedule.advance(tel, self.config.resend_s)
                if setpoints is not None:
                    self._send_wheels(setpoints, tel.t)
            motion = self._motion
            resend = (self.config.motion_resend_s, self.config.motion_resend_wall_s)
            if motion is not None and motion.advance(tel, *resend, self.waits.now_s()):
                self.sender.send(ch.MOTION_CMD, codec.MOTION_CMD, motion.command)
            self._cond.notify_all()

    def _on_gains(self, gains: PidGains) -> None:
        with self._cond:
            self._gains = gains
            self._cond.notify_all()

    def _on_motion_status(self, status: MotionStatus) -> None:
        with self._cond:
            if self._motion is not None:
                self._motion.on_status(status)
            self._cond.notify_all()

    def _on_odometry_status(self, status: OdometryStatus) -> None:
        with self._cond:
            self._odometry_status = status
            self._cond.notify_all()

    def _telemetry_t(self) -> float:
        return self._telemetry.t if self._telemetry is not None else 0.0

    def _send_wheels(self, setpoints: Setpoints, t: float) -> None:
        r = self.config.wheel_radius_m
        left, right = setpoints
        self._sent_setpoints = setpoints
        self.sender.send(
            ch.MBOT_MOTOR_VEL_CMD, codec.MOTOR_VELOCITIES, MotorVelocities(t, left / r, -right / r)
        )

    # -- state ------------------------------------------------------------------------------
    @property
    def gains(self) -> PidGains | None:
        """The gains the bot last reported (PID_GAINS), if any."""
        return self._gains

    @property
    def odometry_status(self) -> OdometryStatus | None:
        """The bot's last ODOMETRY_STATUS, if any."""
        return self._odometry_status

    def wait_for_bot(self, timeout_s: float | None = None) -> WheelTelemetry:
        """The next WHEEL_TELEMETRY sample (the bot is alive).

        Raises:
            WorkbenchError: when none comes within `timeout_s` (default stall_timeout_s).
        """
        timeout = self.config.stall_timeout_s if timeout_s is None else timeout_s
        with self._cond:
            before = self._telemetry
            if not self._wait_until(lambda: self._telemetry is not before, timeout):
                raise WorkbenchError(f"no WHEEL_TELEMETRY from the bot in {timeout} s")
            assert self._telemetry is not None
            return self._telemetry

    def _wait(self, get: Callable[[], T | None], what: str, timeout_s: float) -> T:
        with self._cond:
            if not self._wait_until(lambda: get() is not None, timeout_s):
                raise WorkbenchError(f"no {what} from the bot in {timeout_s} s")
            value = get()
            assert value is not None
            return value

    def _wait_until(self, predicate: Callable[[], object], timeout_s: float) -> bool:
        """`Condition.wait_for` on the workbench's `Waits` (`self._cond` held): whether
        `predicate()` came true within `timeout_s`."""
        deadline = self.waits.now_s() + timeout_s
        while not predicate():
            remaining = deadline - self.waits.now_s()
            if remaining <= 0:
                return bool(predicate())
            self.waits.wait(self._cond, remaining)
        return True

    # -- runs ---------------------------------------------------------------------------------
    def step(self, spec: StepSpec, *, cancel: threading.Event | None = None) -> Run:
        """Run a true wheel-speed step and keep it in the store.

        Raises:
            WorkbenchError: when the bot is silent, moving, or another run is going.
        """
        up = spec.setpoints_m_s(spec.speed_m_s)
        segments = [((0.0, 0.0), spec.pre_s), (up, spec.hold_s), ((0.0, 0.0), spec.rest_s)]
        label = f"step {spec.wheels} {spec.speed_m_s:.2f} m/s"
        return self._scheduled_run("wheel_step", label, spec, segments, cancel)

    def staircase(self, spec: StaircaseSpec, *, cancel: threading.Event | None = None) -> Run:
        """Run an identification staircase (both wheels) and keep it in the store."""
        segments = [((0.0, 0.0), spec.pre_s)]
        segments += [((v, v), spec.dwell_s) for v in spec.levels_m_s]
        segments.append(((0.0, 0.0), spec.rest_s))
        levels = ", ".join(f"{v:.2f}" for v in spec.levels_m_s)
        return self._scheduled_run("identify", f"staircase {levels} m/s", spec, segments, cancel)

    def motion_test(self, spec: MotionSpec, *, cancel: threading.Event | None = None) -> Run:
        """Run "forward d" or "turn θ" through MOTION_CMD and keep the run in the store."""
        with self._exclusive():
            rec, job, outcome = self._run_motion(spec, cancel)
        start = _motion_start(rec.telemetry, job)
        end = (job.end_t if job.end_t is not None else rec.telemetry[-1].t) - start
        unit = "m" if spec.kind == "forward" else "rad"
        label = f"{spec.kind} {spec.amount:.2f} {unit}"
        run = self._build_run(spec.kind, label, spec, rec, start, outcome, end)
        return self.store.add(run)

    def metrics(self, run: Run) -> RunMetrics:
        """The run's metrics (settling band floored at `band_floor_m_s`)."""
        return run_metrics(run, band_floor_m_s=self.config.band_floor_m_s)

    def _scheduled_run(
        self,
        kind: RunKind,
        label: str,
        spec: StepSpec | StaircaseSpec,
        segments: list[tuple[Setpoints, float]],
        cancel: threading.Event | None,
    ) -> Run:
        with self._exclusive():
            self._require_rest()
            schedule = _Schedule(segments)
            rec = self._record_until(lambda: schedule.finished or schedule.interrupted, cancel,
                                     schedule=schedule)  # fmt: skip
        outcome = "done" if schedule.finished else "interrupted"
        if cancel is not None and cancel.is_set():
            outcome = "cancelled"
        if schedule.interrupted:
            log.warning("%s: %s", label, schedule.interrupted)
        start = schedule.shown_at[1]
        if start is None:
            raise WorkbenchError(f"{label}: the bot never took the setpoint ({outcome})")
        end_shown = schedule.shown_at[-1]
        end = (end_shown if end_shown is not None else rec.telemetry[-1].t) - start
        run = self._build_run(kind, label, spec, rec, start, outcome, end)
        return self.store.add(replace(run, note=schedule.interrupted or ""))

    def _run_motion(
        self, spec: MotionSpec, cancel: threading.Event | None
    ) -> tuple[_Recording, _MotionJob, str]:
        kind = MotionKind.FORWARD if spec.kind == "forward" else MotionKind.TURN
        command = MotionCommand.of(kind, spec.amount, speed=spec.speed, id=next(self._ids))
        job = _MotionJob(command, spec.settle_s)
        rec = self._record_until(lambda: job.finished, cancel, motion=job)
        if cancel is not None and cancel.is_set():
            self.sender.send(ch.MOTION_CMD, codec.MOTION_CMD, MotionCommand(MotionKind.STOP))
            return rec, job, "cancelled"
        return rec, job, "done" if job.state == MotionState.DONE else "aborted"

    def _record_until(
        self,
        done: Callable[[], object],
        cancel: threading.Event | None,
        *,
        schedule: _Schedule | None = None,
        motion: _MotionJob | None = None,
    ) -> _Recording:
        """Record while the telemetry handler drives `schedule` or `motion`, until `done()`."""
        self.wait_for_bot()
        rec = _Recording()
        with self._cond:
            self._recording, self._schedule, self._motion = rec, schedule, motion
        keepalive = self.config.keepalive_s
        last_keepalive = self.waits.now_s()
        try:
            with self._cond:
                while not done():
                    if cancel is not None and cancel.is_set():
                        break
                    self.waits.wait(self._cond, keepalive)
                    now = self.waits.now_s()
                    if now - self._telemetry_wall > self.config.stall_timeout_s:
                        raise WorkbenchError("the bot stopped sending WHEEL_TELEMETRY")
                    current = schedule.current if schedule is not None else None
                    if current is not None and not done() and now - last_keepalive >= keepalive:
                        self._send_wheels(current, self._telemetry_t())
                        last_keepalive = now
        finally:
            with self._cond:
                self._recording = self._schedule = self._motion = None
            if schedule is not None and not schedule.finished:
                self._send_wheels((0.0, 0.0), 0.0)
        if not rec.telemetry:
            raise WorkbenchError("no WHEEL_TELEMETRY during the run")
        return rec

    def _build_run(
        self,
        kind: RunKind,
        label: str,
        spec: StepSpec | StaircaseSpec | MotionSpec,
        rec: _Recording,
        start: float,
        outcome: str,
        end: float,
    ) -> Run:
        t, left, right = wheel_traces(rec.telemetry, start)
        poses = tuple(
            PoseTrace.of(source, getattr(rec, source), start)
            for source in ("truth", "slam", "odometry")
            if getattr(rec, source)
        )
        return Run(kind, label, spec, start, t, left, right, self._gains, poses, outcome, end)

    def _require_rest(self) -> None:
        tel = self.wait_for_bot()
        speed = max(abs(v) for v in tel.measured_m_s)
        if speed > self.config.still_speed_m_s:
            raise WorkbenchError(f"the bot is moving ({speed:.3f} m/s): stop it first")

    def _exclusive(self) -> _Exclusive:
        return _Exclusive(self._busy)

    # -- tuning ----------------------------------------------------------------------------------
    def identify(
        self,
        spec: StaircaseSpec | None = None,
        *,
        rule: TuningRule = "simc",
        closed_loop_tau_s: float | None = None,
        feedforward: Feedforward = "none",
        setpoint_m_s: float = 0.3,
        cancel: threading.Event | None = None,
    ) -> tuple[Run, TuningProposal]:
        """Run the staircase, identify both wheels, propose gains and predict (nothing applied).

        Raises:
            WorkbenchError: when the bot has not reported its gains.
            IdentificationError: when the run cannot identify a wheel.
        """
        from server.workbench.tuning import identify_run, tuning_proposal

        run = self.staircase(spec or StaircaseSpec(), cancel=cancel)
        current = run.gains or self._wait(lambda: self._gains, "PID_GAINS", 2.0)
        proposal = tuning_proposal(
            identify_run(run),
            current,
            rule=rule,
            closed_loop_tau_s=closed_loop_tau_s,
            feedforward=feedforward,
            setpoint_m_s=setpoint_m_s,
        )
        return run, proposal

    def apply_gains(self, gains: PidGains) -> PidGains:
        """Send `gains` on PID_GAINS_SET (re-sent) until PID_GAINS shows them; what it shows.

        Raises:
            WorkbenchError: when the bot does not show them within `answer_timeout_s`.
        """

        def shown() -> PidGains | None:
            g = self._gains
            return g if g is not None and _gains_equal(g, gains) else None

        return self._send_until(ch.PID_GAINS_SET, codec.PID_GAINS, gains, shown, "PID_GAINS")

    # -- odometry settings and the gyro ----------------------------------------------------------
    def configure_odometry(self, change: OdometryCalibration) -> OdometryStatus:
        """Send ODOMETRY_CONFIG (0 keeps a value) until ODOMETRY_STATUS shows it in force."""

        def shown() -> OdometryStatus | None:
            s = self._odometry_status
            return s if s is not None and _odometry_shows(s, change) else None

        return self._send_until(
            ch.ODOMETRY_CONFIG, codec.ODOMETRY_CALIBRATION, change, shown, "ODOMETRY_STATUS"
        )

    def measure_gyro_bias(
        self, duration_s: float = 5.0, *, batches: int = 10, settle_s: float = 0.5
    ) -> GyroBias:
        """The gyro's bias with its uncertainty over `duration_s` of bot time at rest.

        The window starts once the encoders have shown no count for `settle_s` (a wheel that
        coasts after a run is not at rest); every count within it restarts the window, and the
        measurement fails if the robot does not keep still for it within `duration_s + 5 s`.

        Raises:
            WorkbenchError: when the robot keeps moving or the IMU is silent.
        """
        if not duration_s > 0.0:
            raise WorkbenchError(f"duration_s must be > 0, got {duration_s}")
        with self._exclusive():
            rec = _Recording()
            with self._cond:
                self._recording = rec
            try:
                still_from = self._wait_still(rec, duration_s, settle_s)
            finally:
                with self._cond:
                    self._recording = None
        imu = [m for m in rec.imu if m.t >= still_from]
        if not imu:
            raise WorkbenchError("no MBOT_IMU during the bias measurement")
        status = self._odometry_status
        return gyro_bias(
            [m.t for m in imu],
            [m.gyro_z_rad_s for m in imu],
            onboard_rad_s=status.gyro_bias_rad_s if status is not None else None,
            batches=batches,
        )

    def _wait_still(self, rec: _Recording, duration_s: float, settle_s: float) -> float:
        """Bot time from which the encoders stayed still for `duration_s` (after `settle_s`)."""
        begin = self.wait_for_bot().t
        still_from = begin + settle_s
        seen = 0
        with self._cond:
            while True:
                for enc in rec.encoders[seen:]:
                    if enc.delta_left or enc.delta_right:
                        still_from = enc.t + settle_s
                seen = len(rec.encoders)
                now = self._telemetry.t if self._telemetry is not None else begin
                if now - still_from >= duration_s:
                    return still_from
                if now - begin > duration_s + settle_s + 5.0:
                    raise WorkbenchError("the robot does not keep still: the bias needs it at rest")
                self.waits.wait(self._cond, 0.05)
                if self.waits.now_s() - self._telemetry_wall > self.config.stall_timeout_s:
                    raise WorkbenchError("the bot stopped sending WHEEL_TELEMETRY")

    def gyro_threshold_procedure(
        self,
        motions: Sequence[MotionSpec] = (
            MotionSpec("turn", math.pi / 2),
            MotionSpec("turn", -math.pi / 2),
            MotionSpec("forward", 0.3),
            MotionSpec("forward", -0.3),
        ),
        *,
        quantile: float = 0.999,
        margin: float = 1.5,
    ) -> GyroThresholdReport:
        """Drive `motions` with gyrodometry off; the disagreement report and a threshold.

        The gyrodometry setting in force is restored afterwards; nothing else is changed
        (apply the proposal with `configure_odometry`). The motions end where they began.
        """
        before = self._wait(lambda: self._odometry_status, "ODOMETRY_STATUS", 2.0)
        if before.gyrodometry_enabled:
            self.configure_odometry(OdometryCalibration(gyrodometry_enabled=False))
        wheel: list[float] = []
        gyro: list[float] = []
        try:
            for spec in motions:
                with self._exclusive():
                    self._require_rest()
                    rec, _, outcome = self._run_motion(spec, None)
                if outcome != "done":
                    raise WorkbenchError(f"{spec.kind} {spec.amount} ended {outcome}")
                dw, dg = heading_increments(
                    [p.t for p in rec.odometry],
                    [p.theta for p in rec.odometry],
                    [m.t for m in rec.imu],
                    [m.gyro_z_rad_s for m in rec.imu],
                    bias_rad_s=before.gyro_bias_rad_s,
                )
                wheel += dw.tolist()
                gyro += dg.tolist()
        finally:
            if before.gyrodometry_enabled:
                self.configure_odometry(OdometryCalibration(gyrodometry_enabled=True))
        return gyro_threshold(
            wheel,
            gyro,
            current_threshold_rad=before.gyro_threshold_rad,
            quantile=quantile,
            margin=margin,
        )

    # -- UMBmark -----------------------------------------------------------------------------------
    def umbmark(
        self,
        *,
        runs: int = 5,
        side_m: float = 1.0,
        speed_m_s: float = 0.0,
        ask: Callable[[str], str] | None = None,
        on_progress: Callable[[UmbmarkProgress], None] | None = None,
        cancel: threading.Event | None = None,
    ) -> CalibrationPanel:
        """UMBmark with the factors in force: the "before" scatter and the new factors.

        With `ask=None` (the sim) the true ends come from TRUE_POSE and the robot drives itself
        to each run's mark (CW squares start one side to the left of the CCW mark, which is
        where the robot stands now, so both cover the same patch); with `ask` (a real bot) the
        user places it and types the measured end (`bot.calibration.procedure`). Nothing is
        applied: `apply_calibration(panel.result)` does that, `umbmark_after` measures again.

        Raises:
            CalibrationError: when a motion fails, the robot touches nothing it should, or the
                runs give no calibration; WorkbenchError when the bot is silent or busy.
        """
        status = self._wait(lambda: self._odometry_status, "ODOMETRY_STATUS", 2.0)
        factors = (status.c_left, status.c_right, status.track_m)
        if ask is None:
            start = self._wait(lambda: self._latest.get("truth"), "TRUE_POSE", 2.0)
            self._marks = square_starts(start, side_m)
        before = self.umbmark_runs(
            "before", runs=runs, side_m=side_m, speed_m_s=speed_m_s, ask=ask,
            on_progress=on_progress, cancel=cancel,
        )  # fmt: skip
        return calibration_panel(before, factors, side_m=side_m)

    def umbmark_after(
        self,
        panel: CalibrationPanel,
        *,
        speed_m_s: float = 0.0,
        ask: Callable[[str], str] | None = None,
        on_progress: Callable[[UmbmarkProgress], None] | None = None,
        cancel: threading.Event | None = None,
    ) -> CalibrationPanel:
        """The same squares with the factors now in force: `panel` with its "after" scatter."""
        status = self._wait(lambda: self._odometry_status, "ODOMETRY_STATUS", 2.0)
        runs = max(panel.before.errors.runs)
        after = self.umbmark_runs(
            "after", runs=runs, side_m=panel.side_m, speed_m_s=speed_m_s, ask=ask,
            on_progress=on_progress, cancel=cancel,
        )  # fmt: skip
        return calibration_panel(
            panel.before.runs,
            panel.before.factors,
            side_m=panel.side_m,
            after=after,
            after_factors=(status.c_left, status.c_right, status.track_m),
        )

    def apply_calibration(self, result: CalibrationResult) -> OdometryStatus:
        """Send the result's c_L, c_R and track (gyrodometry as in force) until in force."""
        status = self._wait(lambda: self._odometry_status, "ODOMETRY_STATUS", 2.0)
        change = OdometryCalibration(
            result.c_left, result.c_right, result.track_m, status.gyrodometry_enabled
        )
        return self.configure_odometry(change)

    def umbmark_runs(
        self,
        phase: Phase,
        *,
        runs: int,
        side_m: float,
        speed_m_s: float = 0.0,
        ask: Callable[[str], str] | None = None,
        on_progress: Callable[[UmbmarkProgress], None] | None = None,
        cancel: threading.Event | None = None,
    ) -> list[SquareRun]:
        """`runs` CW then CCW squares (gyrodometry off meanwhile), with progress events."""
        driver = _WorkbenchSquares(self, phase, runs, speed_m_s, on_progress, cancel)
        place = None if ask is not None or self._marks is None else driver.place
        with self._exclusive():
            return measure_runs(
                driver, runs=runs, side_m=side_m, ask=ask, place=place, on_run=driver.run_done
            )

    def _motion_or_fail(self, spec: MotionSpec, cancel: threading.Event | None) -> None:
        _, _, outcome = self._run_motion(spec, cancel)
        if outcome != "done":
            raise CalibrationError(f"{spec.kind} {spec.amount:.3f} ended {outcome}")

    def _settle(self, duration_s: float) -> None:
        """Wait `duration_s` of bot time."""
        start = self.wait_for_bot().t
        with self._cond:
            while self._telemetry is not None and self._telemetry.t - start < duration_s:
                self.waits.wait(self._cond, 0.05)
                if self.waits.now_s() - self._telemetry_wall > self.config.stall_timeout_s:
                    raise WorkbenchError("the bot stopped sending WHEEL_TELEMETRY")

    # -- sending settings --------------------------------------------------------------------------
    def _send_until(
        self,
        channel: str,
        message_codec: codec.Codec[Any],
        value: Any,
        shown: Callable[[], T | None],
        what: str,
    ) -> T:
        deadline = self.waits.now_s() + self.config.answer_timeout_s
        with self._cond:
            while self.waits.now_s() < deadline:
                self.sender.send(channel, message_codec, value)
                if self._wait_until(lambda: shown() is not None, 0.5):
                    result = shown()
                    assert result is not None
                    return result
        raise WorkbenchError(f"the bot did not show the new setting on {what}")


class _WorkbenchSquares:
    """The `bot.calibration.procedure.SquareDriver` of the workbench: squares leg by leg
    through the workbench's motion tests, with progress events, and (the sim) the way back to
    each run's mark by TRUE_POSE."""

    def __init__(
        self,
        bench: Workbench,
        phase: Phase,
        runs: int,
        speed_m_s: float,
        on_progress: Callable[[UmbmarkProgress], None] | None,
        cancel: threading.Event | None,
    ) -> None:
        self.bench, self.phase, self.runs, self.speed_m_s = bench, phase, runs, speed_m_s
        self.on_progress, self.cancel = on_progress, cancel
        self.done = {"cw": 0, "ccw": 0}

    def _report(self, direction: Direction, legs: int, message: str = "") -> None:
        if self.on_progress is not None:
            run = min(self.runs, self.done[direction] + 1)
            self.on_progress(progress(self.phase, direction, run, self.runs, legs, message))

    def settings(self) -> OdometryStatus:
        b = self.bench
        return b._wait(lambda: b._odometry_status, "ODOMETRY_STATUS", 2.0)

    def set_gyrodometry(self, enabled: bool) -> None:
        self.bench.configure_odometry(OdometryCalibration(gyrodometry_enabled=enabled))

    def truth(self) -> Pose2D:
        b = self.bench
        b._settle(0.05)  # a pose from after the last motion
        pose: Pose2D = b._wait(lambda: b._latest.get("truth"), "TRUE_POSE", 2.0)
        return pose

    def _odometry(self) -> Pose2D:
        b = self.bench
        pose: Pose2D = b._wait(lambda: b._latest.get("odometry"), "MBOT_ODOMETRY", 2.0)
        return pose

    def square(self, direction: Direction, side_m: float) -> tuple[Pose2D, Pose2D]:
        start = self._odometry()
        turn = math.copysign(0.5 * math.pi, 1.0 if direction == "ccw" else -1.0)
        for leg in range(LEGS_PER_SQUARE):
            self._check_cancel()
            if leg % 2 == 0:
                spec = MotionSpec("forward", side_m, self.speed_m_s, 0.0)
            else:
                spec = MotionSpec("turn", turn, 0.0, 0.0)
            self.bench._motion_or_fail(spec, self.cancel)
            self._report(direction, leg + 1)
        self.bench._settle(SQUARE_SETTLE_S)
        return start, self._odometry()

    def run_done(self, run: SquareRun) -> None:
        self.done[run.direction] += 1
        self._report(run.direction, LEGS_PER_SQUARE, f"{run.direction.upper()} run done")

    def place(self, direction: Direction, k: int) -> None:
        """Drive to the run's mark by TRUE_POSE (turn, straight, turn; twice at most)."""
        marks = self.bench._marks
        assert marks is not None
        mark = marks[direction]
        self._report(direction, 0, f"to the {direction.upper()} mark")
        for _ in range(3):
            here = self.truth()
            dx, dy = mark.x - here.x, mark.y - here.y
            distance = math.hypot(dx, dy)
            if distance > PLACE_TOLERANCE_M:
                self._turn(wrap_angle(math.atan2(dy, dx) - here.theta))
                self._check_cancel()
                self.bench._motion_or_fail(MotionSpec("forward", distance), self.cancel)
            self._turn(wrap_angle(mark.theta - self.truth().theta))
            here = self.truth()
            if math.hypot(mark.x - here.x, mark.y - here.y) <= PLACE_TOLERANCE_M:
                return

    def _turn(self, angle_rad: float) -> None:
        if abs(angle_rad) > math.radians(1.0):
            self._check_cancel()
            self.bench._motion_or_fail(MotionSpec("turn", angle_rad), self.cancel)

    def _check_cancel(self) -> None:
        if self.cancel is not None and self.cancel.is_set():
            raise CalibrationError("UMBmark cancelled")


class _Exclusive:
    """One procedure at a time: a second one is refused, not queued."""

    def __init__(self, lock: threading.Lock) -> None:
        self._lock = lock

    def __enter__(self) -> None:
        if not self._lock.acquire(blocking=False):
            raise WorkbenchError("another workbench run is in progress")

    def __exit__(self, *exc: object) -> None:
        self._lock.release()


def _motion_start(telemetry: Sequence[WheelTelemetry], job: _MotionJob) -> float:
    """Bot time the motion began: the first sample after sending with a nonzero setpoint."""
    sent = job.sent_t if job.sent_t is not None else telemetry[0].t
    for tel in telemetry:
        if tel.t > sent and any(v != 0.0 for v in tel.setpoint_m_s):
            return tel.t
    return sent


def _gains_equal(a: PidGains, b: PidGains) -> bool:
    pairs = ((a.left, b.left), (a.right, b.right))
    return all(_wheel_gains_equal(x, y) for x, y in pairs)


def _wheel_gains_equal(a: WheelGains, b: WheelGains) -> bool:
    names = ("kp", "ki", "kd", "trim", "integral_limit")
    return all(
        math.isclose(getattr(a, n), getattr(b, n), rel_tol=1e-5, abs_tol=1e-7) for n in names
    )


def _odometry_shows(status: OdometryStatus, change: OdometryCalibration) -> bool:
    """The status carries every value the change sets (0 in the change keeps a value)."""
    if status.gyrodometry_enabled != change.gyrodometry_enabled:
        return False
    pairs = (
        (status.c_left, change.c_left),
        (status.c_right, change.c_right),
        (status.track_m, change.track_m),
        (status.gyro_threshold_rad, change.gyro_threshold_rad),
    )
    return all(want == 0.0 or math.isclose(got, want, rel_tol=1e-5) for got, want in pairs)


__all__ = ["RunError", "Workbench", "WorkbenchConfig", "WorkbenchError"]
