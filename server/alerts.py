"""One alert model: what went wrong (server faults, node crashes, refused goals, LCM drops).

An `Alert` is keyed by what it is about (`key`): raising the same key again counts a repeat
instead of adding a row, clearing it marks it inactive (the node runs again, the next goal was
planned). `AlertBoard` keeps the most recent ones, bounded. Pure: the time is passed in.
The ground state holds the board (`GroundState.raise_alert`); the `alerts` frame and
`GET /api/state` carry `AlertBoard.alerts()`.
"""

from __future__ import annotations

import enum
from collections import OrderedDict
from dataclasses import dataclass, replace


class AlertLevel(enum.IntEnum):
    """How bad an alert is (sent as its lower-case name)."""

    INFO = 0
    WARNING = 1
    ERROR = 2


@dataclass(frozen=True)
class Alert:
    """One thing the operator should know about.

    Attributes:
        key: What it is about, the same across repeats (e.g. "node:slam", "planner:goal").
        level: How bad.
        source: Who raised it: "server", "supervisor", "planner", "missions", "lcm".
        message: What happened, in plain words.
        first_s: When it was first raised, s (server wall clock).
        last_s: When it was last raised, s (server wall clock).
        count: Times it was raised.
        active: Still the case (false once cleared, e.g. the node runs again).
    """

    key: str
    level: AlertLevel
    source: str
    message: str
    first_s: float
    last_s: float
    count: int = 1
    active: bool = True


class AlertBoard:
    """The most recent alerts by key, newest last (not thread-safe: the state's lock guards it).

    Args:
        max_alerts: Alerts kept; the oldest inactive ones go first, then the oldest.
    """

    def __init__(self, max_alerts: int = 50) -> None:
        self.max_alerts = max_alerts
        self._alerts: OrderedDict[str, Alert] = OrderedDict()

    def raise_alert(
        self, key: str, level: AlertLevel, source: str, message: str, now_s: float
    ) -> Alert:
        """Raise `key` (a repeat counts and moves it to the end)."""
        old = self._alerts.pop(key, None)
        if old is None:
            alert = Alert(key, level, source, message, now_s, now_s)
        else:
            count = old.count + 1
            alert = replace(
                old, level=level, message=message, last_s=now_s, count=count, active=True
            )
        self._alerts[key] = alert
        self._trim()
        return alert

    def clear(self, key: str) -> bool:
        """Mark `key` inactive; True when it was active."""
        old = self._alerts.get(key)
        if old is None or not old.active:
            return False
        self._alerts[key] = replace(old, active=False)
        return True

    def alerts(self) -> list[Alert]:
        """Every kept alert, oldest first."""
        return list(self._alerts.values())

    def _trim(self) -> None:
        while len(self._alerts) > self.max_alerts:
            victim = next((k for k, a in self._alerts.items() if not a.active), None)
            del self._alerts[victim if victim is not None else next(iter(self._alerts))]
