"""Log readers: BreezySLAM `.dat`, CARMEN text logs and LCM logs, all as one record stream.

Every reader gives `LogRecord`s (a scan, the wheel-odometry pose at the scan time, and the true
pose if the log has one) and a suggested `SlamConfig` for the sensor that made the log.
The LCM reader imports `lcm` only when called, so this module stays free of it.
"""

from __future__ import annotations

import gzip
import math
import struct
from collections.abc import Iterator
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Literal, TextIO

import numpy as np

from botlab.pose_timeline import PoseTimeline
from botlab.types import LidarScan, Pose2D, wrap_angle
from server.slam.config import BREEZYSLAM_DAT, SlamConfig

LogKind = Literal["dat", "carmen", "lcm"]

# BreezySLAM .dat layout and its MinesRover / URG-04LX model (see the datasets README).
DAT_TOKENS = 707
DAT_FIRST_RANGE = 24
DAT_BEAMS = 682
DAT_FOV_DEG = 240.0
DAT_MARGIN_BEAMS = 70
DAT_TICKS_PER_REV = 2000
DAT_WHEEL_RADIUS_M = 0.077
DAT_TRACK_M = 0.330
DAT_STEP_S = 0.1 / 1024
"""Time between two URG-04LX beams: 1024 steps per turn at 10 Hz."""

CARMEN_MAX_RANGE_M = 50.0
CARMEN_MAP_QUALITY = 90
"""CARMEN logs are often keyframe logs (a scan every metre or so): each scan is blended in
more strongly than BreezySLAM's 50/256 so that walls form from the few scans that see them."""


@dataclass(frozen=True)
class LogRecord:
    """One scan of a log with what was known at its time.

    Attributes:
        scan: The scan (ranges m, thetas rad, per-beam times s).
        odom: Wheel-odometry pose at scan.t (odometry frame), or None if the log has none.
        truth: True pose at scan.t if the log has ground truth, else None.
    """

    scan: LidarScan
    odom: Pose2D | None
    truth: Pose2D | None = None


@dataclass(frozen=True)
class SlamLog:
    """A log read into memory.

    Attributes:
        kind: Which format it came from.
        records: Scans in time order.
        config: SLAM parameters suited to its sensor (BreezySLAM defaults for the map and search).
        truth: Every true pose in the log (empty if it has none).
        dropped: Messages that did not decode (LCM logs), skipped.
        laser_poses: Poses carried by the laser messages of a CARMEN log that also has ODOM
            lines (never used as odometry; in "corrected" logs, the reference trajectory).
        repairs: What the reader repaired, and how often (e.g. scans restamped in line order
            when the log's clock cannot order them); empty for a sound log.
    """

    kind: LogKind
    records: list[LogRecord]
    config: SlamConfig
    truth: list[Pose2D]
    dropped: int = 0
    laser_poses: list[Pose2D] = field(default_factory=list)
    repairs: dict[str, int] = field(default_factory=dict)

    def __iter__(self) -> Iterator[LogRecord]:
        return iter(self.records)

    def __len__(self) -> int:
        return len(self.records)


class LogFormatError(ValueError):
    """A log that cannot be read, with the line that failed."""


def detect_kind(path: Path) -> LogKind:
    """Guess the format from the suffix (inside a `.gz`), then from the content."""
    suffix = path.suffix.lower()
    if suffix == ".gz":
        suffix = Path(path.stem).suffix.lower()
        if suffix not in (".dat", ".lcm", ".lcmlog"):
            return "carmen"
    if suffix == ".dat":
        return "dat"
    if suffix in (".lcm", ".lcmlog") or path.name.startswith("lcmlog"):
        return "lcm"
    if suffix in (".log", ".clf", ".carmen", ".txt"):
        return "carmen"
    with path.open("rb") as handle:
        head = handle.read(4)
    return "lcm" if head == b"\xed\xa1\xda\x01" else "carmen"


def read_log(path: str | Path, kind: LogKind | None = None) -> SlamLog:
    """Read a log of any supported format.

    Raises:
        LogFormatError: when the content does not match the format.
        FileNotFoundError: when the file is missing.
    """
    path = Path(path)
    kind = kind or detect_kind(path)
    if kind == "dat":
        return read_dat(path)
    if kind == "carmen":
        return read_carmen(path)
    return read_lcm_log(path)


