"""The server's SLAM trace re-expressed from SLAM's optimised keyframe poses (SLAM_TRAJECTORY).

When graph SLAM closes a loop it optimises its pose graph, and its SLAM_POSE jumps; the poses
the server kept until then (the trace) are still the first estimates. SLAM then sends
SLAM_TRAJECTORY: every keyframe's optimised pose, stamped with its scan's time. The corrected
trace is built from it:

- every keyframe of this run (stamped at or after the trace's first point) at its optimised
  pose;
- every kept trace point between them moved by the correction of the latest keyframe at or
  before it: `C_k = new_k ⊕ old_k⁻¹`, where `old_k` is the trace's pose at the keyframe's time
  (interpolated between the kept points around it). SLAM published those poses as the keyframe's
  pose of the time composed with the front end's motion since, so `C_k ⊕ p` is the pose the
  optimised graph gives them. The points after the last keyframe (the tail, up to the current
  pose) move with the last keyframe's correction, so the trace joins the current pose without a
  jump back; points before the first keyframe move with the first one's.

A path that cannot belong to this trace is refused (`TraceCorrectionError`): empty, non-finite,
out of order, stamped after the latest SLAM pose (a run whose clock restarted), or entirely
before the trace (a run from before a reset: the server cleared the trace since). A trace
whose times went backwards (SLAM's clock restarted) is corrected from its last monotonic part;
the older points belong to another run and are left out.

Pure: arrays in, arrays out; no LCM, no clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from botlab.types import FloatArray

SAME_TIME_S = 0.5e-6
"""Stamps this close are the same scan (LCM stamps are whole microseconds)."""
AHEAD_TOLERANCE_S = 1.0
"""A keyframe may be stamped this much after the latest SLAM pose received (that pose's
message lost or still in flight); later, the path is from another run."""


class TraceCorrectionError(ValueError):
    """A SLAM_TRAJECTORY that cannot correct the trace (the message is dropped and counted)."""


@dataclass(frozen=True)
class CorrectedTrace:
    """The trace after a correction.

    Attributes:
        points: (N, 4) rows (t s, x m, y m, theta rad), oldest first, at most `max_points`.
        keyframes: Keyframes of the path used (those of this run).
        moved_m: The largest distance a kept trace point moved, m.
    """

    points: FloatArray
    keyframes: int
    moved_m: float


def correct_trace(
    trace: FloatArray,
    keyframes: FloatArray,
    *,
    latest_t_s: float | None = None,
    max_points: int = 20_000,
    ahead_tolerance_s: float = AHEAD_TOLERANCE_S,
) -> CorrectedTrace:
    """The trace re-expressed from the optimised keyframe poses (see the module docstring).

    Args:
        trace: (N, 4) kept points (t s, x m, y m, theta rad) in the order received.
        keyframes: (M, 4) keyframe poses (t s, x m, y m, theta rad), oldest first.
        latest_t_s: Time of the latest SLAM pose received, s (None: the trace's last point).
        max_points: Most points kept (the newest).
        ahead_tolerance_s: How much later than the latest SLAM pose a keyframe may be, s.

    Returns:
        The corrected trace.

    Raises:
        TraceCorrectionError: The path does not fit the trace (why in the message).
    """
    kf = _checked_keyframes(keyframes)
    run = _last_run(np.asarray(trace, dtype=np.float64).reshape(-1, 4))
    if not len(run):
        raise TraceCorrectionError("no SLAM pose of this run yet: nothing to correct")
    latest = run[-1, 0] if latest_t_s is None else max(float(latest_t_s), run[-1, 0])
    if kf[-1, 0] > latest + ahead_tolerance_s:
        raise TraceCorrectionError(
            f"keyframes up to t={kf[-1, 0]:.3f} s, the latest SLAM pose at {latest:.3f} s: "
            "from another run"
        )
    kf = kf[kf[:, 0] >= run[0, 0] - SAME_TIME_S]
    if not len(kf):
        raise TraceCorrectionError(
            f"every keyframe before the trace's start (t={run[0, 0]:.3f} s): from a run "
            "before a reset"
        )
    points = run[_off_keyframe(run, kf)]
    moved = _moved(points, run, kf)
    merged = np.concatenate([kf, moved])
    merged = merged[np.argsort(merged[:, 0], kind="stable")][-max(1, max_points) :]
    shift = np.hypot(moved[:, 1] - points[:, 1], moved[:, 2] - points[:, 2])
    return CorrectedTrace(merged, len(kf), float(shift.max(initial=0.0)))


def _checked_keyframes(keyframes: FloatArray) -> FloatArray:
    kf = np.asarray(keyframes, dtype=np.float64)
    if kf.ndim != 2 or kf.shape[1] != 4:
        raise TraceCorrectionError(f"keyframes must be (M, 4) rows, not {kf.shape}")
    if not len(kf):
        raise TraceCorrectionError("an empty path")
    if not np.isfinite(kf).all():
        raise TraceCorrectionError("a keyframe pose or time that is not finite")
    if len(kf) > 1 and not (np.diff(kf[:, 0]) > SAME_TIME_S).all():
        raise TraceCorrectionError("keyframe times out of order or repeated")
    return kf


def _last_run(trace: FloatArray) -> FloatArray:
    """The trace from its last step back in time (its finite points only)."""
    trace = trace[np.isfinite(trace).all(axis=1)]
    back = np.flatnonzero(np.diff(trace[:, 0]) < 0.0)
    return trace if not len(back) else trace[back[-1] + 1 :]


def _off_keyframe(run: FloatArray, kf: FloatArray) -> npt.NDArray[np.bool_]:
    """Whether each trace point is not at a keyframe's time (a keyframe replaces it)."""
    k = np.clip(np.searchsorted(kf[:, 0], run[:, 0]), 0, len(kf) - 1)
    prev = np.clip(k - 1, 0, len(kf) - 1)
    near = np.minimum(np.abs(kf[k, 0] - run[:, 0]), np.abs(kf[prev, 0] - run[:, 0]))
    off: npt.NDArray[np.bool_] = near > SAME_TIME_S
    return off


def _moved(points: FloatArray, run: FloatArray, kf: FloatArray) -> FloatArray:
    """`points` of the trace `run`, each moved by the correction of the latest keyframe at or
    before it (the first keyframe's for points before it)."""
    old = _interpolate(run, kf[:, 0])
    dtheta = kf[:, 3] - old[:, 2]
    c, s = np.cos(dtheta), np.sin(dtheta)
    tx = kf[:, 1] - (c * old[:, 0] - s * old[:, 1])
    ty = kf[:, 2] - (s * old[:, 0] + c * old[:, 1])
    k = np.clip(np.searchsorted(kf[:, 0], points[:, 0], side="right") - 1, 0, len(kf) - 1)
    x, y = points[:, 1], points[:, 2]
    out = np.empty_like(points)
    out[:, 0] = points[:, 0]
    out[:, 1] = c[k] * x - s[k] * y + tx[k]
    out[:, 2] = s[k] * x + c[k] * y + ty[k]
    out[:, 3] = _wrap(points[:, 3] + dtheta[k])
    return out


def _interpolate(run: FloatArray, times_s: FloatArray) -> FloatArray:
    """(K, 3) x, y, theta of the trace at `times_s` (linear between points; held at the ends)."""
    t = run[:, 0]
    theta = np.unwrap(run[:, 3])
    columns = (run[:, 1], run[:, 2], theta)
    return np.column_stack([np.interp(times_s, t, column) for column in columns])


def _wrap(theta_rad: FloatArray) -> FloatArray:
    """Angles wrapped to (-pi, pi], as `botlab.types.wrap_angle`."""
    return np.pi - np.remainder(np.pi - theta_rad, 2.0 * np.pi)
