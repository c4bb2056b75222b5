"""`/api/workbench`: the PID and calibration workbench (docs/workbench.md).

A procedure (a true step, a motion test, the tuning assistant, UMBmark, the gyro bias and the
gyrodometry threshold) starts as a job (`202` and the job); `GET /jobs/{id}` follows its
progress, `POST /jobs/{id}/cancel` stops it (the robot stops). Runs are kept: listed, fetched
with their metrics and the run to overlay them with, exported as CSV. What the tuning assistant
and UMBmark propose is applied only on request (`/tuning/apply`, `/umbmark/apply`).
"""

from __future__ import annotations

import math
from typing import Annotated, Any, Literal

from fastapi import APIRouter, Response
from fastapi import Path as PathParam
from pydantic import BeforeValidator, Field

from bot.calibration.umbmark import square_starts
from botlab.jsonable import to_jsonable
from server.api.deps import RuntimeDep
from server.api.models import Strict
from server.api.runtime import Runtime
from server.core.errors import ServiceError
from server.core.security import CONTROL, CONTROL_RESPONSES, ERROR_BODY
from server.procedures.bench import BenchService
from server.procedures.jobs import Job
from server.workbench.runs import MotionSpec, StepSpec, run_csv
from server.workbench.umbmark import SQUARE_CLEARANCE_M, square_blocked

BENCH_RESPONSES: dict[int | str, dict[str, Any]] = {
    404: {"description": "no such run or job, or nothing to apply yet", **ERROR_BODY},
    409: {"description": "not now (a procedure runs, a replay is shown)", **ERROR_BODY},
}
"""Responses a workbench route may give (`ServiceError`s, the control gate)."""

router = APIRouter(prefix="/workbench", tags=["workbench"], responses=BENCH_RESPONSES)
RunId = Annotated[int, PathParam(ge=1, le=2**31, description="a kept run's id")]
JobId = Annotated[int, PathParam(ge=1, le=2**31, description="a job's id")]


def _number_only(value: Any) -> Any:
    """An integer as JSON Schema has it: a JSON number stays (3.0 is 3), text or a bool fails."""
    if isinstance(value, bool | str):
        raise ValueError("a number is needed")
    return value


def _float(lo: float, hi: float, description: str) -> Any:
    return Field(strict=True, allow_inf_nan=False, ge=lo, le=hi, description=description)


class StepCreate(Strict):
    """A true wheel-speed step: 0 → `speed_m_s` (no ramp), held, back to 0."""

    wheels: Literal["left", "right", "both"] = "both"
    speed_m_s: Annotated[float, _float(0.02, 1.0, "step height, m/s (wheel ground speed)")] = 0.3
    reverse: bool = Field(default=False, description="step backwards (a negative setpoint)")
    hold_s: Annotated[float, _float(0.2, 10.0, "time at the step, s")] = 1.5
    rest_s: Annotated[float, _float(0.0, 10.0, "time at 0 after it, s")] = 0.8
    pre_s: Annotated[float, _float(0.0, 5.0, "time recorded before the step, s")] = 0.2


class MotionCreate(Strict):
    """A motion test through MOTION_CMD: "forward 1 m", "turn ±90°" (the seed's), or others."""

    kind: Literal["forward", "backward", "turn_left", "turn_right"] = "forward"
    distance_m: Annotated[float, _float(0.05, 3.0, "forward / backward distance, m")] = 1.0
    angle_rad: Annotated[float, _float(0.05, 2 * math.pi, "turn angle, rad")] = math.pi / 2
    speed: Annotated[float, _float(0.0, 3.0, "cruise speed, m/s or rad/s; 0: the bot's")] = 0.0
    settle_s: Annotated[float, _float(0.0, 5.0, "time recorded after it is done, s")] = 0.5


class TuningCreate(Strict):
    """The tuning assistant: staircase, model fit, proposed gains, predicted steps."""

    rule: Literal["simc", "lambda"] = "simc"
    feedforward: Literal["none", "model", "keep"] = Field(
        default="none", description="trim: none (the rule as published), model (1/K), keep"
    )
    closed_loop_tau_s: Annotated[
        float | None, _float(0.02, 2.0, "desired closed-loop time constant, s; null: the rule's")
    ] = None
    setpoint_m_s: Annotated[float, _float(0.05, 1.0, "height of the predicted step, m/s")] = 0.3