# --- BreezySLAM .dat -------------------------------------------------------------------------


def dat_beam_angles() -> np.ndarray:
    """(682,) beam angles of the MinesLaser, rad: -120° + k·240°/681."""
    return np.radians(-DAT_FOV_DEG / 2 + np.arange(DAT_BEAMS) * DAT_FOV_DEG / (DAT_BEAMS - 1))


def read_dat(path: Path) -> SlamLog:
    """Read a BreezySLAM example log: one scan per line, odometry from cumulative wheel ticks.

    The 70 beams at each end of the fan are left out (BreezySLAM's detection margin); a 0 range
    (no return) is kept, and the returned config traces it as free space to 4 m.
    """
    angles = dat_beam_angles()
    keep = slice(DAT_MARGIN_BEAMS, DAT_BEAMS - DAT_MARGIN_BEAMS)
    offsets_s = (np.arange(DAT_BEAMS) - (DAT_BEAMS - 1)) * DAT_STEP_S
    records: list[LogRecord] = []
    odom = _DiffDrive(DAT_TICKS_PER_REV, DAT_WHEEL_RADIUS_M, DAT_TRACK_M)
    with _open_text(path) as handle:
        for number, line in enumerate(handle, start=1):
            tokens = line.split()
            if not tokens:
                continue
            if len(tokens) < DAT_FIRST_RANGE + DAT_BEAMS:
                raise LogFormatError(
                    f"{path}:{number}: {len(tokens)} tokens, expected {DAT_TOKENS}"
                )
            try:
                t_s = int(tokens[0]) / 1e6
                pose = odom.step(int(tokens[2]), int(tokens[3]), t_s)
                ranges = _dat_ranges_mm(tokens[DAT_FIRST_RANGE : DAT_FIRST_RANGE + DAT_BEAMS])
            except ValueError as exc:
                raise LogFormatError(f"{path}:{number}: {exc}") from exc
            scan = LidarScan(
                t=t_s,
                ranges_m=ranges[keep] / 1000.0,
                thetas_rad=angles[keep],
                times_s=np.asarray(t_s + offsets_s[keep], dtype=np.float64),
            )
            records.append(LogRecord(scan, pose))
    return SlamLog("dat", records, BREEZYSLAM_DAT, [])


def _dat_ranges_mm(tokens: list[str]) -> np.ndarray:
    """Ranges of a .dat line, mm: integers as BreezySLAM writes them (parsed as such, a third
    faster than as floats), else any numbers.

    Raises:
        ValueError: a token that is not a number.
    """
    try:
        return np.array(list(map(int, tokens)), dtype=np.float64)
    except ValueError:
        return np.array(tokens, dtype=np.float64)


class _DiffDrive:
    """Differential-drive odometry from cumulative wheel ticks (midpoint integration)."""

    def __init__(self, ticks_per_rev: int, wheel_radius_m: float, track_m: float) -> None:
        self.m_per_tick = 2 * math.pi * wheel_radius_m / ticks_per_rev
        self.track_m = track_m
        self.last: tuple[int, int] | None = None
        self.x = self.y = self.theta = 0.0

    def step(self, left: int, right: int, t_s: float) -> Pose2D:
        if self.last is not None:
            d_left = (left - self.last[0]) * self.m_per_tick
            d_right = (right - self.last[1]) * self.m_per_tick
            distance = (d_left + d_right) / 2
            d_theta = (d_right - d_left) / self.track_m
            mid = self.theta + d_theta / 2
            self.x += distance * math.cos(mid)
            self.y += distance * math.sin(mid)
            self.theta = math.remainder(self.theta + d_theta, math.tau)
        self.last = (left, right)
        return Pose2D(self.x, self.y, self.theta, t_s)


# --- CARMEN ----------------------------------------------------------------------------------

CARMEN_LASERS = ("FLASER", "ROBOTLASER1", "RAWLASER1")
CARMEN_ODOMETRY_RESTART_S = 1.0
"""An ODOM line stamped at t <= 0, or this much before the line before it, restarts the
odometry frame (a reset, a reboot or a pose written over the odometry) instead of moving."""


