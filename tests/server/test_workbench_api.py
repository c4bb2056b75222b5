"""`/api/workbench` against the fake bot in process (empty world, 4× real time, no LIDAR: the
real-time path), against the fake bot in lockstep with the workbench (the true step, whose
metrics must not depend on the machine's load), and against a synthetic run with known
metrics."""

from __future__ import annotations

import csv
import io
import math
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient
from server_helpers import TEST_TOKEN, anonymous_client, authorized_client, wait_for

from bot.node import SimNode, SimNodeConfig, start_sim_thread
from bot.sim.fakebot import SimConfig
from botlab.bus import Bus
from server.api.runtime import Runtime
from server.app import create_app
from server.control.gate import ControlGate
from server.core.config import Settings
from server.lockstep import Lockstep, LockstepWaits
from server.procedures.bench import BenchService
from server.procedures.jobs import JobContext, Jobs
from server.workbench.runs import Run, StepSpec, WheelTrace
from server.workbench.umbmark import progress

TAU_S = 0.1
"""Time constant of the synthetic first-order response, s."""


@pytest.fixture(scope="module")
def bot(module_lcm_url: str) -> Iterator[SimNode]:
    node, thread, stop = start_sim_thread(
        SimNodeConfig(
            world="empty",
            speed=4.0,
            lcm_url=module_lcm_url,
            seed=3,
            sim=SimConfig(lidar_enabled=False),
        )
    )
    yield node
    stop.set()
    thread.join(timeout=5)


@pytest.fixture(scope="module")
def client(
    bot: SimNode, module_lcm_url: str, tmp_path_factory: pytest.TempPathFactory
) -> Iterator[TestClient]:
    settings = Settings(
        lcm_url=module_lcm_url,
        nodes=[],
        viser_enabled=False,
        token=TEST_TOKEN,
        data_dir=tmp_path_factory.mktemp("bench") / "data",
    )
    with authorized_client(create_app(settings)) as test_client:
        yield test_client


class HeldWaits(LockstepWaits):
    """A lockstep's waits that hold the first step until `go` is set (so the test sees its job
    running for as long as it needs, whatever the load)."""

    def __init__(self, lockstep: Lockstep) -> None:
        super().__init__(lockstep)
        self.go = threading.Event()

    def wait(self, cond: threading.Condition, timeout_s: float) -> None:
        self.go.wait()
        super().wait(cond, timeout_s)


@pytest.fixture
def lockstep_client(tmp_path: Path) -> Iterator[tuple[TestClient, HeldWaits]]:
    """The app, its workbench on the fake bot (empty world, no LIDAR) in lockstep: every wait
    of a procedure is one step of the bot, so a step's hold ends at the same bot time however
    late the machine lets the workbench see the telemetry."""
    stack = Lockstep(SimNodeConfig(world="empty", seed=3, sim=SimConfig(lidar_enabled=False)), ())
    waits = HeldWaits(stack)
    settings = Settings(
        lcm_url="memq://", nodes=[], viser_enabled=False, token=TEST_TOKEN, data_dir=tmp_path
    )
    with authorized_client(create_app(settings)) as test_client:
        runtime = runtime_of(test_client)
        runtime.bench = BenchService(stack.bus, runtime.gate, waits=waits)
        runtime.bench.start()
        yield test_client, waits
        waits.go.set()
        runtime.bench.close()
    stack.close()


def runtime_of(client: TestClient) -> Runtime:
    runtime: Runtime = client.app.state.runtime  # type: ignore[attr-defined]
    return runtime


def finished(client: TestClient, job: dict[str, Any], timeout_s: float = 30.0) -> dict[str, Any]:
    """The job once it has ended."""

    def ended() -> dict[str, Any] | None:
        body: dict[str, Any] = client.get(f"/api/workbench/jobs/{job['id']}").json()
        return body if body["state"] != "running" else None

    result: dict[str, Any] = wait_for(ended, timeout_s)
    return result


def synthetic_step() -> Run:
    """Both wheels: 0.3 m/s for 1.5 s at 50 Hz, a first-order response (τ = 0.1 s) up and down."""
    t = np.round(np.arange(-0.2, 2.3, 0.02), 6)
    sp = np.where((t >= 0.0) & (t < 1.5), 0.3, 0.0)
    up = np.where(t >= 0.0, 0.3 * (1.0 - np.exp(-np.maximum(t, 0.0) / TAU_S)), 0.0)
    y = np.where(t < 1.5, up, up * np.exp(-(t - 1.5) / TAU_S))
    trace = WheelTrace(sp, y, 0.5 * sp, np.zeros_like(t))
    spec = StepSpec("both", 0.3, hold_s=1.5, rest_s=0.8, pre_s=0.2)
    return Run("wheel_step", "synthetic", spec, 0.0, t, trace, trace, end_time_s=1.5)


