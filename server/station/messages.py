"""What the message inspector shows: the last decoded messages of every channel the intake
hears, as the codec's dataclasses, with their wall time (a short history per channel, for the
plot of one field over time).

A field is named by its path in the message's JSON form (`botlab.jsonable.to_jsonable`):
`pose.x`, `ranges_m.3`, `measured_m_s.0`. Units come from the field's name (`range_m`,
`theta_rad`, `utime_us`, ...) and, for the LCM names that cannot carry them (`x`, `y`,
`theta`, `vx`, `wz`), from the project's conventions (metres, radians, REP-103).
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

from botlab.jsonable import to_jsonable

HISTORY = 300
"""Messages kept per channel (the plot's window: 6 s of a 50 Hz channel, 36 s of the LIDAR)."""

_SUFFIX_UNITS = (
    ("_m_s2", "m/s²"),
    ("_rad_s", "rad/s"),
    ("_m_s", "m/s"),
    ("_m2", "m²"),
    ("_mm", "mm"),
    ("_deg", "°"),
    ("_rad", "rad"),
    ("_us", "µs"),
    ("_ms", "ms"),
    ("_hz", "Hz"),
    ("_m", "m"),
    ("_s", "s"),
)
_NAME_UNITS = {
    "x": "m",
    "y": "m",
    "theta": "rad",
    "vx": "m/s",
    "vy": "m/s",
    "wz": "rad/s",
    "t": "s",
    "utime": "µs",
    "ranges_m": "m",
    "thetas_rad": "rad",
}


def unit_of(name: str) -> str:
    """The unit a field's name says ("" when it says none)."""
    key = name.lower()
    if key in _NAME_UNITS:
        return _NAME_UNITS[key]
    for suffix, unit in _SUFFIX_UNITS:
        if key.endswith(suffix):
            return unit
    return ""


def field_value(tree: Any, path: str) -> float | None:
    """The number at `path` ("pose.x", "ranges_m.3") of a JSON tree (None: no such number)."""
    node = tree
    for part in path.split(".") if path else []:
        if isinstance(node, dict) and part in node:
            node = node[part]
        elif isinstance(node, list) and part.isdigit() and int(part) < len(node):
            node = node[int(part)]
        else:
            return None
    if isinstance(node, bool) or not isinstance(node, int | float):
        return None
    value = float(node)
    return value if math.isfinite(value) else None


def units_tree(tree: Any, name: str = "") -> Any:
    """The unit of every leaf of a JSON tree, by its field's name (lists: their name's)."""
    if isinstance(tree, dict):
        return {k: units_tree(v, k) for k, v in tree.items()}
    if isinstance(tree, list):
        return unit_of(name)
    return unit_of(name)


@dataclass
class MessageLog:
    """The last `history` decoded messages of each channel, with their wall time (s)."""

    history: int = HISTORY
    _messages: dict[str, deque[tuple[float, Any]]] = field(default_factory=dict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def record(self, channel: str, message: Any, now_s: float | None = None) -> None:
        t = time.time() if now_s is None else now_s
        with self._lock:
            kept = self._messages.get(channel)
            if kept is None:
                kept = self._messages[channel] = deque(maxlen=self.history)
            kept.append((t, message))

    def channels(self) -> list[str]:
        with self._lock:
            return sorted(self._messages)

    def latest(self, channel: str) -> tuple[float, Any] | None:
        with self._lock:
            kept = self._messages.get(channel)
            return kept[-1] if kept else None

    def count(self, channel: str) -> int:
        with self._lock:
            kept = self._messages.get(channel)
            return len(kept) if kept else 0

    def series(self, channel: str, path: str) -> list[tuple[float, float]]:
        """(wall time s, value) of `path` in each kept message of `channel` that has it."""
        with self._lock:
            kept = list(self._messages.get(channel, ()))
        out = []
        for t, message in kept:
            value = field_value(to_jsonable(message), path)
            if value is not None:
                out.append((t, value))
        return out
