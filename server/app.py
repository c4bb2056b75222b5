"""`create_app(settings)`: the ground station's FastAPI app. Resources live in the lifespan.

`build_runtime` builds each room and hands it its dependencies, in order: the bus, the state
(the one store), the hub and the broadcast (state -> frames -> clients), the commands (the only
publisher), the mission control (goals and missions), the monitor (what went wrong -> alerts),
the intake (bus -> state) and the supervisor (whose node changes and crashes go to the state).
Startup then starts the broadcast, the intake, the bus thread, the tickers, the nodes and the 3D
view (`server.feed.viz3d`, when `settings.viser_enabled`); shutdown reverses it. The dashboard
(`settings.web_dir`) is served at `/`, after `/api`, `/ws` and `/docs`.

Beside the live path: the views (what the websocket clients see: the live state, or a replay
stage), the control gate (closed while replaying: a refused command is a 409), the recorder
(`server.recording.recordings`), the replay (`server.recording.replay`) and, with
`settings.foxglove_enabled`, the live Foxglove endpoint (`botlab.recording.foxglove_live`,
read-only, on 127.0.0.1).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import secrets
from collections.abc import AsyncIterator, Callable
from pathlib import Path
from typing import Any

from fastapi import APIRouter, FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from fastapi.staticfiles import StaticFiles
from starlette.exceptions import HTTPException as StarletteHTTPException

from botlab import channels as ch
from botlab.bus import Bus
from botlab.messages import SimStatus
from server.api.docs import add_docs
from server.api.guards import (
    BodyLimitMiddleware,
    SafeJSONResponse,
    http_error_handler,
    validation_error_handler,
)
from server.api.routes import (
    alerts,
    calibration,
    goal,
    inspect,
    library,
    maps,
    missions,
    motion,
    nodes,
    overview,
    pid,
    pose,
    presets,
    recordings,
    replay,
    slam_runs,
    stop,
    trajectory,
    velocity,
    workbench,
)
from server.api.runtime import Runtime
from server.api.ws import router as ws_router
from server.control.commands import CommandError, Commands, Limits
from server.control.gate import ControlGate, ControlRefusedError
from server.control.mission_control import MissionControl
from server.control.mission_store import MissionStore
from server.core.clock import StationClock
from server.core.config import RUN_DIR, NodeSpec, Settings, get_settings
from server.core.datadir import CHECKPOINT_NAME, DataDir
from server.core.errors import ServiceError
from server.core.security import (
    ACCESS_RESPONSES,
    AccessMiddleware,
    AccessPolicy,
    new_token,
    scrub_tokens_from_logs,
)
from server.feed.broadcast import Broadcast
from server.feed.hub import Hub
from server.feed.views import Views
from server.model.alerts import AlertLevel, UnknownAlertError
from server.model.missions import MissionRunner
from server.procedures.bench import BenchService
from server.procedures.jobs import Job
from server.recording.recordings import RecordingService
from server.recording.replay import ReplayService
from server.recording.slam_runs import SlamRunService
from server.station.intake import Intake
from server.station.monitor import Monitor
from server.station.overlay import CSpaceParams
from server.station.state import GroundState
from server.supervision.supervisor import NodeExit, Supervisor, SupervisorPolicy
from server.wire.dispatch import ClientHandlers
from server.wire.protocol import encode

log = logging.getLogger(__name__)

ROUTERS = (
    overview,
    trajectory,
    maps,
    library,
    goal,
    missions,
    motion,
    velocity,
    stop,
    pid,
    calibration,
    pose,
    nodes,
    alerts,
    recordings,
    replay,
    slam_runs,
    workbench,
    presets,
    inspect,
)


def api_router() -> APIRouter:
    """All REST routers under `/api`."""
    api = APIRouter(prefix="/api", responses=ACCESS_RESPONSES)
    for module in ROUTERS:
        api.include_router(module.router)
    return api


def with_token(settings: Settings) -> Settings:
    """`settings` with the run's token: `BOTLAB_TOKEN` / `--token`, else a random one (none
    when auth is off)."""
    if not settings.auth or settings.token is not None:
        return settings
    return settings.model_copy(update={"token": new_token()})


def access_policy(settings: Settings) -> AccessPolicy:
    """The access checks of `settings` (`server.core.security`)."""
    return AccessPolicy.build(
        token=settings.token if settings.auth else None,
        bind_host=settings.host,
        port=settings.port,
        allowed_hosts=settings.allowed_hosts,
        allowed_origins=settings.allowed_origins,
    )


def dashboard_url(settings: Settings) -> str:
    """The URL to open: `http://HOST:PORT/?token=…` (the token becomes a cookie)."""
    host = "127.0.0.1" if settings.host in ("0.0.0.0", "::", "") else settings.host
    shown = f"[{host}]" if ":" in host else host
    query = f"?token={settings.token}" if settings.auth and settings.token else ""
    return f"http://{shown}:{settings.port}/{query}"


def pick_run(settings: Settings, data: DataDir) -> Path:
    """This run's folder: the latest one with a SLAM checkpoint for `--resume`, else new."""
    if settings.resume:
        latest = data.latest_run()
        if latest is not None:
            log.info("resuming run %s", latest.name)
            return latest
        log.warning("--resume: no earlier run has a SLAM checkpoint; starting a new map")
    return data.new_run()


