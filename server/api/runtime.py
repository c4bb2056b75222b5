"""The resources of one running app, built in the lifespan and reached through dependencies."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from botlab.bus import Bus
from server.control.commands import Commands
from server.control.gate import ControlGate
from server.control.mission_control import MissionControl
from server.core.clock import StationClock
from server.core.config import Settings
from server.core.datadir import DataDir
from server.feed.broadcast import Broadcast
from server.feed.hub import Hub
from server.feed.views import Views
from server.procedures.bench import BenchService
from server.recording.recordings import RecordingService
from server.recording.replay import ReplayService
from server.recording.slam_runs import SlamRunService
from server.station.intake import Intake
from server.station.monitor import Monitor
from server.station.state import GroundState
from server.supervision.supervisor import Supervisor
from server.wire.dispatch import ClientHandlers


@dataclass
class Runtime:
    """Everything the routes and the websocket need (no module globals anywhere).

    Attributes:
        settings: The app's settings.
        bus: The bot's bus.
        state: The one store.
        hub: The connected websocket clients.
        broadcast: State -> frames -> clients.
        commands: The only publisher to the bot.
        missions: Goals and missions.
        monitor: What went wrong -> alerts.
        intake: Bus -> state.
        supervisor: The worker nodes.
        views: What the websocket clients see (live, or a replay).
        gate: Whether operators may command the robot (not while replaying).
        recordings: The ground station's recorder and its folder.
        replay: The dashboard's replay.
        slam_runs: SLAM re-runs on recordings.
        handlers: What each websocket client message does (registered by the rooms).
        viz3d: The 3D view, when it runs.
        data: The data directory (maps, runs, missions).
        run_dir: This run's folder (its SLAM checkpoint).
        foxglove: The live Foxglove endpoint, when it runs.
        bench: The PID and calibration workbench (its procedures as jobs).
        clock: The station's clock: the wall's, or the sim's under `--sim-time`.
    """

    settings: Settings
    bus: Bus
    state: GroundState
    hub: Hub
    broadcast: Broadcast
    commands: Commands
    missions: MissionControl
    monitor: Monitor
    intake: Intake
    supervisor: Supervisor
    views: Views
    gate: ControlGate
    recordings: RecordingService
    replay: ReplayService
    slam_runs: SlamRunService
    handlers: ClientHandlers
    viz3d: Any = None
    data: DataDir | None = None
    run_dir: Path | None = None
    foxglove: Any = None
    bench: BenchService | None = None
    clock: StationClock = field(default_factory=StationClock)