def carmen_fan(count: int) -> np.ndarray:
    """Beam angles of a FLASER message: a 180° fan centred ahead (1°, 0.5° … steps)."""
    if count <= 1:
        return np.zeros(count)
    step = math.pi / (count - 1) if (count - 1) % 180 == 0 else math.pi / count
    return -math.pi / 2 + np.arange(count) * step


def _open_text(path: Path) -> TextIO:
    """A text log, gzip-compressed or not."""
    with path.open("rb") as probe:
        compressed = probe.read(2) == b"\x1f\x8b"
    if compressed:
        return gzip.open(path, "rt", encoding="utf-8", errors="replace")
    return path.open(encoding="utf-8", errors="replace")


def _no_return_at_max(ranges: np.ndarray, max_range_m: float) -> np.ndarray:
    """Readings at or beyond the sensor's maximum are no-returns (range 0)."""
    return np.where(ranges >= max_range_m - 1e-6, 0.0, ranges)


def _carmen_laser(tokens: list[str]) -> tuple[LidarScan, Pose2D | None, Pose2D | None]:
    """A FLASER, ROBOTLASER1 or RAWLASER1 line → (scan, laser pose, robot odometry pose).

    RAWLASER1 carries no pose (both poses are None).
    """
    t_s = float(tokens[-3])
    values: list[float] = []
    if tokens[0] in ("ROBOTLASER1", "RAWLASER1"):
        start, _fov, resolution, max_range = (float(v) for v in tokens[2:6])
        count = int(tokens[8])
        ranges = np.array(tokens[9 : 9 + count], float)
        rest = 9 + count
        rest += 1 + int(tokens[rest])  # remissions
        if tokens[0] == "ROBOTLASER1":
            values = [float(v) for v in tokens[rest : rest + 6]]
        thetas = start + np.arange(count) * resolution
        ranges = _no_return_at_max(ranges, max_range)
    else:
        count = int(tokens[1])
        ranges = _no_return_at_max(np.array(tokens[2 : 2 + count], float), CARMEN_MAX_RANGE_M)
        values = [float(v) for v in tokens[2 + count : 8 + count]]
        thetas = carmen_fan(count)
    if ranges.shape[0] != count or (tokens[0] != "RAWLASER1" and len(values) < 6):
        raise ValueError("truncated laser message")
    scan = LidarScan(t_s, ranges, np.asarray(thetas, np.float64), np.full(count, t_s))
    if not values:
        return scan, None, None
    laser = Pose2D(values[0], values[1], values[2], t_s)
    robot = Pose2D(values[3], values[4], values[5], t_s)
    return scan, laser, robot


def carmen_odometry(lines: list[Pose2D]) -> list[Pose2D]:
    """ODOM poses in file order → one continuous odometry series in time order.

    A line stamped at t <= 0 or more than `CARMEN_ODOMETRY_RESTART_S` before the line before it
    restarts the odometry frame: its pose is the origin of a new segment, joined to the last
    pose of the previous one (no motion in between), and its stamp is not used. So a pose
    written over the odometry (corrected logs do this after every scan) never leaks into it.
    Within a segment, lines are sorted by time and a repeated stamp keeps its first line.
    """
    segments: list[list[Pose2D]] = []
    last_t = -math.inf
    for pose in lines:
        restart = pose.t <= 0.0 or pose.t < last_t - CARMEN_ODOMETRY_RESTART_S
        if restart or not segments:
            segments.append([Pose2D(pose.x, pose.y, pose.theta, max(last_t, pose.t))])
        else:
            segments[-1].append(pose)
        if not restart:
            last_t = pose.t
    series: list[Pose2D] = []
    joined: Pose2D | None = None  # the last line (in file order) of the previous segment
    for segment in segments:
        head = segment[0]
        to_series = (joined or head).compose(head.inverse())
        seen: set[float] = {head.t} if series else set()
        for pose in sorted(segment, key=lambda p: p.t):
            if pose.t in seen:
                continue
            seen.add(pose.t)
            series.append(replace(to_series.compose(pose), t=pose.t))
        joined = to_series.compose(segment[-1])
    series.sort(key=lambda p: p.t)
    return series