def node_specs(settings: Settings, data: DataDir, run_dir: Path) -> list[NodeSpec]:
    """The supervised nodes; the SLAM node (when it runs the default command) gets its run's
    checkpoint (`--checkpoint`), and with `start_map` localizes on that saved map. `{run_dir}`
    in a node's command or args is this run's folder (the demo's fake bot keeps its pose there,
    so `--resume` finds it where SLAM's checkpoint has it)."""
    specs = []
    for spec in settings.supervised_nodes():
        if any(RUN_DIR in part for part in (*spec.command, *spec.args)):
            spec = spec.model_copy(
                update={
                    "command": [p.replace(RUN_DIR, str(run_dir)) for p in spec.command],
                    "args": [p.replace(RUN_DIR, str(run_dir)) for p in spec.args],
                }
            )
        if spec.name == "slam" and not spec.command:
            extra = ["--checkpoint", str(run_dir / CHECKPOINT_NAME)]
            extra += ["--checkpoint-period-s", str(settings.checkpoint_period_s)]
            if settings.start_map:
                extra += ["--mode", "localization_only"]
                extra += ["--map", str(data.map_yaml(settings.start_map))]
            spec = spec.model_copy(update={"args": [*spec.args, *extra]})
        specs.append(spec)
    return specs


def node_exit_alert(state: GroundState) -> Callable[[NodeExit], None]:
    """The supervisor's exit callback: a crash is an error alert with the node's last lines."""

    def on_exit(report: NodeExit) -> None:
        state.raise_alert(
            f"node:{report.name}",
            AlertLevel.ERROR,
            "supervisor",
            report.message(),
            detail="\n".join(report.log_tail),
        )

    return on_exit


def workbench_alert(state: GroundState) -> Callable[[Job], None]:
    """The workbench jobs' failure callback: a warning alert with the reason."""

    def on_failure(job: Job) -> None:
        state.raise_alert(
            f"workbench:{job.kind}", AlertLevel.WARNING, "workbench", f"{job.kind}: {job.error}"
        )

    return on_failure


def sim_collisions(state: GroundState) -> Callable[[], int | None]:
    """The sim's wall-contact count from its last SIM_STATUS (None: no sim)."""

    def count() -> int | None:
        sim = state.status.latest(ch.SIM_STATUS, SimStatus)
        return None if sim is None else sim.collisions

    return count


