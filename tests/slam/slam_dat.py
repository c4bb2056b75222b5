"""Write a small BreezySLAM-format .dat log of a robot driving in the synthetic room."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from slam_synthetic import ROOM_SEGMENTS, cast

from server.slam.logs import dat_beam_angles

M_PER_TICK = 2 * math.pi * 0.077 / 2000
LASER_OFFSET_M = 0.145


def write_room_dat(path: Path, *, scans: int = 10, speed_m_s: float = 0.2) -> Path:
    """Straight drive along x from (-1, 0) at 10 Hz, ranges in mm, 0 where nothing is hit."""
    angles = dat_beam_angles()
    lines = []
    for k in range(scans):
        t = 0.1 * k
        x = -1.0 + speed_m_s * t
        ticks = round(speed_m_s * t / M_PER_TICK)
        n = angles.size
        ranges = cast(ROOM_SEGMENTS, np.full(n, x + LASER_OFFSET_M), np.zeros(n), angles, 4.0)
        mm = [str(round(r * 1000)) for r in ranges]
        aux = ["0"] * 20
        lines.append(
            " ".join([str(1_000_000 + round(t * 1e6)), "0", str(ticks), str(ticks), *aux, *mm, "0"])
        )
    path.write_text("\n".join(lines) + "\n")
    return path
