"""Jobs: one at a time on a thread of their own, progress, results, failures, cancelling."""

from __future__ import annotations

import threading

import pytest

from server.procedures.jobs import Job, JobBusyError, JobContext, Jobs


def test_a_job_reports_progress_and_its_result_and_only_one_runs_at_a_time() -> None:
    go = threading.Event()
    reported = threading.Event()

    def run(ctx: JobContext) -> dict[str, float]:
        ctx.progress(0.25, "first square")
        reported.set()
        go.wait(5)
        ctx.progress(7.0, "clipped")
        return {"answer": 42.0}

    jobs = Jobs(clock=lambda: 100.0)
    job = jobs.start("umbmark", run)
    assert (job.id, job.kind, job.state) == (1, "umbmark", "running")
    assert reported.wait(5)
    now = jobs.get(job.id)
    assert (now.progress, now.message) == (0.25, "first square")
    with pytest.raises(JobBusyError, match="job 1 \\(umbmark\\)"):
        jobs.start("step", lambda ctx: None)
    go.set()
    done = jobs.wait(job.id, 5)
    assert (done.state, done.result, done.progress, done.finished_s) == (
        "succeeded",
        {"answer": 42.0},
        1.0,
        100.0,
    )
    assert jobs.start("step", lambda ctx: 1).id == 2  # free again


def test_a_failure_and_a_cancel() -> None:
    failures: list[Job] = []
    jobs = Jobs(on_failure=failures.append)

    def broken(ctx: JobContext) -> None:
        raise ValueError("the bot did not answer")

    failed = jobs.wait(jobs.start("gyro", broken).id, 5)
    assert failed.state == "failed" and failed.error == "the bot did not answer"
    assert [f.id for f in failures] == [failed.id]

    started = threading.Event()

    def long(ctx: JobContext) -> str:
        started.set()
        ctx.cancelled.wait(5)
        return "stopped early"

    job = jobs.start("umbmark", long)
    assert started.wait(5)
    jobs.cancel(job.id)
    ended = jobs.wait(job.id, 5)
    assert ended.state == "cancelled" and ended.message == "cancelled"
    with pytest.raises(KeyError):
        jobs.get(99)


def test_only_the_last_jobs_are_kept() -> None:
    jobs = Jobs(max_kept=2)
    for _ in range(4):
        jobs.wait(jobs.start("step", lambda ctx: None).id, 5)
    assert [j.id for j in jobs.all()] == [3, 4]
