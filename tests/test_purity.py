"""Algorithms are pure: importing them never loads LCM or the web stack."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PURE_PACKAGES = (
    "bot",
    "server/slam",
    "server/planning",
    "server/guidance",
    "server/exploration",
    "server/eval",
    "server/workbench",
    "server/model",
)
PURE_MODULES = (
    *(
        f"botlab.recording.{name}"
        for name in ("eventlog", "index", "timeline", "pacing", "wire", "foxglove_convert", "merge")
    ),
    "botlab.alignment",
    "botlab.maptiles",
    "botlab.pose_timeline",
    "server.recording.replay_index",
)
ADAPTER_MODULES = {"node", "cli", "__main__"}
FORBIDDEN = ("lcm", "fastapi", "starlette", "uvicorn", "websockets", "viser", "matplotlib")


def pure_modules() -> list[str]:
    names = ["botlab.types", "botlab.messages", "botlab.codes", "botlab.jsonable", *PURE_MODULES]
    for package in PURE_PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            if path.stem in ADAPTER_MODULES or "worlds" in path.parts:
                continue
            module = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            names.append(module.removesuffix(".__init__"))
    return names


def test_pure_modules_load_no_adapters() -> None:
    modules = pure_modules()
    probe = (
        "import importlib, json, sys\n"
        f"for m in {modules!r}: importlib.import_module(m)\n"
        f"print(json.dumps(sorted(n for n in {FORBIDDEN!r} if n in sys.modules)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", probe], cwd=ROOT, capture_output=True, text=True, check=True
    )
    assert json.loads(out.stdout.strip().splitlines()[-1]) == []
