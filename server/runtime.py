"""The resources of one running app, built in the lifespan and reached through dependencies."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from botlab.bus import Bus
from server.bridge import Bridge
from server.commands import Commands
from server.config import Settings
from server.hub import Hub
from server.missions import MissionRunner
from server.state import GroundState
from server.supervisor import Supervisor


@dataclass
class Runtime:
    """Everything the routes and the websocket need (no module globals anywhere)."""

    settings: Settings
    bus: Bus
    state: GroundState
    hub: Hub
    bridge: Bridge
    missions: MissionRunner
    commands: Commands
    supervisor: Supervisor
    viz3d: Any = None
