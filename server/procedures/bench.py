"""The workbench as a service of the server: its procedures as jobs, what they left to apply.

`BenchService` holds the server's one `server.workbench.Workbench` (built at `start()`, in the
lifespan, once the bus runs) and a `server.procedures.jobs.Jobs`: a step, a motion test, the tuning
assistant's identification, UMBmark and the gyro procedures each run on a thread of their own,
one at a time, with progress and cancel, while the routes answer at once. Each job's result is
JSON-ready (`botlab.jsonable.to_jsonable`); a finished run stays in the workbench's `RunStore`.

What a procedure proposes is kept until applied on request: the last tuning proposal (its gains
go out with `apply_gains`), the last UMBmark panel (its factors with `apply_calibration`, then
`umbmark_after` measures the same squares again). Starting anything that moves the robot or
changes its settings goes through the control gate (refused while a replay is shown); a cancel
never does (it only stops the robot).
"""

from __future__ import annotations

import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from botlab.bus import Bus
from botlab.jsonable import to_jsonable
from server.control.gate import ControlGate
from server.core.errors import ServiceError
from server.procedures.jobs import Job, JobBusyError, JobContext, Jobs
from server.wire.dispatch import ClientHandlers
from server.wire.protocol import StopMessage
from server.workbench.node import Waits, Workbench, WorkbenchConfig, WorkbenchError
from server.workbench.runs import MotionSpec, Run, RunError, StaircaseSpec, StepSpec
from server.workbench.umbmark import CalibrationPanel, UmbmarkProgress

if TYPE_CHECKING:  # the tuning assistant (numba, scipy) is loaded when it first runs
    from server.workbench.tuning import Feedforward, TuningProposal, TuningRule

log = logging.getLogger(__name__)


class CollisionError(RuntimeError):
    """The robot touched a wall during a procedure whose result that spoils."""


@dataclass(frozen=True)
class RunSummary:
    """One kept run, for the list.

    Attributes:
        id: Number in the store.
        kind: "wheel_step", "identify", "forward" or "turn".
        label: Short description ("step both 0.30 m/s").
        outcome: "done", "aborted", "interrupted" or "cancelled".
        note: Why it ended early, if it did.
        duration_s: Recorded time from the first to the last sample, s.
        previous_id: The latest earlier run of the same kind and shape (the "before"), if any.
    """

    id: int
    kind: str
    label: str
    outcome: str
    note: str
    duration_s: float
    previous_id: int | None


