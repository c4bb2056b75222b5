"""The resources of one running app, built in the lifespan and reached through dependencies."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from botlab.bus import Bus
from server.broadcast import Broadcast
from server.commands import Commands
from server.config import Settings
from server.hub import Hub
from server.intake import Intake
from server.mission_control import MissionControl
from server.monitor import Monitor
from server.state import GroundState
from server.supervisor import Supervisor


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
        viz3d: The 3D view, when it runs.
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
    viz3d: Any = None
