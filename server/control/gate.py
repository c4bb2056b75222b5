"""The control gate: whether operators may command the robot now (not while replaying).

While the dashboard replays a recording, what it shows is not the robot's present, so every
command that makes the robot move or changes its configuration (goals, missions, teleop,
motions, gains, calibration, pose estimates) is refused with `ControlRefusedError`, which the REST
API answers with 409 and the websocket with an `error` frame, both with the reason. Stopping
is never refused: STOP, a zero velocity, cancelling a goal or a mission only make the robot do
less, and an operator must always be able to stop it.
"""

from __future__ import annotations

import threading


class ControlRefusedError(Exception):
    """A command refused because control is off; the message says why."""


class ControlGate:
    """Open (commands go through) or closed with a reason. Thread-safe."""

    def __init__(self) -> None:
        self._reason: str | None = None
        self._lock = threading.Lock()

    @property
    def reason(self) -> str | None:
        """Why control is off (None: it is on)."""
        with self._lock:
            return self._reason

    def close(self, reason: str) -> None:
        with self._lock:
            self._reason = reason

    def open(self) -> None:
        with self._lock:
            self._reason = None

    def check(self, what: str) -> None:
        """Raise ControlRefusedError naming `what` when control is off."""
        reason = self.reason
        if reason is not None:
            raise ControlRefusedError(f"{what} refused: {reason}")