class BenchService:
    """The workbench procedures as jobs, for the REST routes.

    Args:
        bus: The bot's bus (the Workbench subscribes to it and sends on it).
        gate: The control gate (closed while a replay is shown).
        config: The workbench's settings.
        on_failure: Called with a job that failed (the server raises an alert).
        collisions: The sim's wall-contact count (SIM_STATUS), None on a real bot: UMBmark
            fails as soon as it rises (a square that touched a wall measures the wall).
        waits: How the procedures wait for the bot (`server.workbench.node.Waits`; default:
            the wall clock, the bus's thread delivering). A test passes a lockstep's.
    """

    def __init__(
        self,
        bus: Bus,
        gate: ControlGate,
        config: WorkbenchConfig | None = None,
        on_failure: Callable[[Job], object] | None = None,
        collisions: Callable[[], int | None] = lambda: None,
        *,
        waits: Waits | None = None,
    ) -> None:
        self.bus, self.gate, self.config = bus, gate, config or WorkbenchConfig()
        self.waits = waits
        self.collisions = collisions
        self.jobs = Jobs(on_failure=on_failure)
        self._bench: Workbench | None = None
        self._proposal: TuningProposal | None = None
        self._panel: CalibrationPanel | None = None
        self._lock = threading.Lock()

    def start(self) -> None:
        """Build the Workbench (its subscriptions) on the running bus."""
        if self._bench is None:
            self._bench = Workbench(self.bus, self.config, waits=self.waits)

    def close(self) -> None:
        """Cancel a running job (it stops the robot) and wait a little for it."""
        job = self.jobs.running()
        if job is not None:
            self.jobs.cancel(job.id)
            self.jobs.wait(job.id, 3.0)

    @property
    def bench(self) -> Workbench:
        if self._bench is None:
            raise ServiceError(409, "the workbench is not started")
        return self._bench

    def stop(self) -> None:
        """STOP: the running procedure (if any) is cancelled as well (never refused)."""
        job = self.jobs.running()
        if job is not None:
            self.jobs.cancel(job.id)

    def register_handlers(self, handlers: ClientHandlers) -> None:
        """The websocket's stop message cancels the running procedure too."""
        handlers.register(StopMessage, lambda _m: self.stop())

    def busy(self) -> bool:
        """True while a procedure runs."""
        return self.jobs.running() is not None

    # -- jobs ---------------------------------------------------------------------------------
    def _start(self, kind: str, what: str, run: Callable[[JobContext], Any]) -> Job:
        self.gate.check(what)
        if self._bench is None:  # a 409 now rather than a failed job
            raise ServiceError(409, "the workbench is not started")
        try:
            return self.jobs.start(kind, run)
        except JobBusyError as exc:
            raise ServiceError(409, str(exc)) from None

    def job(self, job_id: int) -> Job:
        try:
            return self.jobs.get(job_id)
        except KeyError:
            raise ServiceError(404, f"no job {job_id}") from None

    def cancel(self, job_id: int) -> Job:
        """Ask job `job_id` to stop (never refused: it only stops the robot)."""
        try:
            return self.jobs.cancel(job_id)
        except KeyError:
            raise ServiceError(404, f"no job {job_id}") from None

    def start_step(self, spec: StepSpec) -> Job:
        """A true wheel-speed step as a job; its result names the kept run."""

        def run(ctx: JobContext) -> dict[str, Any]:
            ctx.progress(None, f"step {spec.wheels} {spec.speed_m_s:.2f} m/s")
            return self._run_result(self.bench.step(spec, cancel=ctx.cancelled))

        return self._start("step", "workbench step", run)

    def start_motion(self, spec: MotionSpec) -> Job:
        """A motion test ("forward d", "turn θ") as a job; its result names the kept run."""

        def run(ctx: JobContext) -> dict[str, Any]:
            ctx.progress(None, f"{spec.kind} {spec.amount:.3f}")
            return self._run_result(self.bench.motion_test(spec, cancel=ctx.cancelled))

        return self._start("motion", "workbench motion test", run)

    def start_tuning(
        self,
        *,
        rule: TuningRule,
        feedforward: Feedforward,
        closed_loop_tau_s: float | None,
        setpoint_m_s: float,
    ) -> Job:
        """The tuning assistant's staircase, fit and proposal as a job (nothing applied)."""

        def run(ctx: JobContext) -> dict[str, Any]:
            ctx.progress(None, "identification staircase")
            staircase, proposal = self.bench.identify(
                StaircaseSpec(),
                rule=rule,
                feedforward=feedforward,
                closed_loop_tau_s=closed_loop_tau_s,
                setpoint_m_s=setpoint_m_s,
                cancel=ctx.cancelled,
            )
            with self._lock:
                self._proposal = proposal
            return {"run_id": staircase.id, "proposal": to_jsonable(proposal)}

        return self._start("tuning", "workbench identification", run)

    def start_umbmark(self, *, runs: int, side_m: float) -> Job:
        """UMBmark (n CW then n CCW squares) as a job; its result is the calibration panel."""

        def run(ctx: JobContext) -> dict[str, Any]:
            panel = self.bench.umbmark(
                runs=runs, side_m=side_m, on_progress=self._progress(ctx), cancel=ctx.cancelled
            )
            with self._lock:
                self._panel = panel
            return self.panel_json(panel)

        return self._start("umbmark", "UMBmark", run)

    def start_umbmark_after(self) -> Job:
        """The last panel's squares again with the factors in force: its "after" scatter."""
        panel = self.last_panel()

        def run(ctx: JobContext) -> dict[str, Any]:
            progress = self._progress(ctx)
            done = self.bench.umbmark_after(panel, on_progress=progress, cancel=ctx.cancelled)
            with self._lock:
                self._panel = done
            return self.panel_json(done)

        return self._start("umbmark_after", "UMBmark", run)

    def start_gyro_bias(self, duration_s: float) -> Job:
        """The gyro's bias at rest with its uncertainty, as a job."""

        def run(ctx: JobContext) -> Any:
            ctx.progress(None, f"keep the robot still: {duration_s:.0f} s at rest")
            return to_jsonable(self.bench.measure_gyro_bias(duration_s))

        return self._start("gyro_bias", "gyro bias measurement", run)

    def start_gyro_threshold(self) -> Job:
        """The gyrodometry threshold procedure (±90° turns, ±0.3 m) as a job."""

        def run(ctx: JobContext) -> Any:
            ctx.progress(None, "turning ±90° and driving ±0.3 m, gyrodometry off")
            return to_jsonable(self.bench.gyro_threshold_procedure())

        return self._start("gyro_threshold", "gyrodometry threshold procedure", run)

    def _progress(self, ctx: JobContext) -> Callable[[UmbmarkProgress], None]:
        """UMBmark's progress events as the job's progress; a wall contact since the start
        ends it (CollisionError)."""
        before = self.collisions()

        def report(event: UmbmarkProgress) -> None:
            now = self.collisions()
            if before is not None and now is not None and now > before:
                raise CollisionError(
                    f"the robot touched a wall {now - before} time(s) during UMBmark: nothing "
                    "measured is kept (start it with a square's side of room all round)"
                )
            ctx.progress(event.fraction, f"{event.phase}: {event.message}")

        return report

    # -- runs ---------------------------------------------------------------------------------
    def _run_result(self, run: Run) -> dict[str, Any]:
        return {"run_id": run.id, "label": run.label, "outcome": run.outcome, "note": run.note}

    def run(self, run_id: int) -> Run:
        try:
            return self.bench.store.get(run_id)
        except RunError as exc:
            raise ServiceError(404, str(exc)) from None

    def runs(self) -> list[RunSummary]:
        """The kept runs, oldest first."""
        store = self.bench.store
        summaries = []
        for run in store.runs():
            previous = store.previous(run.id)
            duration = float(run.t_s[-1] - run.t_s[0]) if len(run.t_s) else 0.0
            summaries.append(
                RunSummary(
                    run.id,
                    run.kind,
                    run.label,
                    run.outcome,
                    run.note,
                    duration,
                    previous.id if previous is not None else None,
                )
            )
        return summaries

    def run_json(self, run_id: int) -> dict[str, Any]:
        """One run with its metrics and the id of the run to overlay it with."""
        run = self.run(run_id)
        previous = self.bench.store.previous(run_id)
        return {
            "run": to_jsonable(run),
            "metrics": to_jsonable(self.bench.metrics(run)),
            "previous_id": previous.id if previous is not None else None,
        }

    # -- what is applied on request -------------------------------------------------------------
    def last_proposal(self) -> TuningProposal:
        with self._lock:
            proposal = self._proposal
        if proposal is None:
            raise ServiceError(404, "no tuning proposal yet: run the tuning assistant first")
        return proposal

    def apply_proposal(self) -> dict[str, Any]:
        """Send the last proposal's gains until PID_GAINS shows them; the gains in force."""
        proposal = self.last_proposal()
        return self._apply("PID gains", lambda: self.bench.apply_gains(proposal.gains))

    def last_panel(self) -> CalibrationPanel:
        with self._lock:
            panel = self._panel
        if panel is None:
            raise ServiceError(404, "no UMBmark result yet: run UMBmark first")
        return panel

    def panel_json(self, panel: CalibrationPanel) -> dict[str, Any]:
        body: dict[str, Any] = to_jsonable(panel)
        return body

    def apply_calibration(self) -> dict[str, Any]:
        """Send the last panel's c_L, c_R and track until ODOMETRY_STATUS shows them."""
        panel = self.last_panel()
        return self._apply("calibration", lambda: self.bench.apply_calibration(panel.result))

    def _apply(self, what: str, send: Callable[[], Any]) -> dict[str, Any]:
        """`send()` (it blocks until the bot shows the value) when control is on and no job
        runs; what the bot shows, as JSON."""
        self.gate.check(what)
        job = self.jobs.running()
        if job is not None:
            raise ServiceError(409, f"job {job.id} ({job.kind}) is still running")
        try:
            shown: dict[str, Any] = to_jsonable(send())
        except WorkbenchError as exc:  # the bot did not show it in time
            raise ServiceError(409, str(exc)) from None
        return shown
