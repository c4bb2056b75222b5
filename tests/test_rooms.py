"""Imports point down: the ground station's rooms in their order (docs/server.md, "Rooms").

Every module of server/, bot/, botlab/ and lcmtypes/ belongs to one room, and may import its own
room and the rooms of the layers below its own, never a room beside it or above it. Imports
inside functions and under `TYPE_CHECKING` count as well: a lazy import is still an arrow.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ALGORITHMS = ("slam", "planning", "guidance", "exploration", "eval", "workbench")
ENTRY_POINTS = (
    "app",
    "cli_serve",
    "cli_demo",
    "cli_node",
    "cli_convert",
    "cli_health",
    "gen_client",
    "lockstep",
)
LAYERS: tuple[tuple[str, ...], ...] = (
    ("entry points",),
    ("server.api",),
    ("server.recording", "server.procedures", "server.supervision"),
    ("server.control", "server.feed"),
    ("server.station",),
    ("server.wire",),
    ("server.model", "server.core"),
    ("algorithms",),
    ("bot",),
    ("botlab",),
    ("lcmtypes",),
)
"""Top to bottom. Each name is a room: a package, or one module at the server's root."""
ROOM_PACKAGES = {
    "entry points": tuple(f"server.{name}" for name in ENTRY_POINTS),
    "algorithms": tuple(f"server.{name}" for name in ALGORITHMS),
}
"""Rooms made of several modules or packages, which may import each other (`botlab demo` is
`botlab serve` with a fake bot; planning uses SLAM's grid)."""
MAX_ROOT_MODULES = 10


def module_name(path: Path) -> str:
    return ".".join(path.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")


def modules() -> dict[str, Path]:
    found = {}
    for top in ("server", "bot", "botlab", "lcmtypes"):
        for path in sorted((ROOT / top).rglob("*.py")):
            found[module_name(path)] = path
    return found


def room_of(module: str) -> str | None:
    """The room holding `module` (None: the `server` package itself, which holds nothing)."""
    for layer in LAYERS:
        for room in layer:
            for prefix in ROOM_PACKAGES.get(room, (room,)):
                if module == prefix or module.startswith(prefix + "."):
                    return room
    return None


def layer_of(room: str) -> int:
    return next(i for i, layer in enumerate(LAYERS) if room in layer)


def imported(path: Path, module: str) -> set[str]:
    """Every project module `path` imports (absolute or relative, anywhere in the file)."""
    package = module if path.name == "__init__.py" else module.rpartition(".")[0]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            names.add(base)
            names.update(f"{base}.{alias.name}" for alias in node.names)
    return {n for n in names if n.split(".")[0] in ("server", "bot", "botlab", "lcmtypes")}


def test_every_module_is_in_a_room() -> None:
    homeless = [m for m in modules() if m != "server" and room_of(m) is None]
    assert homeless == [], f"put these in a room (tests/test_rooms.py LAYERS): {homeless}"


def test_the_server_root_holds_only_entry_points() -> None:
    root = sorted(p.stem for p in (ROOT / "server").glob("*.py") if p.stem != "__init__")
    assert root == sorted(ENTRY_POINTS)
    assert len(root) <= MAX_ROOT_MODULES


def test_imports_point_down() -> None:
    found = modules()
    arrows = []
    for module, path in found.items():
        room = room_of(module)
        if room is None:
            continue
        for target in imported(path, module):
            if target not in found:
                continue  # a name imported from a module (`from server.x import Name`)
            target_room = room_of(target)
            if target_room is None or target_room == room:
                continue
            if layer_of(target_room) <= layer_of(room):
                arrows.append(f"{module} ({room}) -> {target} ({target_room})")
    assert arrows == [], "imports that do not point down:\n" + "\n".join(sorted(arrows))


def test_docs_map_every_room() -> None:
    """docs/server.md's map of the rooms names each room's folder."""
    text = (ROOT / "docs" / "server.md").read_text()
    rooms = [r for layer in LAYERS[1:7] for r in layer]
    missing = [r for r in rooms if not re.search(rf"`{r.split('.')[-1]}/`", text)]
    assert missing == []
