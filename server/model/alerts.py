"""One alert model: what went wrong (server faults, node crashes, SLAM trouble, collisions,
refused goals, stale poses, LCM drops, a full disk), after Foxglove's Problems panel and Nav2's
diagnostics.

An `Alert` is keyed by what it is about (`key`). Raising a key again is either a new occurrence
(`repeat=True`: the node crashed again, one more wall contact) which raises `count` and asks for
a new acknowledgement, or the same condition still holding (`repeat=False`: SLAM still matches
poorly, the pose is still stale), which only refreshes its message and time. Clearing a key
marks it inactive (the node runs again, SLAM matches well again); it stays listed, and stays
unacknowledged until the operator acknowledges it. `AlertBoard` keeps the most recent ones,
bounded. Pure: the time is passed in. The ground state holds the board
(`GroundState.raise_alert`); the `alerts` frame and `GET /api/state` carry `AlertBoard.alerts()`.
"""

from __future__ import annotations

import enum
from collections import OrderedDict
from dataclasses import dataclass, replace


class UnknownAlertError(LookupError):
    """No alert has this key."""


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
        source: Who raised it: "server", "supervisor", "planner", "missions", "lcm", "slam", ...
        message: What happened, in plain words.
        first_s: When it was first raised, s (server wall clock).
        last_s: When it was last raised or refreshed, s (server wall clock).
        count: Occurrences (a condition that persists counts once).
        active: Still the case (false once cleared, e.g. the node runs again).
        acknowledged: The operator has seen it (a new occurrence asks again).
        detail: More lines behind the message (a crashed node's last log lines), or "".
    """

    key: str
    level: AlertLevel
    source: str
    message: str
    first_s: float
    last_s: float
    count: int = 1
    active: bool = True
    acknowledged: bool = False
    detail: str = ""


class AlertBoard:
    """The most recent alerts by key, newest last (not thread-safe: the state's lock guards it).

    Args:
        max_alerts: Alerts kept; acknowledged inactive ones go first, then inactive ones, then
            the oldest.
    """

    def __init__(self, max_alerts: int = 50) -> None:
        self.max_alerts = max_alerts
        self._alerts: OrderedDict[str, Alert] = OrderedDict()

    def raise_alert(
        self,
        key: str,
        level: AlertLevel,
        source: str,
        message: str,
        now_s: float,
        *,
        detail: str = "",
        repeat: bool = True,
    ) -> tuple[Alert, bool]:
        """Raise `key`; returns the alert and whether anything an operator sees changed.

        Args:
            key: What it is about.
            level: How bad.
            source: Who raises it.
            message: What happened.
            now_s: Wall clock, s.
            detail: Lines behind the message.
            repeat: A new occurrence (counts, moves to the end, asks for acknowledgement).
                False: the condition still holds; only a new occurrence when the alert was
                inactive or its level rose.
        """
        old = self._alerts.get(key)
        if old is None:
            alert = Alert(key, level, source, message, now_s, now_s, detail=detail)
        elif repeat or not old.active or level > old.level:
            alert = replace(
                old,
                level=level,
                source=source,
                message=message,
                last_s=now_s,
                count=old.count + 1,
                active=True,
                acknowledged=False,
                detail=detail or old.detail,
            )
        else:
            alert = replace(
                old, level=level, message=message, last_s=now_s, detail=detail or old.detail
            )
            self._alerts[key] = alert
            return alert, (alert.level, alert.message) != (old.level, old.message)
        self._alerts.pop(key, None)
        self._alerts[key] = alert
        self._trim()
        return alert, True

    def clear(self, key: str, note: str | None = None) -> bool:
        """Mark `key` inactive, its message followed by `note` (how it ended) if given; True
        when it was active."""
        old = self._alerts.get(key)
        if old is None or not old.active:
            return False
        message = f"{old.message}; {note}" if note else old.message
        self._alerts[key] = replace(old, active=False, message=message)
        return True

    def acknowledge(self, key: str) -> bool:
        """The operator has seen `key`; True when it was unacknowledged (KeyError: unknown)."""
        old = self._alerts[key]
        if old.acknowledged:
            return False
        self._alerts[key] = replace(old, acknowledged=True)
        return True

    def acknowledge_all(self) -> int:
        """Acknowledge every alert; the number that were not."""
        keys = [k for k, a in self._alerts.items() if not a.acknowledged]
        for key in keys:
            self.acknowledge(key)
        return len(keys)

    def get(self, key: str) -> Alert | None:
        return self._alerts.get(key)

    def alerts(self) -> list[Alert]:
        """Every kept alert, oldest first."""
        return list(self._alerts.values())

    def _trim(self) -> None:
        while len(self._alerts) > self.max_alerts:
            items = list(self._alerts.items())
            victim = next((k for k, a in items if not a.active and a.acknowledged), None)
            if victim is None:
                victim = next((k for k, a in items if not a.active), items[0][0])
            del self._alerts[victim]
