"""Small vectorised geometry: distances between segments, body capsules."""

from __future__ import annotations

import numpy as np

from gipgraph.constants import RATE_TOLERANCE, UNIT_QUATERNION_TOL

# Capsules that stand for a body when deciding whether a UWB path is blocked:
# (joint a, joint b, radius in metres). The radii are a little inside the skin, where the
# sensors sit, so that a path leaving a sensor outwards is not blocked by its own limb.
BODY_CAPSULES: tuple[tuple[int, int, float], ...] = (
    (0, 9, 0.10), (9, 12, 0.10), (12, 15, 0.08), (1, 4, 0.065), (2, 5, 0.065), (4, 7, 0.045),
    (5, 8, 0.045), (16, 18, 0.035), (17, 19, 0.035), (18, 20, 0.03), (19, 21, 0.03),
)


# Height of each SMPL joint above the body's surface beneath it (m): foot, hand and knee joints
# sit ~5 cm above the sole or skin, the torso's and head's ~10 cm above the back or belly.
JOINT_CLEARANCE_M = np.full(24, 0.10)
JOINT_CLEARANCE_M[[4, 5, 7, 8, 10, 11, 18, 19, 20, 21, 22, 23]] = 0.05


def floor_height(joints: np.ndarray) -> np.ndarray:
    """(..., 24, 3) joints relative to the root translation -> (...,) height of the root above
    the floor that the body rests on (its lowest point, by JOINT_CLEARANCE_M)."""
    return np.max(JOINT_CLEARANCE_M - joints[..., 2], axis=-1)


def clock_rate(t: np.ndarray, default: float) -> float:
    """Frames per second of a clock: the mean of its steps that are not gaps (shorter than 1.5x
    the median step), so that jittered stamps average out (the median of single steps of a 60 Hz
    clock stamped with 2 ms jitter read 63.5 Hz over 20 steps) and a dropped frame does not
    count; `default` for fewer than two frames."""
    if len(t) < 2:
        return default
    steps = np.diff(t)
    kept = steps[steps < 1.5 * np.median(steps)]
    return len(kept) / float(kept.sum()) if len(kept) else 1.0 / float(np.median(steps))


def frames_spanning(t: np.ndarray, seconds: float) -> int:
    """How many frames of the stamps t span `seconds` at their median step (steps under 1 ms
    taken as 1 ms); at least 1, and 1 for fewer than two stamps."""
    if len(t) < 2:
        return 1
    return max(1, int(round(seconds / max(float(np.median(np.diff(t))), 1e-3))))


def runs_at(t: np.ndarray, fps: float) -> bool:
    """Whether clock `t` runs at `fps` Hz (`clock_rate`, within RATE_TOLERANCE)."""
    return abs(clock_rate(t, fps) - fps) < RATE_TOLERANCE * fps


def off_unit(q: np.ndarray) -> np.ndarray:
    """(...,) whether each quaternion (..., 4) has a norm off 1 by more than UNIT_QUATERNION_TOL
    (NaN counts as off)."""
    return ~(np.abs(np.linalg.norm(q, axis=-1) - 1.0) <= UNIT_QUATERNION_TOL)


def true_runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(start, stop) of each run of True in mask (N,), stop exclusive."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], np.asarray(mask).astype(np.int8), [0]])))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])]


def nearest_index(t: np.ndarray, times: np.ndarray, later_on_tie: bool = False) -> np.ndarray:
    """Index of the sample of the sorted clock t nearest each of `times` (on a tie the earlier,
    or with `later_on_tie` the later)."""
    times = np.asarray(times, dtype=np.float64)
    if len(t) < 2:
        return np.zeros(times.shape, dtype=np.int64)
    i = np.searchsorted(t, times).clip(1, len(t) - 1)
    earlier = times - t[i - 1] < t[i] - times if later_on_tie else times - t[i - 1] <= t[i] - times
    return np.where(earlier, i - 1, i)


def interp_rows(points: np.ndarray, frame: np.ndarray, columns: np.ndarray) -> np.ndarray:
    """Linear interpolation of points (T, G, 3) at fractional frame indices (K,), one column each (K,)."""
    f = np.clip(frame, 0.0, len(points) - 1.0)
    i0 = np.clip(np.floor(f).astype(np.int64), 0, max(len(points) - 2, 0))
    i1 = np.minimum(i0 + 1, len(points) - 1)
    w = (f - i0)[:, None]
    return points[i0, columns] * (1 - w) + points[i1, columns] * w


def point_segment_distance2(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Squared distance from points p to segments [a, b]; all (..., 3), broadcast. Written out
    per axis: where many points share a segment (p (n, m, 3), a and b (n, 1, 3)) the segment's
    terms stay (n, 1) and no (n, m, 3) temporaries are made (half of einsum's time)."""
    ab = [b[..., i] - a[..., i] for i in range(3)]
    w = [p[..., i] - a[..., i] for i in range(3)]
    ab2 = np.maximum(ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2], 1e-12)
    wab = w[0] * ab[0] + w[1] * ab[1] + w[2] * ab[2]
    u = np.clip(wab / ab2, 0.0, 1.0)
    gap = [w[i] - u * ab[i] for i in range(3)]
    return gap[0] * gap[0] + gap[1] * gap[1] + gap[2] * gap[2]


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from points p to segments [a, b]; all (..., 3), broadcast."""
    return np.sqrt(point_segment_distance2(p, a, b))


def segment_segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Closest distance between segments [p1, q1] and [p2, q2]; all (..., 3), broadcast.

    Minimises |p1 + s d1 - p2 - t d2| over s, t in [0, 1] (Ericson, Real-Time Collision
    Detection, 5.1.9), with the degenerate (parallel or point) cases clamped.
    """
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("...i,...i->...", d1, d1)
    e = np.einsum("...i,...i->...", d2, d2)
    f = np.einsum("...i,...i->...", d2, r)
    c = np.einsum("...i,...i->...", d1, r)
    b = np.einsum("...i,...i->...", d1, d2)
    denom = a * e - b * b
    s = np.where(denom > 1e-12, np.clip((b * f - c * e) / np.where(denom > 1e-12, denom, 1.0), 0, 1), 0.0)
    t = (b * s + f) / np.maximum(e, 1e-12)
    t_c = np.clip(t, 0.0, 1.0)
    s = np.where(t < 0, np.clip(-c / np.maximum(a, 1e-12), 0, 1), np.where(t > 1, np.clip((b - c) / np.maximum(a, 1e-12), 0, 1), s))
    diff = p1 + s[..., None] * d1 - p2 - t_c[..., None] * d2
    return np.linalg.norm(diff, axis=-1)
