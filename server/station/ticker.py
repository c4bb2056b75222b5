"""A ticker that survives its own failures: each one is an error alert, the next tick comes."""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable

from server.model.alerts import AlertLevel
from server.station.state import GroundState

log = logging.getLogger(__name__)


async def run_every(
    period_s: float, tick: Callable[[], None], state: GroundState, key: str, what: str
) -> None:
    """Call `tick` every `period_s` forever (cancel the task to stop); a failure is logged and
    raised as the alert `key` ("server:..."): "`what` failed: ..."."""
    while True:
        try:
            tick()
        except Exception as exc:
            log.exception("%s failed", what)
            state.raise_alert(key, AlertLevel.ERROR, "server", f"{what} failed: {exc!r}")
        await asyncio.sleep(period_s)