def test_a_synthetic_run_shows_its_known_metrics_and_its_csv(client: TestClient) -> None:
    run = runtime_of(client).bench.bench.store.add(synthetic_step())  # type: ignore[union-attr]
    body = client.get(f"/api/workbench/runs/{run.id}").json()
    wheels = body["metrics"]["wheels"]
    assert [w["wheel"] for w in wheels] == ["left", "right"]
    for wheel in wheels:
        up, down = wheel["step"], wheel["step_down"]
        assert up["rise_time_s"] == pytest.approx(TAU_S * math.log(9.0), abs=3e-3)
        assert up["settling_time_s"] == pytest.approx(TAU_S * math.log(50.0), abs=3e-3)
        assert up["overshoot_pct"] == pytest.approx(0.0, abs=0.05)
        assert up["steady_state_error"] == pytest.approx(0.0, abs=1e-3)
        assert down["rise_time_s"] == pytest.approx(TAU_S * math.log(9.0), abs=3e-3)
    assert len(body["run"]["t_s"]) == len(run.t_s)
    listed = client.get("/api/workbench/runs").json()
    assert {"id": run.id, "label": "synthetic"}.items() <= listed[-1].items()

    response = client.get(f"/api/workbench/runs/{run.id}/csv")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/csv")
    rows = [r for r in csv.reader(io.StringIO(response.text)) if r and not r[0].startswith("#")]
    header, data = rows[0], rows[1:]
    assert header[:3] == ["t_s", "left_setpoint_m_s", "left_measured_m_s"]
    assert len(data) == len(run.t_s)
    assert float(data[20][2]) == pytest.approx(float(run.left.measured_m_s[20]), abs=1e-6)


def test_unknown_runs_and_jobs_are_404_and_nothing_to_apply_is_404(client: TestClient) -> None:
    assert client.get("/api/workbench/runs/99999").status_code == 404
    assert client.get("/api/workbench/runs/99999/csv").status_code == 404
    assert client.get("/api/workbench/jobs/99999").status_code == 404
    bench = runtime_of(client).bench
    assert bench is not None
    if bench._proposal is None:
        assert client.post("/api/workbench/tuning/apply").status_code == 404
    if bench._panel is None:
        assert client.post("/api/workbench/umbmark/apply").status_code == 404
        assert client.post("/api/workbench/umbmark/after").status_code == 404


def test_starting_needs_the_token(client: TestClient) -> None:
    app = client.app
    anonymous = anonymous_client(app)  # type: ignore[arg-type]
    assert anonymous.post("/api/workbench/step", json={}).status_code == 401
    assert client.get("/api/workbench/jobs").status_code == 200


def test_a_true_step_runs_as_a_job_and_shows_its_metrics(
    lockstep_client: tuple[TestClient, HeldWaits],
) -> None:
    client, waits = lockstep_client
    job = client.post("/api/workbench/step", json={"speed_m_s": 0.25, "hold_s": 1.2}).json()
    assert job["state"] == "running" and job["kind"] == "step"
    busy = client.post("/api/workbench/motion", json={"kind": "turn_left"})
    assert busy.status_code == 409 and "still running" in busy.json()["detail"]
    waits.go.set()
    done = finished(client, job)
    assert done["state"] == "succeeded", done["error"]
    run_id = done["result"]["run_id"]
    body = client.get(f"/api/workbench/runs/{run_id}").json()
    run, metrics = body["run"], body["metrics"]
    assert run["kind"] == "wheel_step" and run["outcome"] == "done"
    sp = np.array(run["left"]["setpoint_m_s"])
    t = np.array(run["t_s"])
    held = (t >= 0.0) & (t < run["end_time_s"])
    assert np.allclose(sp[held], 0.25, atol=1e-3) and np.all(sp[t < 0.0] == 0.0)  # no ramp
    for wheel in metrics["wheels"]:
        step = wheel["step"]
        assert 0.0 < step["rise_time_s"] < 0.5
        assert step["final"] == pytest.approx(0.25, abs=0.01)
        assert step["settling_time_s"] is not None and step["settling_time_s"] < 1.2

    second = finished(client, client.post("/api/workbench/step", json={"hold_s": 0.6}).json())
    assert second["state"] == "succeeded", second["error"]
    again = client.get(f"/api/workbench/runs/{second['result']['run_id']}").json()
    assert again["previous_id"] == run_id  # the run to overlay with: the same kind and wheels


def test_forward_one_metre_reports_its_drift(client: TestClient) -> None:
    job = client.post("/api/workbench/motion", json={"kind": "forward", "distance_m": 1.0}).json()
    done = finished(client, job)
    assert done["state"] == "succeeded", done["error"]
    metrics = client.get(f"/api/workbench/runs/{done['result']['run_id']}").json()["metrics"]
    drift = metrics["drift"]
    assert drift["source"] == "truth"
    assert drift["distance_m"] == pytest.approx(1.0, abs=0.05)
    assert abs(drift["lateral_end_m"]) < 0.06 and drift["within_tolerance"]
    back = finished(client, client.post("/api/workbench/motion", json={"kind": "backward"}).json())
    assert back["state"] == "succeeded", back["error"]