def interpolate_poses(series: list[Pose2D], times_s: np.ndarray) -> list[Pose2D]:
    """Poses of a time-sorted series at `times_s`: linear across any gap, held at the ends."""
    t = np.array([p.t for p in series])
    x = np.interp(times_s, t, [p.x for p in series])
    y = np.interp(times_s, t, [p.y for p in series])
    theta = np.interp(times_s, t, np.unwrap([p.theta for p in series]))
    return [
        Pose2D(float(a), float(b), wrap_angle(float(c)), float(s))
        for a, b, c, s in zip(x, y, theta, times_s, strict=True)
    ]


def carmen_odom_line(pose: Pose2D, *, decimals: int = 6, host: str = "botlab") -> str:
    """An ODOM line (velocities 0) for a pose (m, rad) at pose.t (s)."""
    p = f"{pose.x:.{decimals}f} {pose.y:.{decimals}f} {pose.theta:.{decimals}f}"
    return f"ODOM {p} 0 0 0 {pose.t:.6f} {host} {pose.t:.6f}"


def carmen_flaser_line(
    ranges_m: np.ndarray, pose: Pose2D, *, decimals: int = 6, host: str = "botlab"
) -> str:
    """A FLASER line: ranges over the 180° fan (`carmen_fan`), laser and robot pose both
    `pose` (m, rad), at pose.t (s)."""
    p = f"{pose.x:.{decimals}f} {pose.y:.{decimals}f} {pose.theta:.{decimals}f}"
    text = " ".join(f"{r:.3f}" for r in ranges_m)
    return f"FLASER {len(ranges_m)} {text} {p} {p} {pose.t:.6f} {host} {pose.t:.6f}"


CARMEN_LINE_ORDER_PERIOD_S = 1.0
"""Scan times given to a log read in line order (its own stamps cannot order anything), s."""
CARMEN_REPEAT_TOLERANCE = 1e-4
"""An ODOM line within this (m and rad) of the laser pose just before it repeats that pose."""
CARMEN_LINE_ORDER_SHARE = 0.05
"""A log with more than this share of laser stamps that cannot order the scans is read in line
order; with fewer (a line or two out of place) its scans are sorted by time as usual."""
CARMEN_MIN_ODOMETRY_SHARE = 0.5
"""A log read in line order has usable odometry only if at least this share of the gaps
between scans hold an ODOM line that is not a repeat of a laser pose."""


@dataclass(frozen=True)
class _CarmenLine:
    """One ODOM or laser line, in file order."""

    scan: LidarScan | None
    pose: Pose2D | None  # ODOM: its pose; laser: the robot pose it carries
    laser: Pose2D | None = None


def read_carmen(path: Path) -> SlamLog:
    """Read a CARMEN log (FLASER, ROBOTLASER1, RAWLASER1 and ODOM lines; others skipped).

    Odometry comes from the ODOM lines alone when the log has any (`carmen_odometry`,
    interpolated to each scan's time); the poses in the laser messages then become the log's
    `laser_poses` (in corrected logs, the reference trajectory) and are never used as odometry.
    A log without ODOM lines takes its odometry from the laser messages (CARMEN's own rule).
    The lidar's forward offset is `robot_frontlaser_offset` if the log sets it, else the median
    of laser pose relative to robot pose.

    A log in which more than `CARMEN_LINE_ORDER_SHARE` of the laser stamps cannot order the
    scans (equal, zero, negative or going backwards) is read in line order instead
    (`_carmen_line_order`); a few are sorted by time. The repairs are counted in
    `SlamLog.repairs`.
    """
    lines: list[_CarmenLine] = []
    offsets: list[float] = []
    param_offset: float | None = None
    with _open_text(path) as handle:
        for number, line in enumerate(handle, start=1):
            tokens = line.split()
            if not tokens:
                continue
            try:
                if tokens[0] == "ODOM":
                    x, y, theta = (float(v) for v in tokens[1:4])
                    odom = Pose2D(x, y, theta, float(tokens[-3]))
                    lines.append(_CarmenLine(None, odom))
                elif tokens[0] == "PARAM" and tokens[1] == "robot_frontlaser_offset":
                    param_offset = float(tokens[2])
                elif tokens[0] in CARMEN_LASERS:
                    scan, laser, robot = _carmen_laser(tokens)
                    lines.append(_CarmenLine(scan, robot, laser))
                    if laser is not None and robot is not None:
                        offsets.append(laser.relative_to(robot).x)
            except (ValueError, IndexError) as exc:
                raise LogFormatError(f"{path}:{number}: bad {tokens[0]} line: {exc}") from exc
            last = lines[-1].pose if lines and lines[-1].scan is None else None
            if last is not None and not math.isfinite(last.t + last.x + last.y + last.theta):
                raise LogFormatError(f"{path}:{number}: ODOM line with a non-finite value")
    laser_times = [line.scan.t for line in lines if line.scan is not None]
    broken = _unordered_stamps(laser_times)
    if broken > CARMEN_LINE_ORDER_SHARE * len(laser_times):
        records, laser_poses, repairs = _carmen_line_order(lines)
        repairs = {"unordered_scan_stamps": broken, **repairs}
    else:
        records, laser_poses = _carmen_by_time(lines)
        repairs = {"scan_stamps_out_of_order_sorted": broken} if broken else {}
    if param_offset is not None:
        offset = param_offset
    else:
        offset = float(np.clip(np.median(offsets), 0.0, 1.0)) if offsets else 0.0
    config = replace(
        SlamConfig(),
        laser_offset_x_m=offset,
        max_range_m=CARMEN_MAX_RANGE_M,
        scan_period_s=0.2,
        deskew=False,
        map_quality=CARMEN_MAP_QUALITY,
    )
    return SlamLog("carmen", records, config, [], laser_poses=laser_poses, repairs=repairs)


