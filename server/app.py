"""`create_app(settings)`: the ground station's FastAPI app. Resources live in the lifespan.

Startup: open the LCM bus, subscribe the bridge, start the bus thread, the frame ticker and the
node supervisor, then the 3D view if `server/viz3d.py` exists (hook below). Shutdown reverses it.
The dashboard (`settings.web_dir`) is served at `/`, after `/api`, `/ws` and `/docs`.

3D view hook: if the module `server.viz3d` exists and `settings.viser_enabled`, the lifespan
calls `server.viz3d.start(settings, state, commands)` if the module has such a function, else
`server.viz3d.Viz3D.from_settings(settings, state, commands.set_goal)` and `.start()` on it; it
keeps the object and calls `.stop()` on it at shutdown. `state` is the `GroundState`, `commands`
the `Commands`; `set_goal(x, y, theta_or_None)` raises `CommandError` (a ValueError) to refuse.
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib
import importlib.util
import logging
from collections.abc import AsyncIterator
from typing import Any

from fastapi import APIRouter, FastAPI
from fastapi.staticfiles import StaticFiles

from botlab.bus import Bus
from server.api.routes import (
    calibration,
    goal,
    map,
    missions,
    motion,
    nodes,
    pid,
    pose,
    state,
    stop,
    trajectory,
    velocity,
)
from server.bridge import Bridge
from server.commands import Commands
from server.config import Settings, get_settings
from server.hub import Hub
from server.missions import MissionRunner
from server.runtime import Runtime
from server.state import GroundState
from server.supervisor import Supervisor, SupervisorPolicy
from server.ws import router as ws_router

log = logging.getLogger(__name__)

ROUTERS = (
    state,
    trajectory,
    map,
    goal,
    missions,
    motion,
    velocity,
    stop,
    pid,
    calibration,
    pose,
    nodes,
)


def api_router() -> APIRouter:
    """All REST routers under `/api`."""
    api = APIRouter(prefix="/api")
    for module in ROUTERS:
        api.include_router(module.router)
    return api


def build_runtime(settings: Settings) -> Runtime:
    """Every resource of one app, wired, not yet started."""
    bus = Bus(settings.lcm_url)
    ground = GroundState.from_settings(settings)
    hub = Hub(ground, settings.ws_outbox_max_frames)
    runner = MissionRunner(
        settings.mission_waypoint_timeout_s,
        settings.mission_goal_match_m,
        settings.mission_plan_retry_s,
    )
    bridge = Bridge(bus, ground, hub, runner, settings)
    commands = Commands(bus, ground, bridge, runner)
    bridge.on_mission_commands = commands.execute
    bridge.on_planner_answer = commands.planner_answered
    supervisor = Supervisor(
        settings.supervised_nodes(),
        settings.lcm_url,
        SupervisorPolicy.from_settings(settings),
        on_change=bridge.broadcast_nodes,
    )
    return Runtime(settings, bus, ground, hub, bridge, runner, commands, supervisor)


def start_viz3d(runtime: Runtime) -> Any:
    """Start the viser 3D view if `server/viz3d.py` exists (see the module docstring)."""
    if not runtime.settings.viser_enabled or importlib.util.find_spec("server.viz3d") is None:
        return None
    try:
        viz3d = importlib.import_module("server.viz3d")
        if hasattr(viz3d, "start"):
            return viz3d.start(runtime.settings, runtime.state, runtime.commands)
        view = viz3d.Viz3D.from_settings(runtime.settings, runtime.state, runtime.commands.set_goal)
        view.start()
        return view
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
        runtime.bridge.subscribe()
        runtime.bridge.start()
        runtime.bus.start()
        runtime.bridge.broadcast_nodes(runtime.supervisor.public())
        ticker = asyncio.create_task(runtime.bridge.run_ticker(runtime.commands.mission_tick))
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
            ticker.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await ticker
            runtime.bus.stop()
            runtime.bridge.stop()
            for outbox in runtime.hub.clients:
                runtime.hub.disconnect(outbox)

    app = FastAPI(
        title="BotLab Ground Station",
        version="0.1.0",
        description="REST API of the ground station; the live stream is the `/ws` websocket "
        "(docs/ws-protocol.md). Metres, radians, seconds; map frame, REP-103.",
        lifespan=lifespan,
    )
    app.dependency_overrides[get_settings] = lambda: settings
    app.include_router(api_router())
    app.include_router(ws_router)
    if settings.web_dir.is_dir():
        app.mount("/", StaticFiles(directory=settings.web_dir, html=True), name="web")
    else:
        log.warning("no dashboard: %s is not a folder", settings.web_dir)
    return app
