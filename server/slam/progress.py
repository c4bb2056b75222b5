"""A small text progress bar for the command line (written to a stream, usually stderr)."""

from __future__ import annotations

from typing import TextIO


class ProgressBar:
    """`[#####.....]  50%  320/641  812/s`, redrawn in place at most every `every` steps.

    Args:
        total: Number of steps.
        stream: Where to draw (a terminal, usually stderr).
        width: Bar width, characters.
        label: Text before the bar.
    """

    def __init__(self, total: int, stream: TextIO, *, width: int = 30, label: str = "") -> None:
        self.total = max(total, 1)
        self.stream = stream
        self.width = width
        self.label = label
        self.done = 0
        self.every = max(1, self.total // 100)

    def update(self, done: int, rate_per_s: float | None = None) -> None:
        """Set the number of finished steps (redraws now and then, and at the end)."""
        self.done = done
        if done % self.every and done < self.total:
            return
        filled = int(self.width * min(done, self.total) / self.total)
        bar = "#" * filled + "." * (self.width - filled)
        rate = f"  {rate_per_s:.0f}/s" if rate_per_s is not None else ""
        percent = 100 * min(done, self.total) // self.total
        self.stream.write(f"\r{self.label}[{bar}] {percent:3d}%  {done}/{self.total}{rate}")
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()