def _unordered_stamps(times: list[float]) -> int:
    """How many laser stamps cannot order the scans: not finite, at or below 0, or not after
    the one before (0 for a clock that can be trusted)."""
    bad = 0
    last = -math.inf
    for t in times:
        if not math.isfinite(t) or t <= 0.0 or t <= last:
            bad += 1
        last = max(last, t) if math.isfinite(t) else last
    return bad


def _carmen_by_time(lines: list[_CarmenLine]) -> tuple[list[LogRecord], list[Pose2D]]:
    """Records of a log whose stamps order its events: scans sorted by time, odometry from
    the ODOM lines (`carmen_odometry`) interpolated to each scan's time."""
    scans = [(line.scan, line.pose) for line in lines if line.scan is not None]
    odom_lines = [line.pose for line in lines if line.scan is None and line.pose is not None]
    scans.sort(key=lambda pair: pair[0].t)
    laser_poses = [robot for _, robot in scans if robot is not None]
    if odom_lines:
        times = np.array([scan.t for scan, _ in scans])
        series = carmen_odometry(odom_lines)
        odometry: list[Pose2D | None] = list(interpolate_poses(series, times)) if scans else []
    else:
        odometry = [robot for _, robot in scans]
        laser_poses = []
    records = [LogRecord(scan, odom) for (scan, _), odom in zip(scans, odometry, strict=True)]
    return records, laser_poses


def _repeats(a: Pose2D, b: Pose2D) -> bool:
    tol = CARMEN_REPEAT_TOLERANCE
    return (
        abs(a.x - b.x) <= tol
        and abs(a.y - b.y) <= tol
        and abs(math.remainder(a.theta - b.theta, math.tau)) <= tol
    )


