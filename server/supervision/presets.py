"""The nodes' named presets (the seed's choices beside today's defaults), for the dashboard.

Each of the planner, SLAM and guidance nodes takes `--preset NAME` (`server/planning/config.py`,
`server/slam/config.py`, `server/guidance/config.py`: `PRESETS`). `node_presets` lists them with
the settings each changes against "default"; `with_preset` gives a process's argv with another
preset for one of its nodes (the supervisor restarts the process with it). A supervised process
may run several nodes (`botlab node planner --lcm-url U + guidance --lcm-url U`): each node's
options are its own part of the argv, between the `+`. Pure: no I/O.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from botlab.jsonable import to_jsonable
from botlab.nodes import NODE_JOIN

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
        process: The supervised process that runs it ("planner+guidance+explorer"): a change
            restarts all of its nodes.
        current: The preset in force ("default" without `--preset`).
        presets: Every preset the node knows.
    """

    node: str
    process: str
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


def node_part(argv: Sequence[str], node: str) -> tuple[int, int]:
    """The slice `[start, end)` of `argv` that holds `node`'s options: the whole argv for one
    node, else its part between the `+` (the first part starts after `node NAME`).

    Raises:
        KeyError: when no part runs `node`.
    """
    cuts = [i for i, arg in enumerate(argv) if arg == NODE_JOIN]
    if not cuts:
        return 0, len(argv)
    bounds = list(zip([-1, *cuts], [*cuts, len(argv)], strict=True))
    for k, (before, end) in enumerate(bounds):
        part = list(argv[before + 1 : end])
        if k == 0:  # python -m botlab.cli node NAME ...
            name = part[part.index("node") + 1] if "node" in part[:-1] else None
        else:
            name = part[0] if part else None
        if name == node:
            return before + 1, end
    raise KeyError(node)


def current_preset(argv: Sequence[str]) -> str:
    """The preset an argv (or a node's part of one) selects: the last `--preset NAME` or
    `--preset=NAME`."""
    name = DEFAULT
    for i, arg in enumerate(argv):
        if arg == PRESET_FLAG and i + 1 < len(argv):
            name = argv[i + 1]
        elif arg.startswith(PRESET_FLAG + "="):
            name = arg.split("=", 1)[1]
    return name


def _without_preset(part: Sequence[str]) -> list[str]:
    out: list[str] = []
    skip = False
    for i, arg in enumerate(part):
        if skip:
            skip = False
        elif arg == PRESET_FLAG and i + 1 < len(part):
            skip = True
        elif not arg.startswith(PRESET_FLAG + "="):
            out.append(arg)
    return out


def with_preset(argv: Sequence[str], preset: str, node: str | None = None) -> list[str]:
    """`argv` with `node`'s part (all of it when `node` is None) selecting `preset`."""
    start, end = (0, len(argv)) if node is None else node_part(argv, node)
    part = [*_without_preset(argv[start:end]), PRESET_FLAG, preset]
    return [*argv[:start], *part, *argv[end:]]


def node_presets(
    name: str, argv: Sequence[str], table: Mapping[str, Any], process: str | None = None
) -> NodePresets:
    """The presets of node `name` (its `PRESETS` table) and the one its part of `argv`
    selects; `process` names the supervised process (default: `name`)."""
    default = table[DEFAULT]
    infos = tuple(PresetInfo(key, changes(cfg, default)) for key, cfg in table.items())
    start, end = node_part(argv, name)
    return NodePresets(name, process or name, current_preset(argv[start:end]), infos)
