"""`create_app(settings)`: the ground station's FastAPI app. Resources live in the lifespan.

`build_runtime` builds each room and hands it its dependencies, in order: the bus, the state
(the one store), the hub and the broadcast (state -> frames -> clients), the commands (the only
publisher), the mission control (goals and missions), the monitor (what went wrong -> alerts),
the intake (bus -> state) and the supervisor (whose node changes and crashes go to the state).
Startup then starts the broadcast, the intake, the bus thread, the tickers, the nodes and the 3D
view (`server.viz3d`, when `settings.viser_enabled`); shutdown reverses it. The dashboard
(`settings.web_dir`) is served at `/`, after `/api`, `/ws` and `/docs`.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator, Callable
from typing import Any

from fastapi import APIRouter, FastAPI
from fastapi.staticfiles import StaticFiles

from botlab.bus import Bus
from server.alerts import AlertLevel
from server.api.docs import add_docs
from server.api.routes import (
    alerts,
    calibration,
    goal,
    maps,
    missions,
    motion,
    nodes,
    overview,
    pid,
    pose,
    stop,
    trajectory,
    velocity,
)
from server.broadcast import Broadcast
from server.commands import Commands, Limits
from server.config import Settings, get_settings
from server.hub import Hub
from server.intake import Intake
from server.mission_control import MissionControl
from server.missions import MissionRunner
from server.monitor import Monitor
from server.overlay import CSpaceParams
from server.runtime import Runtime
from server.state import GroundState
from server.supervisor import NodeExit, Supervisor, SupervisorPolicy
from server.ws import router as ws_router

log = logging.getLogger(__name__)

ROUTERS = (
    overview,
    trajectory,
    maps,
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
)


def api_router() -> APIRouter:
    """All REST routers under `/api`."""
    api = APIRouter(prefix="/api")
    for module in ROUTERS:
        api.include_router(module.router)
    return api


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


def build_runtime(settings: Settings) -> Runtime:
    """Every room of one app, each handed its dependencies; nothing started yet."""
    bus = Bus(settings.lcm_url)
    state = GroundState.from_settings(settings)
    hub = Hub(state, settings.ws_outbox_max_frames)
    broadcast = Broadcast(state, hub, settings, bus.stats)
    commands = Commands(bus, state, Limits(settings.max_vx_m_s, settings.max_wz_rad_s))
    runner = MissionRunner(
        settings.mission_waypoint_timeout_s,
        settings.mission_goal_match_m,
        settings.mission_plan_retry_s,
    )
    missions = MissionControl(runner, commands, state)
    monitor = Monitor(state, bus.stats)
    intake = Intake(bus, state, missions, monitor, CSpaceParams.from_settings(settings))
    supervisor = Supervisor(
        settings.supervised_nodes(),
        settings.lcm_url,
        SupervisorPolicy.from_settings(settings),
        on_change=state.set_nodes,
        on_exit=node_exit_alert(state),
    )
    return Runtime(
        settings, bus, state, hub, broadcast, commands, missions, monitor, intake, supervisor
    )


def start_viz3d(runtime: Runtime) -> Any:
    """Start the viser 3D view (None when it is off or failed: the dashboard runs without)."""
    if not runtime.settings.viser_enabled:
        return None
    try:
        from server import viz3d

        return viz3d.start(runtime.settings, runtime.state, runtime.missions)
    except Exception:
        log.exception("the 3D view did not start; the dashboard runs without it")
        return None


def create_app(settings: Settings | None = None) -> FastAPI:
    """The app for `settings` (default: `Settings()` from the environment)."""
    settings = settings or Settings()

    @contextlib.asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        runtime = build_runtime(settings)
        app.state.runtime = runtime
        runtime.broadcast.start()
        runtime.intake.start()
        runtime.bus.start()
        runtime.state.set_nodes(runtime.supervisor.public())
        tickers = [
            asyncio.create_task(runtime.broadcast.run_ticker()),
            asyncio.create_task(runtime.missions.run_ticker()),
            asyncio.create_task(runtime.monitor.run_ticker()),
        ]
        await runtime.supervisor.start_all()
        runtime.viz3d = await asyncio.to_thread(start_viz3d, runtime)
        log.info(
            "ground station on http://%s:%d/ (LCM %s)",
            settings.host,
            settings.port,
            settings.lcm_url,
        )
        try:
            yield
        finally:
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

    app = FastAPI(
        title="BotLab Ground Station",
        version="0.1.0",
        description="REST API of the ground station; the live stream is the `/ws` websocket "
        "(docs/ws-protocol.md). Metres, radians, seconds; map frame, REP-103.",
        lifespan=lifespan,
        docs_url=None,
        redoc_url=None,
    )
    add_docs(app)
    app.dependency_overrides[get_settings] = lambda: settings
    app.include_router(api_router())
    app.include_router(ws_router)
    if settings.web_dir.is_dir():
        app.mount("/", StaticFiles(directory=settings.web_dir, html=True), name="web")
    else:
        log.warning("no dashboard: %s is not a folder", settings.web_dir)
    return app
