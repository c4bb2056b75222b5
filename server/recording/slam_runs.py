"""SLAM re-run on a recording from the dashboard, with other parameters.

`start(recording, params)` runs `botlab slam run REC --lcm-out RUN.lcm --param NAME=VALUE ...`
as a child process (SLAM is CPU-heavy: the server's own threads stay responsive, and a run can
be killed), one at a time. When it succeeds the run is merged into the recording
(`botlab.recording.merge`: its SLAM_POSE and SLAM_MAP replace the recording's) as a new
recording `STEM.slam-N.lcm` beside it, with `STEM.slam-N.lcm.run.json` saying what it was run
on and with which parameters. That recording replays and seeks like any other (its SLAM_MAP
keyframes give a recording that had no map one) and is compared with the original
(`server.eval.compare`).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import logging
import shutil
import subprocess
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

from botlab.cli import command as botlab_command
from botlab.recording.catalog import scan_log, write_sidecar
from botlab.recording.merge import merge_logs
from server.core.errors import ServiceError
from server.recording.recordings import run_info_path
from server.slam.config import MAEBOT_NODE, SlamConfig

log = logging.getLogger(__name__)

RunState = Literal["running", "done", "failed"]
STDERR_TAIL_CHARS = 2000


class SlamRunError(ServiceError):
    """A run request that cannot be carried out; `status` is the HTTP answer."""


@dataclass
class SlamRun:
    """One SLAM re-run.

    Attributes:
        id: Its number (from 1, per server).
        recording: The recording it runs on.
        params: `SlamConfig` fields set (`NAME: VALUE` as text).
        state: "running", "done" or "failed".
        started_s: Wall time it started, s since the epoch.
        seconds: How long it ran, s (so far, while running).
        output: The recording it made (`STEM.slam-N.lcm`; null until done).
        message: What it printed (a failure's reason).
    """

    id: int
    recording: str
    params: dict[str, str]
    state: RunState = "running"
    started_s: float = field(default_factory=time.time)
    seconds: float = 0.0
    output: str | None = None
    message: str = ""


def parameters(base: SlamConfig = MAEBOT_NODE) -> list[dict[str, object]]:
    """Every `SlamConfig` field with its value for a recording of the bot (the run's base)."""
    return [
        {
            "name": f.name,
            "value": getattr(base, f.name),
            "type": type(getattr(base, f.name)).__name__,
        }
        for f in dataclasses.fields(base)
    ]


class SlamRunService:
    """Runs SLAM on recordings of one folder, one run at a time.

    Args:
        folder: The recordings folder.
        path_of: A recording's log file by name (raises for an unknown one).
        room_for: Raises when the folder cannot take `n` more bytes (its cap).
        on_done: Called after a run ends (the recordings list changed).
        command: The `botlab` command line to run (default: this Python's `botlab.cli`).
    """

    def __init__(
        self,
        folder: Path,
        path_of: Callable[[str], Path],
        *,
        room_for: Callable[[int], None],
        on_done: Callable[[SlamRun], None] = lambda run: None,
        command: list[str] | None = None,
    ) -> None:
        self.folder, self.path_of, self.room_for, self.on_done = folder, path_of, room_for, on_done
        self.command = command or botlab_command()
        self._lock = threading.Lock()
        self._runs: dict[int, SlamRun] = {}
        self._ids = itertools.count(1)
        self._process: subprocess.Popen[bytes] | None = None

    def start(self, recording: str, params: dict[str, str]) -> SlamRun:
        """Run SLAM on `recording` with `params`.

        Raises:
            SlamRunError: 422 for an unknown parameter or a bad value, 409 while a run is on,
                404 / 422 for an unknown recording, 507 when the folder has no room for the
                result.
        """
        source = self.path_of(recording)
        try:
            MAEBOT_NODE.with_overrides(params)
        except (ValueError, TypeError) as exc:
            raise SlamRunError(422, str(exc)) from None
        self.room_for(source.stat().st_size)
        with self._lock:
            if self._process is not None:
                raise SlamRunError(409, "a SLAM run is on: wait for it to end")
            run = SlamRun(next(self._ids), recording, dict(params))
            work = Path(tempfile.mkdtemp(prefix="botlab-slam-"))
            argv = [*self.command, "slam", "run", str(source), "--out", str(work / "out")]
            argv += ["--lcm-out", str(work / "run.lcm"), "--no-progress"]
            for name, value in params.items():
                argv += ["--param", f"{name}={value}"]
            self._process = subprocess.Popen(
                argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, start_new_session=True
            )
            self._runs[run.id] = run
            process = self._process
        threading.Thread(
            target=self._wait, args=(run, process, source, work), name="slam-run", daemon=True
        ).start()
        log.info("SLAM run %d on %s: %s", run.id, recording, " ".join(argv))
        return dataclasses.replace(run)

    def runs(self) -> list[SlamRun]:
        with self._lock:
            return [self._snapshot(r) for r in self._runs.values()]

    def get(self, run_id: int) -> SlamRun:
        """Raises SlamRunError 404 for an unknown id."""
        with self._lock:
            run = self._runs.get(run_id)
            if run is None:
                raise SlamRunError(404, f"no SLAM run {run_id}")
            return self._snapshot(run)

    def close(self) -> None:
        """Kill a run that is on (server shutdown)."""
        with self._lock:
            process = self._process
        if process is not None and process.poll() is None:
            process.kill()
            process.wait(timeout=10)

    def _snapshot(self, run: SlamRun) -> SlamRun:
        copy = dataclasses.replace(run)
        if run.state == "running":
            copy.seconds = round(time.time() - run.started_s, 1)
        return copy

    def _wait(
        self, run: SlamRun, process: subprocess.Popen[bytes], source: Path, work: Path
    ) -> None:
        out, err = process.communicate()
        try:
            if process.returncode != 0:
                tail = err.decode(errors="replace")[-STDERR_TAIL_CHARS:]
                raise SlamRunError(500, f"botlab slam run exited {process.returncode}: {tail}")
            output = self._merge(run, source, work / "run.lcm")
            self._finish(run, "done", out.decode(errors="replace").strip(), output)
        except (SlamRunError, OSError, ValueError) as exc:
            log.warning("SLAM run %d on %s failed: %s", run.id, run.recording, exc)
            self._finish(run, "failed", str(exc), None)
        finally:
            shutil.rmtree(work, ignore_errors=True)
        self.on_done(self._snapshot(run))

    def _finish(self, run: SlamRun, state: RunState, message: str, output: str | None) -> None:
        with self._lock:
            run.state, run.message, run.output = state, message, output
            run.seconds = round(time.time() - run.started_s, 1)
            self._process = None

    def _merge(self, run: SlamRun, source: Path, run_log: Path) -> str:
        """The recording with the run's SLAM; its name."""
        stem = source.name.removesuffix(".lcm")
        for n in itertools.count(1):
            target = source.with_name(f"{stem}.slam-{n}.lcm")
            if not target.exists() and not run_info_path(target).exists():
                break
        merge_logs(source, run_log, target)
        info = dataclasses.replace(scan_log(target), complete=True, stop_reason="slam run")
        write_sidecar(target, info)
        about = {"source": run.recording, "params": run.params, "run": run.id}
        run_info_path(target).write_text(json.dumps(about, indent=1) + "\n")
        return target.name
