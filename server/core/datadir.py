"""The data directory: what the ground station keeps across runs (`Settings.data_dir`).

    DATA_DIR/
      missions.sqlite          every mission, across runs (server.control.mission_store)
      runs/RUN/slam.ckpt.npz   the SLAM checkpoint of one server run (server.slam.checkpoint)
      maps/NAME/map.yaml       saved maps (ROS map_server: map.yaml, map.pgm, map.png)

A server run gets a fresh `runs/RUN/` (its SLAM starts a blank map) unless `--resume` picks the
latest run that has a checkpoint. A SLAM node the supervisor restarts within the run resumes
its run's checkpoint.
"""

from __future__ import annotations

import os
import re
import time
from dataclasses import dataclass
from pathlib import Path

CHECKPOINT_NAME = "slam.ckpt.npz"
MAP_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\-]{0,63}$")
"""Names of saved maps: letters, digits, `_ . -`, at most 64, no leading dot (so a name is
never a path)."""


class MapNameError(ValueError):
    """A map name that is not allowed (the reason is the message)."""


@dataclass(frozen=True)
class DataDir:
    """The layout above, rooted at `root`."""

    root: Path

    @property
    def runs(self) -> Path:
        return self.root / "runs"

    @property
    def maps(self) -> Path:
        return self.root / "maps"

    @property
    def missions_db(self) -> Path:
        return self.root / "missions.sqlite"

    def new_run(self, now_s: float | None = None) -> Path:
        """A fresh run folder, named by the local time and the process id (and a count when
        the same process starts two runs within a second: a run's missions are told apart
        from earlier runs' by its name)."""
        stamp = time.strftime("%Y%m%d-%H%M%S", time.localtime(now_s))
        self.runs.mkdir(parents=True, exist_ok=True)
        base = f"{stamp}-{os.getpid()}"
        for n in range(1000):
            run = self.runs / (base if n == 0 else f"{base}.{n}")
            try:
                run.mkdir()
            except FileExistsError:
                continue
            return run
        raise RuntimeError(f"no free run folder in {self.runs} for {base}")

    def latest_run(self) -> Path | None:
        """The run whose checkpoint is newest (None: no run has one)."""
        if not self.runs.is_dir():
            return None
        checkpoints = [p for p in self.runs.glob(f"*/{CHECKPOINT_NAME}") if p.is_file()]
        if not checkpoints:
            return None
        return max(checkpoints, key=lambda p: p.stat().st_mtime).parent

    def map_dir(self, name: str) -> Path:
        """The folder of the saved map `name` (MapNameError for a bad name)."""
        if not MAP_NAME.fullmatch(name):
            raise MapNameError(
                f"map name {name!r}: letters, digits, '_', '.', '-', at most 64, no leading dot"
            )
        return self.maps / name

    def map_yaml(self, name: str) -> Path:
        return self.map_dir(name) / "map.yaml"

    def saved_maps(self) -> list[str]:
        """Names of the saved maps, sorted."""
        if not self.maps.is_dir():
            return []
        return sorted(p.parent.name for p in self.maps.glob("*/map.yaml"))
