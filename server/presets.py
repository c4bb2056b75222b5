"""The nodes' named presets (the seed's choices beside today's defaults), for the dashboard.

Each of the planner, SLAM and guidance nodes takes `--preset NAME` (`server/planning/config.py`,
`server/slam/config.py`, `server/guidance/config.py`: `PRESETS`). `node_presets` lists them with
the settings each changes against "default"; `with_preset` gives a node's argv with another
preset (the supervisor restarts the node with it). Pure: no I/O.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from botlab.jsonable import to_jsonable

PRESET_FLAG = "--preset"
DEFAULT = "default"


@dataclass(frozen=True)
class PresetInfo:
    """One named preset of a node.

    Attributes:
        name: "default", "seed", ...
        changes: Setting (dotted path) → its value in this preset, where it differs from
            "default" (empty for "default").
    """

    name: str
    changes: dict[str, Any]


@dataclass(frozen=True)
class NodePresets:
    """A node's presets and the one its argv selects.

    Attributes:
        node: "planner", "slam" or "guidance".
        current: The preset in force ("default" without `--preset`).
        presets: Every preset the node knows.
    """

    node: str
    current: str
    presets: tuple[PresetInfo, ...]


def preset_tables() -> dict[str, Mapping[str, Any]]:
    """Node name → its `PRESETS` (imported here: the configs are plain dataclasses)."""
    from server.guidance.config import PRESETS as GUIDANCE
    from server.planning.config import PRESETS as PLANNER
    from server.slam.config import PRESETS as SLAM

    return {"planner": PLANNER, "slam": SLAM, "guidance": GUIDANCE}


def _flat(value: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(value, dict):
        out: dict[str, Any] = {}
        for key, item in value.items():
            out.update(_flat(item, f"{prefix}{key}."))
        return out
    return {prefix.rstrip("."): value}


def changes(preset: Any, default: Any) -> dict[str, Any]:
    """The settings of `preset` that differ from `default` (dotted paths, JSON values)."""
    mine, base = _flat(to_jsonable(preset)), _flat(to_jsonable(default))
    return {k: v for k, v in mine.items() if base.get(k) != v}


def current_preset(argv: Sequence[str]) -> str:
    """The preset an argv selects (the last `--preset NAME` / `--preset=NAME`)."""
    name = DEFAULT
    for i, arg in enumerate(argv):
        if arg == PRESET_FLAG and i + 1 < len(argv):
            name = argv[i + 1]
        elif arg.startswith(PRESET_FLAG + "="):
            name = arg.split("=", 1)[1]
    return name


def with_preset(argv: Sequence[str], preset: str) -> list[str]:
    """`argv` selecting `preset` instead of what it selected."""
    out: list[str] = []
    skip = False
    for i, arg in enumerate(argv):
        if skip:
            skip = False
            continue
        if arg == PRESET_FLAG and i + 1 < len(argv):
            skip = True
            continue
        if arg.startswith(PRESET_FLAG + "="):
            continue
        out.append(arg)
    return [*out, PRESET_FLAG, preset]


def node_presets(name: str, argv: Sequence[str], table: Mapping[str, Any]) -> NodePresets:
    """The presets of node `name` (its `PRESETS` table) and the one `argv` selects."""
    default = table[DEFAULT]
    infos = tuple(PresetInfo(key, changes(cfg, default)) for key, cfg in table.items())
    return NodePresets(name, current_preset(argv), infos)
