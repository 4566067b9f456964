"""Network inputs and targets, normalised to the pelvis sensor's frame as in PIP/UIP.

Inputs per frame (96): the other five sensors' orientations relative to the pelvis sensor (45),
gravity in the pelvis frame (3), all six accelerations in the pelvis frame / 10 (18), the 15
same-person distances divided by the person's median distance (15) and their presence mask (15).
Targets: sensor offsets from the root joint in the pelvis frame (18), local rotations of joints
1-23 in 6D (138), root velocity in the pelvis frame (3), foot contacts (2).
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

PAIRS = tuple(combinations(range(6), 2))  # the 15 same-person sensor pairs
N_IN, N_OFF, N_ROT, N_VEL, N_CONTACT = 96, 18, 138, 3, 2
ACC_SCALE = 10.0
# Where each input sits among a frame's N_IN features (the order `inputs` concatenates them in)
REL_ORI = slice(0, 45)  # the five other sensors' orientations relative to the pelvis sensor, 3x3 row-major
GRAVITY = slice(45, 48)  # gravity's direction in the pelvis sensor's frame
ACC = slice(48, 66)  # the six accelerations in the pelvis frame / ACC_SCALE, (6, 3)
DIST = slice(66, 81)  # the 15 PAIRS' distances / the person's median distance
DIST_MASK = slice(81, 96)  # 1 where that pair was measured
# A pair's distance at a frame needs one of its rows within this many seconds (else mask 0)
DISTANCE_GAP_S = 0.5


def dense_distances(t: np.ndarray, rows_t: np.ndarray, ja: np.ndarray, jb: np.ndarray, d: np.ndarray):
    """Same-person range rows -> (N, 15) distances at IMU times t (linear in time between a
    pair's rows, held beyond its first and last, as np.interp) and (N, 15) mask.

    A pair never measured in a gap of more than DISTANCE_GAP_S has mask 0 (and distance 0)
    there; a pair with fewer than two rows, everywhere. The rows are sorted by (pair, time) once
    and every (frame, pair) interpolated at once, rather than a pass over all rows per pair (the
    live network's features per person and hop, ~1200 rows and 10 frames: 0.40 -> 0.16 ms)."""
    n = len(t)
    out, mask = np.zeros((n, 15)), np.zeros((n, 15))
    pair = pair_index(ja, jb)
    count = np.bincount(pair[pair >= 0], minlength=15)
    pairs = np.flatnonzero(count >= 2)
    if n == 0 or not len(pairs):
        return out, mask
    order = np.lexsort((rows_t, np.where(pair >= 0, pair, 15)))[:count.sum()]  # rows of no pair sort last
    rt, rd = np.asarray(rows_t, dtype=np.float64)[order], np.asarray(d, dtype=np.float64)[order]
    first = np.cumsum(count) - count  # each pair's first row in that order
    t = np.asarray(t, dtype=np.float64)
    # the row after each frame within its pair's run (side right: of rows at the same time, the last one counts)
    after = np.stack([np.searchsorted(rt[first[k]:first[k] + count[k]], t, side="right") for k in pairs], axis=1)
    after = first[pairs] + np.minimum(np.maximum(after, 1), count[pairs] - 1)  # (N, pairs)
    t0, t1, d0, d1, tt = rt[after - 1], rt[after], rd[after - 1], rd[after], t[:, None]
    with np.errstate(invalid="ignore", divide="ignore"):
        slope = np.where(t1 > t0, (d1 - d0) / (t1 - t0), 0.0)
    value = np.where(tt >= t1, d1, np.where(tt <= t0, d0, slope * (tt - t0) + d0))  # np.interp's choice at ties
    near = np.minimum(np.abs(tt - t0), np.abs(t1 - tt)) < DISTANCE_GAP_S
    out[:, pairs], mask[:, pairs] = value * near, near
    return out, mask


# _PAIR_OF[i, j]: the index in PAIRS of sensors (i, j), i < j; -1 elsewhere
_PAIR_OF = np.full((6, 6), -1, dtype=np.int64)
for _k, (_i, _j) in enumerate(PAIRS):
    _PAIR_OF[_i, _j] = _k


def pair_index(ja: np.ndarray, jb: np.ndarray) -> np.ndarray:
    """The index in PAIRS of each row's sensors (either order); -1 for a sensor with itself."""
    ja, jb = np.asarray(ja, dtype=np.int64), np.asarray(jb, dtype=np.int64)
    return _PAIR_OF[np.minimum(ja, jb), np.maximum(ja, jb)]


def inputs(ori: np.ndarray, acc: np.ndarray, dist: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """ori (N, 6, 3, 3) sensor-to-world, acc (N, 6, 3) world, dist/mask (N, 15) -> (N, 96) float32."""
    root = ori[:, 5]  # (N, 3, 3) pelvis sensor
    rel = np.einsum("nji,nsjk->nsik", root, ori[:, :5]).reshape(len(ori), 45)
    gravity = np.einsum("nji,j->ni", root, np.array([0.0, 0.0, -1.0]))
    a = np.einsum("nji,nsj->nsi", root, acc).reshape(len(ori), 18) / ACC_SCALE
    present = dist[mask > 0]
    scale = float(np.median(present)) if present.size else 1.0
    x = np.empty((len(ori), N_IN), dtype=np.float32)
    x[:, REL_ORI], x[:, GRAVITY], x[:, ACC], x[:, DIST], x[:, DIST_MASK] = rel, gravity, a, dist / scale, mask
    return x


def rot_to_6d(r: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 6): the first two columns."""
    return np.concatenate([r[..., :, 0], r[..., :, 1]], axis=-1)


def targets(root_rot: np.ndarray, joints: np.ndarray, sensors: np.ndarray, local_rots: np.ndarray,
            fps: float, contact_speed: float = 0.1) -> dict[str, np.ndarray]:
    """Training targets from truth FK: root_rot (N, 3, 3) pelvis sensor orientation, joints (N, 24, 3)."""
    root = joints[:, 0]
    off = np.einsum("nji,nsj->nsi", root_rot, sensors - root[:, None]).reshape(len(root), 18)
    vel = np.einsum("nji,nj->ni", root_rot, np.gradient(root, 1.0 / fps, axis=0))
    feet = np.linalg.norm(np.gradient(joints[:, [10, 11]], 1.0 / fps, axis=0), axis=2)
    return {"off": off.astype(np.float32), "rot": rot_to_6d(local_rots[:, 1:]).reshape(len(root), N_ROT).astype(np.float32),
            "vel": vel.astype(np.float32), "contact": (feet < contact_speed).astype(np.float32),
            # not predicted: the pelvis frame per frame, to score the velocity as world displacement
            "root_rot": root_rot.reshape(len(root), 9).astype(np.float32)}