def test_a_cancelled_step_stops_and_ends_cancelled(client: TestClient) -> None:
    bench = runtime_of(client).bench
    assert bench is not None
    job = client.post("/api/workbench/step", json={"hold_s": 8.0}).json()
    wait_for(lambda: min(bench.bench.wait_for_bot().setpoint_m_s) > 0.2, 10)
    cancelled = client.post(f"/api/workbench/jobs/{job['id']}/cancel")
    assert cancelled.status_code == 200
    done = finished(client, job, timeout_s=5)
    assert done["state"] == "cancelled"
    assert bench.bench.wait_for_bot().setpoint_m_s == (0.0, 0.0)  # the robot was stopped
    wait_for(lambda: max(map(abs, bench.bench.wait_for_bot().measured_m_s)) < 0.01, 10)


def test_stop_also_cancels_a_running_procedure(client: TestClient) -> None:
    bench = runtime_of(client).bench
    assert bench is not None
    job = client.post("/api/workbench/step", json={"hold_s": 8.0}).json()
    wait_for(lambda: min(bench.bench.wait_for_bot().setpoint_m_s) > 0.2, 10)
    assert client.post("/api/stop").status_code == 200
    assert finished(client, job, timeout_s=5)["state"] == "cancelled"
    wait_for(lambda: max(map(abs, bench.bench.wait_for_bot().measured_m_s)) < 0.01, 10)


def test_control_is_refused_while_a_replay_is_shown(client: TestClient) -> None:
    gate = runtime_of(client).gate
    gate.close("a replay is shown")
    try:
        refused = client.post("/api/workbench/step", json={})
        assert refused.status_code == 409 and "replay" in refused.json()["detail"]
        assert client.post("/api/workbench/umbmark", json={}).status_code == 409
    finally:
        gate.open()


def test_tuning_proposes_predicts_and_applies_only_when_asked(client: TestClient) -> None:
    before = {w: client.get("/api/pid").json()[w] for w in ("left", "right")}
    done = finished(client, client.post("/api/workbench/tuning", json={}).json())
    assert done["state"] == "succeeded", done["error"]
    proposal = client.get("/api/workbench/tuning").json()
    assert proposal == done["result"]["proposal"]
    for model in proposal["models"]:
        assert model["gain_m_s"] > 0 and model["tau_s"] > 0 and model["r2"] > 0.9
    measured, predicted = proposal["predicted_current"], proposal["predicted_proposed"]
    assert len(measured) == len(predicted) == 2 and predicted[0]["metrics"] is not None
    now = client.get("/api/pid").json()
    assert {w: now[w] for w in ("left", "right")} == before  # nothing applied yet
    shown = client.post("/api/workbench/tuning/apply").json()
    assert shown["left"]["kp"] == pytest.approx(proposal["gains"]["left"]["kp"], rel=1e-5)
    assert client.get("/api/pid").json()["left"]["kp"] == pytest.approx(
        proposal["gains"]["left"]["kp"], rel=1e-5
    )


def test_gyro_bias_has_its_uncertainty(client: TestClient) -> None:
    done = finished(
        client, client.post("/api/workbench/gyro/bias", json={"duration_s": 2.0}).json()
    )
    assert done["state"] == "succeeded", done["error"]
    bias = done["result"]
    assert bias["samples"] > 50 and bias["duration_s"] >= 1.9
    assert bias["ci95_rad_s"] > 0 and bias["std_rad_s"] > 0
    assert abs(bias["mean_rad_s"]) < 0.05


def test_the_gyrodometry_threshold_procedure_proposes_and_restores_the_setting(
    client: TestClient,
) -> None:
    before = client.get("/api/calibration").json()["status"]
    done = finished(client, client.post("/api/workbench/gyro/threshold").json())
    assert done["state"] == "succeeded", done["error"]
    report = done["result"]
    assert report["moving_samples"] > 20
    assert 0.0 <= report["p50_rad"] <= report["p999_rad"] < report["proposed_threshold_rad"]
    assert report["current_threshold_rad"] == pytest.approx(before["gyro_threshold_rad"])
    after = client.get("/api/calibration").json()["status"]
    assert after["gyrodometry_enabled"] == before["gyrodometry_enabled"]


def test_umbmark_fails_at_the_first_wall_contact(module_lcm_url: str) -> None:
    """A square that touched a wall measures the wall: the job fails at the next leg."""
    contacts = [3]
    service = BenchService(Bus(module_lcm_url), ControlGate(), collisions=lambda: contacts[0])
    jobs = Jobs()
    legs: list[int] = []

    def umbmark(ctx: JobContext) -> None:
        report = service._progress(ctx)
        for leg in range(1, 9):
            report(progress("before", "cw", 1, 1, leg, ""))
            legs.append(leg)
            if leg == 3:
                contacts[0] += 1  # the sim's SIM_STATUS count rises

    done = jobs.wait(jobs.start("umbmark", umbmark).id, 5.0)
    assert done.state == "failed" and "touched a wall 1 time" in done.error
    assert legs == [1, 2, 3]