class UmbmarkCreate(Strict):
    """UMBmark: `runs` clockwise then `runs` counter-clockwise squares of `side_m`."""

    runs: Annotated[
        int, Field(ge=1, le=10, description="squares each way"), BeforeValidator(_number_only)
    ] = 5
    side_m: Annotated[float, _float(0.3, 4.0, "side of the square, m")] = 1.0


class GyroBiasCreate(Strict):
    duration_s: Annotated[float, _float(1.0, 60.0, "time at rest measured, s")] = 5.0


def _bench(runtime: Runtime) -> BenchService:
    if runtime.bench is None:
        raise ServiceError(409, "the workbench is not started")
    return runtime.bench


def _job(job: Job) -> dict[str, Any]:
    body: dict[str, Any] = to_jsonable(job)
    return body


START: dict[str, Any] = {
    "status_code": 202,
    "dependencies": CONTROL,
    "responses": CONTROL_RESPONSES,
}
"""What a route that starts a job declares."""


@router.get("/jobs")
def list_jobs(runtime: RuntimeDep) -> list[dict[str, Any]]:
    """The kept jobs, oldest first (id, kind, state, progress, message, result, error)."""
    return [_job(job) for job in _bench(runtime).jobs.all()]


@router.get("/jobs/{job_id}")
def get_job(job_id: JobId, runtime: RuntimeDep) -> dict[str, Any]:
    return _job(_bench(runtime).job(job_id))


@router.post("/jobs/{job_id}/cancel", dependencies=CONTROL, responses=CONTROL_RESPONSES)
def cancel_job(job_id: JobId, runtime: RuntimeDep) -> dict[str, Any]:
    """Ask the job to stop: the robot stops (zero setpoints, or STOP), the job ends cancelled."""
    return _job(_bench(runtime).cancel(job_id))


@router.post("/step", **START)
def start_step(body: StepCreate, runtime: RuntimeDep) -> dict[str, Any]:
    """A true step (wheel-speed setpoint, no ramp) as a job; its result names the kept run.
    409 while another procedure runs or a replay is shown."""
    speed = -body.speed_m_s if body.reverse else body.speed_m_s
    spec = StepSpec(body.wheels, speed, body.hold_s, body.rest_s, body.pre_s)
    return _job(_bench(runtime).start_step(spec))


@router.post("/motion", **START)
def start_motion(body: MotionCreate, runtime: RuntimeDep) -> dict[str, Any]:
    """A motion test as a job ("forward 1 m" gets its lateral drift, "turn" its error)."""
    amount = {
        "forward": body.distance_m,
        "backward": -body.distance_m,
        "turn_left": body.angle_rad,
        "turn_right": -body.angle_rad,
    }[body.kind]
    kind: Literal["forward", "turn"] = "turn" if body.kind.startswith("turn") else "forward"
    spec = MotionSpec(kind, amount, body.speed, body.settle_s)
    return _job(_bench(runtime).start_motion(spec))


@router.get("/runs")
def list_runs(runtime: RuntimeDep) -> list[dict[str, Any]]:
    """The kept runs, oldest first, each with the run to overlay it with (`previous_id`)."""
    result: list[dict[str, Any]] = to_jsonable(_bench(runtime).runs())
    return result


@router.get("/runs/{run_id}")
def get_run(run_id: RunId, runtime: RuntimeDep) -> dict[str, Any]:
    """The run (traces per wheel, poses), its metrics (per wheel: rise 10–90 %, overshoot,
    2 % settling, steady-state error; forward drift, turn error) and `previous_id`."""
    return _bench(runtime).run_json(run_id)


@router.get(
    "/runs/{run_id}/csv",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}}},
)
def get_run_csv(run_id: RunId, runtime: RuntimeDep) -> Response:
    """The run as CSV (`#` header lines, one row per time; docs/workbench.md)."""
    run = _bench(runtime).run(run_id)
    filename = f"run-{run.id}-{run.kind}.csv"
    return Response(
        run_csv(run),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="{filename}"'},
    )


