"""Procedures that take a while (a step test, UMBmark, a gyro-bias measurement) as jobs: each
runs on a thread of its own, off the event loop, one at a time; REST starts one and polls it.

A job's function gets a `JobContext`: `progress(fraction, message)` to report how far it is,
and `cancelled` (an Event) to stop early when asked. What it returns is the job's `result`; an
exception fails it with the message. The jobs are kept (the last `max_kept`) for their results.
"""

from __future__ import annotations

import itertools
import logging
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal

log = logging.getLogger(__name__)

JobState = Literal["running", "succeeded", "failed", "cancelled"]


class JobBusyError(RuntimeError):
    """Another job is running (the message names it)."""


@dataclass(frozen=True)
class Job:
    """One procedure run.

    Attributes:
        id: 1, 2, ...
        kind: What it does ("step", "umbmark", ...).
        state: Where it is.
        started_s: When it started, s (server wall clock).
        finished_s: When it ended, s; null while it runs.
        progress: Share done, 0 ... 1 (null: not reported).
        message: What it does now, or how it ended.
        result: What it returned (null until it succeeded).
        error: Why it failed, or "".
    """

    id: int
    kind: str
    state: JobState
    started_s: float
    finished_s: float | None = None
    progress: float | None = None
    message: str = ""
    result: Any = None
    error: str = ""


@dataclass
class JobContext:
    """What a running job's function is handed.

    Attributes:
        cancelled: Set when the job is asked to stop; the function ends as soon as it can.
    """

    _jobs: Jobs
    _id: int
    cancelled: threading.Event = field(default_factory=threading.Event)

    def progress(self, fraction: float | None, message: str = "") -> None:
        """Report how far the job is (fraction 0 ... 1, clipped) and what it does."""
        share = None if fraction is None else min(1.0, max(0.0, float(fraction)))
        self._jobs._update(self._id, progress=share, message=message)


class Jobs:
    """Runs one job at a time on its own thread and keeps the recent ones.

    Args:
        max_kept: Finished jobs kept for their results.
        clock: Wall clock, s.
        on_failure: Called with a job that failed (e.g. to raise an alert).
    """

    def __init__(
        self,
        max_kept: int = 20,
        clock: Callable[[], float] = time.time,
        on_failure: Callable[[Job], object] | None = None,
    ) -> None:
        self.max_kept, self.clock, self.on_failure = max_kept, clock, on_failure
        self._jobs: OrderedDict[int, Job] = OrderedDict()
        self._contexts: dict[int, JobContext] = {}
        self._threads: dict[int, threading.Thread] = {}
        self._ids = itertools.count(1)
        self._lock = threading.Lock()

    def start(self, kind: str, run: Callable[[JobContext], Any]) -> Job:
        """Start `run(context)` as a job of `kind` (JobBusyError while another runs)."""
        with self._lock:
            running = next((j for j in self._jobs.values() if j.state == "running"), None)
            if running is not None:
                raise JobBusyError(f"job {running.id} ({running.kind}) is still running")
            job = Job(next(self._ids), kind, "running", self.clock(), message="starting")
            self._jobs[job.id] = job
            context = JobContext(self, job.id)
            self._contexts[job.id] = context
            thread = threading.Thread(
                target=self._run, args=(job.id, run, context), name=f"job:{kind}", daemon=True
            )
            self._threads[job.id] = thread
            self._forget_old()
        thread.start()
        return job

    def get(self, job_id: int) -> Job:
        """The job (KeyError when unknown)."""
        with self._lock:
            return self._jobs[job_id]

    def all(self) -> list[Job]:
        """The kept jobs, oldest first."""
        with self._lock:
            return list(self._jobs.values())

    def running(self) -> Job | None:
        with self._lock:
            return next((j for j in self._jobs.values() if j.state == "running"), None)

    def cancel(self, job_id: int) -> Job:
        """Ask the job to stop (KeyError when unknown); it ends "cancelled" when it does."""
        with self._lock:
            job = self._jobs[job_id]
            context = self._contexts.get(job_id)
        if context is not None and job.state == "running":
            context.cancelled.set()
        return job

    def wait(self, job_id: int, timeout_s: float | None = None) -> Job:
        """Block until the job has ended (or `timeout_s` passed); the job."""
        thread = self._threads.get(job_id)
        if thread is not None:
            thread.join(timeout_s)
        return self.get(job_id)

    def _run(self, job_id: int, run: Callable[[JobContext], Any], context: JobContext) -> None:
        try:
            result = run(context)
        except Exception as exc:
            log.exception("job %d failed", job_id)
            state: JobState = "cancelled" if context.cancelled.is_set() else "failed"
            failed = self._update(
                job_id, state=state, error=str(exc) or type(exc).__name__, finished_s=self.clock()
            )
            if state == "failed" and self.on_failure is not None:
                self.on_failure(failed)
            return
        state = "cancelled" if context.cancelled.is_set() else "succeeded"
        self._update(
            job_id,
            state=state,
            result=result,
            finished_s=self.clock(),
            progress=1.0 if state == "succeeded" else None,
            message="done" if state == "succeeded" else "cancelled",
        )

    def _update(self, job_id: int, **changes: Any) -> Job:
        with self._lock:
            job = replace(self._jobs[job_id], **changes)
            self._jobs[job_id] = job
            if job.state != "running":
                self._contexts.pop(job_id, None)
            return job

    def _forget_old(self) -> None:
        finished = [i for i, j in self._jobs.items() if j.state != "running"]
        for job_id in finished[: max(0, len(self._jobs) - self.max_kept)]:
            del self._jobs[job_id]
            self._threads.pop(job_id, None)