def build_runtime(settings: Settings) -> Runtime:
    """Every room of one app, each handed its dependencies; nothing started yet."""
    data = DataDir(settings.data_dir)
    run_dir = pick_run(settings, data)
    bus = Bus(settings.lcm_url)
    state = GroundState.from_settings(settings)
    hub = Hub(state, settings.ws_outbox_max_frames)
    broadcast = Broadcast(state, hub, settings, bus.stats)
    views = Views(hub, broadcast)
    gate = ControlGate()
    limits = Limits(settings.max_vx_m_s, settings.max_wz_rad_s)
    commands = Commands(bus, state, limits, gate=gate)
    runner = MissionRunner(
        settings.mission_waypoint_timeout_s,
        settings.mission_goal_match_m,
        settings.mission_plan_retry_s,
    )
    # one id per server process: `--resume` reuses the run folder (its SLAM checkpoint), and
    # the missions the killed process left must still be an earlier run's (interrupted, listed)
    store = MissionStore(
        data.missions_db, f"{run_dir.name}/{secrets.token_hex(4)}", settings.missions_kept
    )
    clock = StationClock.on(bus, sim_time=settings.sim_time)
    missions = MissionControl(runner, commands, state, clock.dates, store=store)
    monitor = Monitor(state, bus.stats, clock=clock.monotonic)
    cspace = CSpaceParams.from_settings(settings)
    intake = Intake(bus, state, missions, monitor, cspace, clock=clock.monotonic)
    supervisor = Supervisor(
        node_specs(settings, data, run_dir),
        settings.lcm_url,
        SupervisorPolicy.from_settings(settings),
        on_change=state.set_nodes,
        on_exit=node_exit_alert(state),
        sim_time=settings.sim_time,
    )
    recorder = RecordingService(
        settings.recordings_folder(),
        settings.lcm_url,
        cap_bytes=settings.recordings_max_bytes,
        channels_regex=settings.recording_channels_regex,
        state=state,
        publish=lambda frame: views.publish_fact("recording", encode(frame)),
    )

    def recording_name() -> str | None:
        status = recorder.status()
        return Path(status.path).name if status is not None and status.recording else None

    bench = BenchService(
        bus, gate, on_failure=workbench_alert(state), collisions=sim_collisions(state)
    )
    replayer = ReplayService(
        settings,
        views,
        gate,
        state,
        mission_active=lambda: runner.active() is not None or bench.busy(),
        path_of=recorder.path_of,
        recording_name=recording_name,
    )
    runs = SlamRunService(
        recorder.folder,
        recorder.path_of,
        room_for=recorder.check_room,
        on_done=lambda run: recorder.publish_frame(),
    )
    handlers = ClientHandlers(refusals=(CommandError, ControlRefusedError, UnknownAlertError))
    for room in (missions, commands, monitor, bench):  # stop: the missions, then the workbench
        room.register_handlers(handlers)
    return Runtime(
        settings,
        bus,
        state,
        hub,
        broadcast,
        commands,
        missions,
        monitor,
        intake,
        supervisor,
        views=views,
        gate=gate,
        recordings=recorder,
        replay=replayer,
        slam_runs=runs,
        handlers=handlers,
        data=data,
        run_dir=run_dir,
        bench=bench,
        clock=clock,
    )


class GatedFoxglove:
    """The live Foxglove endpoint: the SDK's server on a loopback port of its own, and the gate
    (`server.api.foxglove_gate`) on the Foxglove port, which checks Host, Origin and token."""

    def __init__(self, live: Any, gate: Any) -> None:
        self.live, self.gate = live, gate

    @property
    def url(self) -> str:
        return str(self.gate.url)

    def stop(self) -> None:
        self.gate.stop()
        self.live.stop()


def start_foxglove(settings: Settings, policy: AccessPolicy | None = None) -> GatedFoxglove | None:
    """The live Foxglove endpoint (None when it is off or failed: the server runs without)."""
    if not settings.foxglove_enabled:
        return None
    from botlab.recording.foxglove_live import FoxgloveLive, FoxgloveLiveConfig
    from server.api.foxglove_gate import FoxgloveAccess, FoxgloveGate

    live = FoxgloveLive(settings.lcm_url, FoxgloveLiveConfig(port=0))
    try:
        live.start()
    except RuntimeError:
        log.exception("the Foxglove endpoint did not start; the server runs without it")
        return None
    access = FoxgloveAccess.build(
        policy or access_policy(settings), settings.foxglove_allowed_origins
    )
    gate = FoxgloveGate(access, "127.0.0.1", settings.foxglove_port, live.port)
    try:
        gate.start()
    except RuntimeError:
        log.exception("the Foxglove port did not open; the server runs without Foxglove")
        live.stop()
        return None
    log.info("Foxglove live on %s (Host, Origin and token checked)", gate.url)
    return GatedFoxglove(live, gate)


def start_viz3d(runtime: Runtime, access: AccessPolicy | None = None) -> Any:
    """Start the viser 3D view (None when it is off or failed: the dashboard runs without)."""
    if not runtime.settings.viser_enabled:
        return None
    try:
        from server.feed import viz3d

        return viz3d.start(runtime.settings, runtime.state, runtime.missions, access)
    except Exception:
        log.exception("the 3D view did not start; the dashboard runs without it")
        return None