def _carmen_line_order(
    lines: list[_CarmenLine],
) -> tuple[list[LogRecord], list[Pose2D], dict[str, int]]:
    """Records of a log whose stamps cannot order its events, in the order of its lines.

    Each scan is stamped k x `CARMEN_LINE_ORDER_PERIOD_S` (k its place in the file) and paired
    with the odometry of the ODOM lines before it. The odometry is rebuilt from increments: an
    ODOM line that repeats the pose of the laser line just before it (a corrected pose written
    over the odometry) restarts the chain without moving; every other ODOM line moves it by
    its increment from the ODOM line before. A log in which fewer than
    `CARMEN_MIN_ODOMETRY_SHARE` of the gaps between scans hold such an increment has no usable
    odometry: its records carry none (the SLAM predicts with its motion model).

    Returns:
        The records, the laser poses (the reference of corrected logs; empty when the log has
        no ODOM lines, as in `_carmen_by_time`) and the repairs counted.
    """
    has_odom = any(line.scan is None for line in lines)
    raw = Pose2D()
    anchor: Pose2D | None = None
    previous_laser: Pose2D | None = None
    moved_since_scan = False
    scans: list[tuple[LidarScan, Pose2D | None, bool]] = []
    repeats = 0
    for line in lines:
        if line.scan is None:
            assert line.pose is not None
            pose = line.pose
            if previous_laser is not None and _repeats(pose, previous_laser):
                repeats += 1
            elif anchor is not None:
                raw = raw.compose(pose.relative_to(anchor))
                moved_since_scan = True
            else:
                moved_since_scan = True
            anchor = pose
            previous_laser = None
            continue
        t_s = len(scans) * CARMEN_LINE_ORDER_PERIOD_S
        scan = line.scan
        stamped = LidarScan(t_s, scan.ranges_m, scan.thetas_rad, np.full(scan.ranges_m.shape, t_s))
        robot = line.pose
        source = raw if has_odom else robot
        odom = None if source is None else Pose2D(source.x, source.y, source.theta, t_s)
        scans.append((stamped, odom, moved_since_scan))
        moved_since_scan = False
        previous_laser = robot
    gaps = max(1, len(scans) - 1)
    with_odometry = sum(1 for _, _, moved in scans[1:] if moved)
    usable = not has_odom or with_odometry >= CARMEN_MIN_ODOMETRY_SHARE * gaps
    repairs = {"scans_restamped_in_line_order": len(scans)}
    if has_odom:
        repairs["odometry_lines_repeating_a_scan_pose"] = repeats
        repairs["scan_gaps_without_odometry"] = gaps - with_odometry if scans else 0
    records: list[LogRecord] = []
    for scan, odom, _ in scans:
        records.append(LogRecord(scan, odom if usable else None))
    if not usable:
        repairs["scans_without_usable_odometry"] = len(scans)
    laser_poses: list[Pose2D] = []
    if has_odom:
        for (scan, _, _), line in zip(
            scans, (line for line in lines if line.scan is not None), strict=True
        ):
            if line.pose is not None:
                laser_poses.append(Pose2D(line.pose.x, line.pose.y, line.pose.theta, scan.t))
    return records, laser_poses, repairs


def without_odometry(log: SlamLog) -> SlamLog:
    """The same log with its odometry removed (every record's `odom` None; scans, truth and
    laser poses kept): to try the odometry-free front end on a log that has odometry."""
    records = [replace(r, odom=None) for r in log.records]
    return replace(log, records=records)


# --- LCM logs (lcm-logger) -------------------------------------------------------------------


def read_lcm_log(
    path: Path,
    *,
    lidar_channel: str = "LIDAR",
    odometry_channel: str = "MBOT_ODOMETRY",
    truth_channel: str = "TRUE_POSE",
) -> SlamLog:
    """Read an `lcm-logger` log of the bot: LIDAR scans, MBOT_ODOMETRY and TRUE_POSE.

    Odometry and truth are interpolated to each scan's time. Events that do not decode are
    skipped and counted in `SlamLog.dropped`.
    """
    import lcm

    from botlab.codec import pose_from_lcm, scan_from_lcm
    from lcmtypes import lidar_t, pose2D_t
    from server.slam.config import MAEBOT_NODE

    scans: list[LidarScan] = []
    odometry = PoseTimeline(max_gap_s=1.0, max_extrapolation_s=0.2)
    truth = PoseTimeline(max_gap_s=1.0, max_extrapolation_s=0.2)
    log = lcm.EventLog(str(path), "r")
    dropped = 0
    try:
        for event in log:
            try:
                if event.channel == lidar_channel:
                    scans.append(scan_from_lcm(lidar_t.decode(event.data)))
                elif event.channel == odometry_channel:
                    odometry.append(pose_from_lcm(pose2D_t.decode(event.data)))
                elif event.channel == truth_channel:
                    truth.append(pose_from_lcm(pose2D_t.decode(event.data)))
            except (ValueError, struct.error):
                dropped += 1
    finally:
        log.close()
    scans.sort(key=lambda s: s.t)
    records = [LogRecord(s, odometry.at(s.t), truth.at(s.t)) for s in scans]
    return SlamLog("lcm", records, MAEBOT_NODE, truth.poses(), dropped)
