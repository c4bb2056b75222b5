"""The fake bot's state that outlives its process: where it truly is, what its odometry says, its
clock; so a `botlab demo --resume` (or a supervisor restart of the `bot` node) finds the robot
where it was, as a real robot is, rather than teleported to the world's start while SLAM resumes
its old pose (issue 19.4: SLAM at 3.75, 1.00 against a true 0.23, 0.23, and the next mission
failed).

The file is JSON, written atomically (a temporary file in the same folder, fsync, rename, fsync
of the folder): a kill -9 at any moment leaves the previous state or the new one, never a torn
file. `read` refuses (SavedPoseError, with the reason) a file of another world, a non-finite
value, or a true pose inside a wall or off the map: the sim then starts at the world's start.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from bot.world import World
from botlab.atomic import write_atomically
from botlab.types import Pose2D

FORMAT = "botlab-sim-pose/1"
SAVE_PERIOD_S = 0.5
"""Sim time between two saves, s (the robot drives at most ~0.25 m meanwhile)."""


class SavedPoseError(ValueError):
    """A saved sim state that cannot be resumed (the message says why)."""


@dataclass(frozen=True)
class SavedPose:
    """The fake bot's state at one instant.

    Attributes:
        world: The world's name (`World.name`) the poses are in.
        t_s: Sim time, s.
        truth: The true pose (world frame; TRUE_POSE).
        odometry: The on-board odometry's pose (MBOT_ODOMETRY).
    """

    world: str
    t_s: float
    truth: Pose2D
    odometry: Pose2D


def _pose_json(pose: Pose2D) -> dict[str, float]:
    return {"x": pose.x, "y": pose.y, "theta": pose.theta}


def write(path: Path, saved: SavedPose) -> None:
    """Replace `path` with `saved`, atomically."""
    body = {
        "format": FORMAT,
        "world": saved.world,
        "t_s": saved.t_s,
        "truth": _pose_json(saved.truth),
        "odometry": _pose_json(saved.odometry),
    }
    text = json.dumps(body, allow_nan=False)
    write_atomically(path, lambda f: f.write(text.encode("utf-8")))


def _pose(value: object, what: str, t_s: float) -> Pose2D:
    if not isinstance(value, dict):
        raise SavedPoseError(f"{what} is not an object")
    try:
        x, y, theta = (float(value[k]) for k in ("x", "y", "theta"))
    except (KeyError, TypeError, ValueError):
        raise SavedPoseError(f"{what} needs numbers x, y and theta") from None
    if not all(math.isfinite(v) for v in (x, y, theta)):
        raise SavedPoseError(f"{what} is not finite: {x}, {y}, {theta}")
    return Pose2D(x, y, theta, t_s)


def read(path: Path, world: World) -> SavedPose:
    """The state saved at `path` for `world`.

    Raises:
        FileNotFoundError: There is none.
        SavedPoseError: It cannot be resumed in `world` (another world, not finite, torn,
            the true pose in a wall or off the map).
    """
    try:
        body = json.loads(path.read_text("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise SavedPoseError(f"{path} is not JSON: {exc}") from None
    if not isinstance(body, dict) or body.get("format") != FORMAT:
        raise SavedPoseError(f"{path} is not a {FORMAT} file")
    if body.get("world") != world.name:
        raise SavedPoseError(f"saved in world {body.get('world')!r}, not {world.name!r}")
    t_s = body.get("t_s")
    if isinstance(t_s, bool) or not isinstance(t_s, int | float) or not math.isfinite(t_s):
        raise SavedPoseError(f"sim time {t_s!r} is not a finite number")
    truth = _pose(body.get("truth"), "the true pose", float(t_s))
    odometry = _pose(body.get("odometry"), "the odometry pose", float(t_s))
    if world.is_occupied_xy(truth.x, truth.y):
        raise SavedPoseError(
            f"the true pose ({truth.x:.2f}, {truth.y:.2f}) is in a wall or off the map"
        )
    return SavedPose(world.name, float(t_s), truth, odometry)
