"""`bench/maze.py` loaded as a module for the autonomy tests (its runs are theirs)."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import ModuleType

ROOT = Path(__file__).resolve().parents[2]


def maze_bench() -> ModuleType:
    """bench/maze.py, loaded once per process."""
    name = "bench_maze"
    if name in sys.modules:
        return sys.modules[name]
    spec = importlib.util.spec_from_file_location(name, ROOT / "bench" / "maze.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def report(result: object) -> str:
    """A run's one-line summary and where its logs are."""
    return f"{result.line()}; logs in {result.logs}"  # type: ignore[attr-defined]
