"""Plain data shared by the pure modules: poses, scans, grids. No LCM, no I/O.

Frames follow REP-103: x forward, y left, theta counter-clockwise; metres, radians, seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

FloatArray = npt.NDArray[np.float64]


def wrap_angle(theta_rad: float) -> float:
    """Wrap an angle to (-pi, pi]."""
    wrapped = math.remainder(theta_rad, math.tau)
    return math.pi if wrapped == -math.pi else wrapped


@dataclass(frozen=True)
class Pose2D:
    """A planar pose.

    Attributes:
        x: Forward / map x, m.
        y: Left / map y, m.
        theta: Heading, rad, CCW from x.
        t: Time stamp, s (sim or bot clock).
    """

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    t: float = 0.0

    def compose(self, other: Pose2D) -> Pose2D:
        """self ⊕ other: `other` expressed in this pose's frame, mapped to the parent frame."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(
            self.x + c * other.x - s * other.y,
            self.y + s * other.x + c * other.y,
            wrap_angle(self.theta + other.theta),
            other.t,
        )

    def inverse(self) -> Pose2D:
        """The pose p such that self ⊕ p is the identity."""
        c, s = math.cos(self.theta), math.sin(self.theta)
        return Pose2D(-c * self.x - s * self.y, s * self.x - c * self.y, -self.theta, self.t)

    def relative_to(self, base: Pose2D) -> Pose2D:
        """This pose in `base`'s frame: base⁻¹ ⊕ self."""
        return base.inverse().compose(self)


@dataclass(frozen=True)
class Twist2D:
    """Body velocity (`twist2D_t`).

    Attributes:
        vx: Forward speed, m/s.
        wz: Turn rate, rad/s, CCW.
        t: Time stamp, s.
        vy: Sideways speed, m/s, left positive (0 on a differential drive; an MBot Omni uses it).
    """

    vx: float = 0.0
    wz: float = 0.0
    t: float = 0.0
    vy: float = 0.0


@dataclass(frozen=True)
class LidarScan:
    """One LIDAR revolution in the MBot convention.

    Attributes:
        t: Time of the end of the revolution, s.
        ranges_m: (N,) ranges, m; 0 means no return.
        thetas_rad: (N,) beam angles in the robot frame, rad, CCW, 0 straight ahead.
        times_s: (N,) per-beam times, s.
        intensities: (N,) return strength.
    """

    t: float
    ranges_m: FloatArray
    thetas_rad: FloatArray
    times_s: FloatArray
    intensities: FloatArray = field(default_factory=lambda: np.zeros(0))

    def __len__(self) -> int:
        return int(self.ranges_m.shape[0])


@dataclass(frozen=True)
class OccupancyGrid:
    """An occupancy grid in the MBot log-odds convention.

    Attributes:
        cells: (height, width) int8, row-major with row 0 at origin_y; -127 free, +127 occupied,
            0 unknown.
        origin_x_m: World x of the corner of cell (0, 0), m.
        origin_y_m: World y of the corner of cell (0, 0), m.
        cell_size_m: Side of one cell, m.
        t: Time stamp, s.
    """

    cells: npt.NDArray[np.int8]
    origin_x_m: float
    origin_y_m: float
    cell_size_m: float
    t: float = 0.0

    @property
    def width(self) -> int:
        return int(self.cells.shape[1])

    @property
    def height(self) -> int:
        return int(self.cells.shape[0])

    def same_map(self, other: OccupancyGrid) -> bool:
        """The same cells in the same place and cell size (time stamps aside)."""
        frame = (self.origin_x_m, self.origin_y_m, self.cell_size_m)
        return (
            frame == (other.origin_x_m, other.origin_y_m, other.cell_size_m)
            and self.cells.shape == other.cells.shape
            and bool(np.array_equal(self.cells, other.cells))
        )