@router.post("/tuning", **START)
def start_tuning(body: TuningCreate, runtime: RuntimeDep) -> dict[str, Any]:
    """Identify both wheels (a staircase), propose gains, predict the step with the current
    and the proposed gains; nothing is applied. The result: `run_id`, `proposal`."""
    return _job(
        _bench(runtime).start_tuning(
            rule=body.rule,
            feedforward=body.feedforward,
            closed_loop_tau_s=body.closed_loop_tau_s,
            setpoint_m_s=body.setpoint_m_s,
        )
    )


@router.get("/tuning")
def get_tuning(runtime: RuntimeDep) -> dict[str, Any]:
    """The last tuning proposal (404: none yet)."""
    body: dict[str, Any] = to_jsonable(_bench(runtime).last_proposal())
    return body


@router.post("/tuning/apply", dependencies=CONTROL, responses=CONTROL_RESPONSES)
def apply_tuning(runtime: RuntimeDep) -> dict[str, Any]:
    """Send the last proposal's gains (PID_GAINS_SET) until PID_GAINS shows them; those."""
    return _bench(runtime).apply_proposal()


@router.post("/umbmark", **START)
def start_umbmark(body: UmbmarkCreate, runtime: RuntimeDep) -> dict[str, Any]:
    """UMBmark with the factors in force, as a job: the "before" scatter, the ε_θ table and the
    new c_L, c_R and track (nothing applied). In the sim the robot drives to each mark."""
    check_room(runtime, body.side_m)
    return _job(_bench(runtime).start_umbmark(runs=body.runs, side_m=body.side_m))


def check_room(runtime: Runtime, side_m: float) -> None:
    """409 when the map shows a wall within SQUARE_CLEARANCE_M of the CW or the CCW square
    as the workbench drives them from the robot's pose (both over the patch ahead and to the
    left: `square_starts`); no map or no pose: nothing to check."""
    grid, best = runtime.state.occupancy_grid(), runtime.state.best_pose()
    if grid is None or best is None:
        return
    starts = square_starts(best[1], side_m)
    blocked = square_blocked(grid, starts, side_m, clearance_m=SQUARE_CLEARANCE_M)
    if blocked is not None:
        raise ServiceError(
            409,
            f"the {side_m:g} m squares do not fit here: the {blocked.direction.upper()} square "
            f"(over the patch ahead and to the left) passes within {SQUARE_CLEARANCE_M:g} m "
            f"of a wall at ({blocked.x_m:.2f}, {blocked.y_m:.2f}) m; drive the robot to open "
            "floor (or the square world) or use a smaller side",
        )


@router.post("/umbmark/after", **START)
def start_umbmark_after(runtime: RuntimeDep) -> dict[str, Any]:
    """The last UMBmark's squares again with the factors now in force: the "after" scatter."""
    return _job(_bench(runtime).start_umbmark_after())


@router.get("/umbmark")
def get_umbmark(runtime: RuntimeDep) -> dict[str, Any]:
    """The last UMBmark panel (404: none yet)."""
    bench = _bench(runtime)
    return bench.panel_json(bench.last_panel())


@router.post("/umbmark/apply", dependencies=CONTROL, responses=CONTROL_RESPONSES)
def apply_umbmark(runtime: RuntimeDep) -> dict[str, Any]:
    """Send the last UMBmark's c_L, c_R and track (ODOMETRY_CONFIG) until in force; the
    ODOMETRY_STATUS that shows them."""
    return _bench(runtime).apply_calibration()


@router.post("/gyro/bias", **START)
def start_gyro_bias(body: GyroBiasCreate, runtime: RuntimeDep) -> dict[str, Any]:
    """The gyro's bias at rest: mean, noise, 95 % interval, drift (the robot must keep still)."""
    return _job(_bench(runtime).start_gyro_bias(body.duration_s))


@router.post("/gyro/threshold", **START)
def start_gyro_threshold(runtime: RuntimeDep) -> dict[str, Any]:
    """The gyrodometry threshold procedure: ±90° turns and ±0.3 m with gyrodometry off; the
    proposed threshold (apply it with `POST /api/calibration`)."""
    return _job(_bench(runtime).start_gyro_threshold())
