"""Replay policy, pure: which channels are never replayed, where replay may go, and when each
message is due.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

from botlab.channels import CHANNELS, DEFAULT_LCM_URL

COMMAND_CHANNELS: frozenset[str] = frozenset(
    c.name for c in CHANNELS if c.direction.startswith("→ bot")
)
"""Channels that command the bot (direction "→ bot" in the channel table): never replayed."""

DEFAULT_REPLAY_LCM_URL = "udpm://239.255.76.67:7668?ttl=0"
"""Where replay goes by default: the bot's multicast group on the next port, so a ground
station started with this URL shows the replay and the bot's own bus never sees it."""

ROBOT_BUS_ENV = "BOTLAB_LCM_URL"
"""The ground station's setting of the robot's bus; replay refuses it too."""

_UDPM = re.compile(r"^udpm://(?P<group>[^:/?]+)(?::(?P<port>\d+))?")
_LCM_DEFAULT_PORT = 7667


def is_command_channel(channel: str) -> bool:
    return channel in COMMAND_CHANNELS


def bus_address(url: str) -> tuple[str, int] | None:
    """(group, port) of a udpm URL, None for other providers."""
    match = _UDPM.match(url)
    if match is None:
        return None
    return match["group"], int(match["port"] or _LCM_DEFAULT_PORT)


def robot_bus_urls(environ: dict[str, str] | None = None) -> list[str]:
    """The buses a robot listens on: LCM's default and the ground station's configured one."""
    env = os.environ if environ is None else environ
    urls = [DEFAULT_LCM_URL]
    if env.get(ROBOT_BUS_ENV):
        urls.append(env[ROBOT_BUS_ENV])
    return urls


def is_robot_bus(url: str, robot_urls: list[str]) -> bool:
    """True when `url` reaches the same multicast group and port as one of `robot_urls`."""
    address = bus_address(url)
    return address is not None and address in {bus_address(u) for u in robot_urls}


@dataclass(frozen=True)
class ReplayConfig:
    """How a log is replayed.

    Attributes:
        speed: Log seconds per wall second (≤ 0: as fast as possible).
        start_s: Where to begin, s after the log's first event.
        loop: Start again at `start_s` after the end, until stopped.
        prime: Before the first event, publish the latest message of each channel before
            `start_s` (the last map, gains, statuses), so a viewer is not blank until they
            come round again.
    """

    speed: float = 1.0
    start_s: float = 0.0
    loop: bool = False
    prime: bool = True

    def __post_init__(self) -> None:
        if self.start_s < 0:
            raise ValueError("start_s must be ≥ 0")


@dataclass(frozen=True)
class ReplayClock:
    """Log time to wall time: a message is due at wall_start_s + (t - log_start) / speed.

    Attributes:
        log_start_us: Log time that plays at wall_start_s, µs.
        wall_start_s: Wall (monotonic) time of log_start_us, s.
        speed: Log seconds per wall second (≤ 0: everything is due at once).
    """

    log_start_us: int
    wall_start_s: float
    speed: float

    def due_s(self, timestamp_us: int) -> float:
        if self.speed <= 0:
            return self.wall_start_s
        return self.wall_start_s + (timestamp_us - self.log_start_us) / 1e6 / self.speed
