"""The one place state becomes `/ws` frames (docs/ws-protocol.md) and REST JSON bodies.

Text frames are JSON strings; map frames are bytes: kind tag, uint32 LE header length, JSON
header, zlib-compressed cells of the carried rectangle (row 0 = lowest y).
"""

from __future__ import annotations

import json
import math
import struct
import zlib
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from botlab.types import LidarScan, Pose2D

PROTOCOL_VERSION = 1
MAP_TAG = 1
CSPACE_TAG = 2
MapLayer = Literal["map", "cspace"]
PoseSource = Literal["odometry", "slam", "truth"]
POSE_SOURCES: tuple[PoseSource, ...] = ("odometry", "slam", "truth")


@dataclass(frozen=True)
class Rect:
    """A rectangle of grid cells: columns x0 ... x0+w-1, rows y0 ... y0+h-1."""

    x0: int
    y0: int
    w: int
    h: int

    def union(self, other: Rect) -> Rect:
        """The smallest rectangle holding both."""
        x0, y0 = min(self.x0, other.x0), min(self.y0, other.y0)
        x1 = max(self.x0 + self.w, other.x0 + other.w)
        y1 = max(self.y0 + self.h, other.y0 + other.h)
        return Rect(x0, y0, x1 - x0, y1 - y0)


def dumps(obj: dict[str, Any]) -> str:
    """Compact JSON (NaN is not JSON: callers pass finite numbers)."""
    return json.dumps(obj, separators=(",", ":"), allow_nan=False)


def _f(value: float, digits: int = 4) -> float:
    v = float(value)
    return round(v, digits) if np.isfinite(v) else 0.0


def pose_dict(pose: Pose2D) -> dict[str, float]:
    """`{x, y, theta}` of a pose (m, rad)."""
    return {"x": _f(pose.x), "y": _f(pose.y), "theta": _f(pose.theta)}


def pose_frame(source: PoseSource, pose: Pose2D) -> str:
    return dumps({"type": "pose", "source": source, "t": _f(pose.t, 6), **pose_dict(pose)})


def trajectory_frame(source: PoseSource, points: list[tuple[float, float, float, float]]) -> str:
    pts = [[_f(t, 6), _f(x), _f(y), _f(th)] for t, x, y, th in points]
    return dumps({"type": "trajectory", "source": source, "points": pts})


def _rounded(values: npt.NDArray[np.float64], digits: int) -> list[float]:
    clean = np.where(np.isfinite(values), values, 0.0)
    out: list[float] = np.round(clean, digits).tolist()
    return out


def scan_frame(scan: LidarScan, pose: Pose2D | None) -> str:
    """`scan` frame; non-finite ranges are sent as 0 (no return)."""
    return dumps(
        {
            "type": "scan",
            "t": _f(scan.t, 6),
            "ranges": _rounded(scan.ranges_m, 3),
            "thetas": _rounded(scan.thetas_rad, 4),
            "pose": pose_dict(pose) if pose is not None else None,
        }
    )


def path_frame(t: float, poses: list[Pose2D]) -> str:
    pts = [[_f(p.x), _f(p.y), _f(p.theta)] for p in poses]
    return dumps({"type": "path", "t": _f(t, 6), "poses": pts})


def goal_frame(goal: Pose2D | None) -> str:
    return dumps({"type": "goal", "goal": pose_dict(goal) if goal is not None else None})


def wheels_frame(samples: list[tuple[float, ...]]) -> str:
    rows = [[_f(s[0], 6), *(_f(v) for v in s[1:])] for s in samples]
    return dumps({"type": "wheels", "samples": rows})


def finite(value: Any) -> Any:
    """`value` with every non-finite float (NaN, inf) replaced by None, recursively."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [finite(v) for v in value]
    return value


def json_frame(frame_type: str, /, **fields: Any) -> str:
    """Any other text frame: `{"type": frame_type, **fields}`, NaN / inf sent as null."""
    return dumps({"type": frame_type, **finite(fields)})


def map_frame(
    tag: int,
    layer: MapLayer,
    cells: npt.NDArray[np.int8] | npt.NDArray[np.uint8],
    *,
    full: bool,
    rect: Rect,
    t: float,
    origin_x_m: float,
    origin_y_m: float,
    cell_size_m: float,
    level: int = 1,
) -> bytes:
    """Binary map frame of `rect` of `cells` ((H, W), row 0 = lowest y)."""
    height, width = cells.shape
    block = np.ascontiguousarray(cells[rect.y0 : rect.y0 + rect.h, rect.x0 : rect.x0 + rect.w])
    header = {
        "type": layer,
        "full": full,
        "t": _f(t, 6),
        "width": int(width),
        "height": int(height),
        "origin_x": _f(origin_x_m, 6),
        "origin_y": _f(origin_y_m, 6),
        "cell_size": _f(cell_size_m, 6),
        "x0": rect.x0,
        "y0": rect.y0,
        "w": rect.w,
        "h": rect.h,
        "encoding": "zlib",
    }
    head = dumps(header).encode()
    return (
        bytes([tag]) + struct.pack("<I", len(head)) + head + zlib.compress(block.tobytes(), level)
    )


def parse_map_frame(data: bytes) -> tuple[dict[str, Any], bytes]:
    """Split a binary map frame into (header, decompressed cells); for clients and tests."""
    (length,) = struct.unpack("<I", data[1:5])
    header: dict[str, Any] = json.loads(data[5 : 5 + length].decode())
    header["tag"] = data[0]
    return header, zlib.decompress(data[5 + length :])
