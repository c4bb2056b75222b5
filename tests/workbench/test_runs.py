"""Run records: from telemetry, CSV export, the store's overlay pairs, refused specs."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pytest

from botlab.jsonable import json_schema, to_jsonable
from botlab.messages import PidGains, WheelTelemetry
from botlab.types import Pose2D
from server.workbench.metrics import RunMetrics, run_metrics
from server.workbench.runs import (
    MotionSpec,
    PoseTrace,
    Run,
    RunError,
    RunStore,
    StaircaseSpec,
    StepSpec,
    run_csv,
    step_start,
    wheel_traces,
)


def telemetry(t0: float, n: int, step_at: int, level: float) -> list[WheelTelemetry]:
    out = []
    for k in range(n):
        sp = level if k >= step_at else 0.0
        meas = level * (1 - math.exp(-(k - step_at) * 0.02 / 0.08)) if k >= step_at else 0.0
        out.append(WheelTelemetry(t0 + 0.02 * k, (sp, sp), (meas, meas), (0.5, 0.5), (0.0, 0.0)))
    return out


def make_run(kind: str = "wheel_step", spec: object = None) -> Run:
    samples = telemetry(100.0, 80, 10, 0.3)
    t0 = step_start(samples, (0.3, 0.3))
    t, left, right = wheel_traces(samples, t0)
    poses = [Pose2D(0.01 * k, 0.0, 0.0, 100.0 + 0.125 * k) for k in range(13)]
    return Run(
        kind,  # type: ignore[arg-type]
        "step both 0.30 m/s",
        spec or StepSpec(),  # type: ignore[arg-type]
        t0,
        t,
        left,
        right,
        PidGains(),
        (PoseTrace.of("slam", poses, t0),),
    )


def test_traces_are_relative_to_the_step_and_drop_bad_samples() -> None:
    samples = telemetry(100.0, 30, 5, 0.3)
    samples.insert(3, WheelTelemetry(100.05, (math.nan, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0)))
    samples.append(samples[-1])  # repeated
    t0 = step_start(samples, (0.3, 0.3))
    assert t0 == pytest.approx(100.1)
    t, left, _ = wheel_traces(samples, t0)
    assert t.size == 30 and np.all(np.diff(t) > 0)
    assert t[5] == pytest.approx(0.0)
    assert left.setpoint_m_s[5] == 0.3
    with pytest.raises(RunError):
        step_start(samples, (0.2, 0.2))
    with pytest.raises(RunError):
        wheel_traces([], 0.0)


def test_csv_has_every_column_and_the_union_of_times() -> None:
    run = make_run()
    text = run_csv(run)
    lines = text.splitlines()
    assert lines[0].startswith("# run 0: wheel_step")
    assert any("gains left: kp 0.8 ki 12" in line for line in lines)
    rows = list(csv.DictReader(io.StringIO("\n".join(x for x in lines if not x.startswith("#")))))
    assert list(rows[0]) == [
        "t_s",
        *(f"{w}_{c}" for w in ("left", "right")
          for c in ("setpoint_m_s", "measured_m_s", "duty", "integrator")),
        "slam_x_m", "slam_y_m", "slam_theta_rad",
    ]  # fmt: skip
    times = {round(float(r["t_s"]), 4) for r in rows}
    assert len(rows) == len(times)  # one row per time
    assert {round(x, 4) for x in run.t_s} <= times
    slam_rows = [r for r in rows if r["slam_x_m"] != ""]
    assert len(slam_rows) == 13
    at_step = next(r for r in rows if float(r["t_s"]) == 0.0)
    assert float(at_step["left_setpoint_m_s"]) == 0.3 and at_step["slam_x_m"] == ""


def test_store_keeps_the_newest_and_pairs_before_after() -> None:
    store = RunStore(capacity=3)
    a = store.add(make_run())
    store.add(make_run("forward", MotionSpec("forward", 1.0)))
    b = store.add(make_run())
    assert (a.id, b.id) == (1, 3)
    prev = store.previous(b.id)
    assert prev is not None and prev.id == a.id
    assert store.previous(a.id) is None
    store.add(make_run(spec=StepSpec(wheels="left")))
    assert len(store) == 3
    with pytest.raises(RunError):
        store.get(a.id)  # dropped as the oldest
    left_only = store.runs()[-1]
    assert store.previous(left_only.id) is None  # other wheels: not comparable


def test_metrics_and_records_serve_as_json() -> None:
    run = make_run()
    metrics = run_metrics(run)
    data = to_jsonable(metrics)
    assert data["wheels"][0]["step"]["rise_time_s"] == pytest.approx(0.08 * math.log(9), abs=0.01)
    assert json_schema(RunMetrics)["$defs"]["StepMetrics"]["properties"]["overshoot_pct"]
    assert to_jsonable(run)["left"]["measured_m_s"][10] == 0.0


@pytest.mark.parametrize(
    "build",
    [
        lambda: StepSpec(speed_m_s=0.0),
        lambda: StepSpec(speed_m_s=math.nan),
        lambda: StepSpec(wheels="middle"),  # type: ignore[arg-type]
        lambda: StepSpec(hold_s=40.0),
        lambda: StaircaseSpec(levels_m_s=()),
        lambda: StaircaseSpec(levels_m_s=(0.1, 2.0)),
        lambda: MotionSpec("spin", 1.0),  # type: ignore[arg-type]
        lambda: MotionSpec("turn", math.inf),
    ],
)
def test_bad_specs_are_refused(build: object) -> None:
    with pytest.raises(RunError):
        build()  # type: ignore[operator]
