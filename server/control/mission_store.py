"""Missions that survive the server: one SQLite row per mission in the data directory.

`MissionControl` saves a mission when it is created and whenever it changes (its snapshot as
the JSON `GET /api/missions` shows). At start-up `interrupt_unfinished` marks every mission a
previous server left pending or active as `interrupted`, with the reason, the time it was
found and the state it was in: a crash (kill -9, power cut) never leaves a mission that looks
as if it ran, let alone succeeded. The file uses SQLite's write-ahead log with
`synchronous=NORMAL`: a committed row survives the process being killed (a power cut may lose
the last commits, never corrupt the file).
"""

from __future__ import annotations

import json
import sqlite3
import threading
from pathlib import Path
from typing import Any

SCHEMA = """
CREATE TABLE IF NOT EXISTS missions (
    id TEXT PRIMARY KEY,
    seq INTEGER NOT NULL,
    run TEXT NOT NULL,
    state TEXT NOT NULL,
    body TEXT NOT NULL,
    updated_s REAL NOT NULL
);
CREATE INDEX IF NOT EXISTS missions_seq ON missions (seq);
"""
UNFINISHED = ("pending", "active")


KEEP_MISSIONS = 1000
"""Finished missions the database keeps by default (`Settings.missions_kept`)."""


def id_number(mission_id: str, prefix: str) -> int | None:
    """The number in an id like "m12" of `prefix` "m" (None for any other id)."""
    digits = mission_id.removeprefix(prefix)
    if digits == mission_id or not digits.isdigit():
        return None
    return int(digits)


class MissionStore:
    """The missions database (thread-safe: the LCM thread and the event loop both write).

    Args:
        path: The SQLite file (its folder is created).
        run: This server process's id (kept with each row): rows of any other are an earlier
            run's, a process that `--resume`d the same run folder included.
        keep: Finished missions kept, the newest (older rows are deleted as new ones end; a goal
            flood made 4 187 rows); unfinished ones are always kept.
    """

    def __init__(self, path: Path, run: str, keep: int = KEEP_MISSIONS) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path, self.run, self.keep = path, run, keep
        self._db = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
        self._lock = threading.Lock()
        with self._lock:
            self._db.execute("PRAGMA journal_mode=WAL")
            self._db.execute("PRAGMA synchronous=NORMAL")
            self._db.executescript(SCHEMA)

    def close(self) -> None:
        with self._lock:
            self._db.close()

    def save(self, body: dict[str, Any], now_s: float) -> None:
        """Insert or replace one mission (`body`: its public JSON, with `id` and `state`)."""
        text = json.dumps(body, allow_nan=False)
        with self._lock:
            # `seq`: the order rows were first saved in (missions and goals numbered apart)
            self._db.execute(
                "INSERT INTO missions (id, seq, run, state, body, updated_s) "
                "VALUES (?, (SELECT COALESCE(MAX(seq), 0) + 1 FROM missions), ?, ?, ?, ?) "
                "ON CONFLICT (id) DO UPDATE SET run = excluded.run, state = excluded.state, "
                "body = excluded.body, updated_s = excluded.updated_s",
                (body["id"], self.run, body["state"], text, now_s),
            )
            if body["state"] not in UNFINISHED:
                self._db.execute(
                    "DELETE FROM missions WHERE state NOT IN (?, ?) AND seq < ("
                    "SELECT MIN(seq) FROM (SELECT seq FROM missions WHERE state NOT IN (?, ?) "
                    "ORDER BY seq DESC LIMIT ?))",
                    (*UNFINISHED, *UNFINISHED, self.keep),
                )

    def interrupt_unfinished(self, now_s: float) -> list[str]:
        """Mark what an earlier run left pending or active as interrupted; their ids."""
        with self._lock:
            rows = self._db.execute(
                "SELECT body, run FROM missions WHERE state IN (?, ?) AND run != ?",
                (*UNFINISHED, self.run),
            ).fetchall()
        ids = []
        for text, run in rows:
            body = json.loads(text)
            was = body["state"]
            body["state"] = "interrupted"
            body["finished_s"] = now_s
            body["message"] = (
                f"interrupted: the server (run {run}) stopped while this mission was {was} "
                "(a crash, a kill or a power cut); it was not completed"
            )
            body["current"] = None
            self.save_as(body, run, now_s)
            ids.append(body["id"])
        return ids

    def save_as(self, body: dict[str, Any], run: str, now_s: float) -> None:
        """`save` keeping the run a row came from."""
        with self._lock:
            self._db.execute(
                "UPDATE missions SET state = ?, body = ?, updated_s = ? WHERE id = ? AND run = ?",
                (body["state"], json.dumps(body, allow_nan=False), now_s, body["id"], run),
            )

    def update_earlier(self, body: dict[str, Any], now_s: float) -> None:
        """Rewrite an earlier run's mission (cancelled or resumed after an interruption),
        keeping the run it came from."""
        with self._lock:
            self._db.execute(
                "UPDATE missions SET state = ?, body = ?, updated_s = ? WHERE id = ?",
                (body["state"], json.dumps(body, allow_nan=False), now_s, body["id"]),
            )

    def earlier(self, limit: int) -> list[dict[str, Any]]:
        """The last `limit` missions of earlier runs, oldest first."""
        with self._lock:
            rows = self._db.execute(
                "SELECT body FROM missions WHERE run != ? ORDER BY seq DESC LIMIT ?",
                (self.run, limit),
            ).fetchall()
        return [json.loads(text) for (text,) in reversed(rows)]

    def last_number(self, prefix: str = "m") -> int:
        """The largest number of the ids of `prefix` ever stored ("m": missions, "g": manual
        goals; new ids continue after it), 0 when none."""
        with self._lock:
            rows = self._db.execute(
                "SELECT id FROM missions WHERE substr(id, 1, ?) = ?", (len(prefix), prefix)
            ).fetchall()
        numbers = (id_number(mission_id, prefix) for (mission_id,) in rows)
        return max((n for n in numbers if n is not None), default=0)