def create_app(settings: Settings | None = None) -> FastAPI:
    """The app for `settings` (default: `Settings()` from the environment)."""
    settings = with_token(settings or Settings())
    policy = access_policy(settings)
    scrub_tokens_from_logs()  # the access log never shows the token

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        runtime = build_runtime(settings)
        app.state.runtime = runtime
        runtime.broadcast.start()
        runtime.intake.start()
        if runtime.bench is not None:
            runtime.bench.start()  # its subscriptions, before the bus thread runs
        runtime.bus.start()
        runtime.state.set_nodes(runtime.supervisor.public())
        runtime.replay.start(asyncio.get_running_loop())
        tickers = [
            asyncio.create_task(runtime.broadcast.run_ticker()),
            asyncio.create_task(runtime.missions.run_ticker()),
            asyncio.create_task(runtime.monitor.run_ticker()),
            asyncio.create_task(runtime.recordings.run_ticker()),
            asyncio.create_task(runtime.replay.run_ticker()),
        ]
        runtime.foxglove = await asyncio.to_thread(start_foxglove, settings, policy)
        await runtime.supervisor.start_all()
        runtime.viz3d = await asyncio.to_thread(start_viz3d, runtime, policy)
        log.info("ground station on %s (LCM %s)", dashboard_url(settings), settings.lcm_url)
        try:
            yield
        finally:
            await asyncio.to_thread(runtime.replay.close)
            await asyncio.to_thread(runtime.recordings.close)
            await asyncio.to_thread(runtime.slam_runs.close)
            if runtime.bench is not None:
                await asyncio.to_thread(runtime.bench.close)
            if runtime.foxglove is not None:
                await asyncio.to_thread(runtime.foxglove.stop)
            if runtime.viz3d is not None and hasattr(runtime.viz3d, "stop"):
                with contextlib.suppress(Exception):
                    await asyncio.to_thread(runtime.viz3d.stop)
            await runtime.supervisor.stop_all()
            for ticker in tickers:
                ticker.cancel()
                with contextlib.suppress(asyncio.CancelledError):
                    await ticker
            runtime.bus.stop()
            runtime.intake.stop()
            runtime.broadcast.stop()
            for outbox in runtime.hub.clients:
                runtime.hub.disconnect(outbox)
            if runtime.missions.store is not None:
                runtime.missions.store.close()

    app = FastAPI(
        title="BotLab Ground Station",
        version="0.1.0",
        description="REST API of the ground station; the live stream is the `/ws` websocket "
        "(docs/ws-protocol.md). Metres, radians, seconds; map frame, REP-103.",
        lifespan=lifespan,
        default_response_class=SafeJSONResponse,
        docs_url=None,
        redoc_url=None,
    )
    add_docs(app)
    app.dependency_overrides[get_settings] = lambda: settings
    app.state.access = policy
    app.add_exception_handler(RequestValidationError, validation_error_handler)
    app.add_exception_handler(StarletteHTTPException, http_error_handler)
    app.add_middleware(BodyLimitMiddleware, max_bytes=settings.max_body_bytes)
    app.add_middleware(AccessMiddleware, policy=policy)  # outermost: runs first
    app.add_exception_handler(ControlRefusedError, _control_refused)
    app.add_exception_handler(ServiceError, _service_error)
    app.include_router(api_router())
    app.include_router(ws_router)
    if settings.web_dir.is_dir():
        app.mount("/", StaticFiles(directory=settings.web_dir, html=True), name="web")
    else:
        log.warning("no dashboard: %s is not a folder", settings.web_dir)
    return app


async def _control_refused(_request: Request, exc: Exception) -> JSONResponse:
    """A command refused while control is off (a replay is open): 409 with the reason."""
    return SafeJSONResponse({"detail": str(exc)}, status_code=409)


async def _service_error(_request: Request, exc: Exception) -> JSONResponse:
    """A recording, replay or SLAM-run request refused: its status and reason."""
    assert isinstance(exc, ServiceError)
    if exc.status == 422:  # the shape every 422 has (the OpenAPI's HTTPValidationError)
        detail = [{"loc": ["body"], "msg": str(exc), "type": "value_error"}]
        return SafeJSONResponse({"detail": detail}, status_code=422)
    return SafeJSONResponse({"detail": str(exc)}, status_code=exc.status)
