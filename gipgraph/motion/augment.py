"""Rigid and temporal transforms of a motion: placement on the floor, left/right mirror, time warp.

All of them keep a motion physically what it was (the same body, the same contacts with the
floor): placement turns the whole motion about the vertical through its first pelvis position
and moves that point; the mirror reflects the world through the body's start sagittal plane;
the time warp plays the motion faster or slower (the clock stays at the motion's rate).
Used by `simulate --place` and by the training data's augmentation.
"""

from __future__ import annotations

import numpy as np

from gipgraph.motion.amass import resample
from gipgraph.motion.types import Motion
from gipgraph.rotations import aa_to_matrix, matrix_to_aa, rot_z

# SMPL joints and their mirror images (left <-> right).
MIRROR_JOINTS = np.array([0, 2, 1, 3, 5, 4, 6, 8, 7, 9, 11, 10, 12, 14, 13, 15, 17, 16, 19, 18, 21, 20, 23, 22])


def place(motion: Motion, x: float, y: float, yaw_deg: float, rest_pelvis: np.ndarray) -> Motion:
    """The motion turned by yaw_deg about the vertical through its first pelvis position, and
    moved so that this position is at (x, y) on the floor (height unchanged).

    rest_pelvis (3,): the body's rest pelvis joint for the motion's betas (SMPL puts the pelvis
    at rest_pelvis + trans, unrotated), so the turn is rigid for the whole body.
    """
    r = rot_z(np.array(np.radians(yaw_deg)))  # (3, 3)
    pelvis = motion.trans + rest_pelvis  # (T, 3) world pelvis
    start = pelvis[0]
    moved = (pelvis - start) @ r.T + np.array([x, y, start[2]])  # (T, 3)
    pose = motion.pose.copy()
    pose[:, 0] = matrix_to_aa(r @ aa_to_matrix(motion.pose[:, 0]))  # world root orientation turned
    return Motion(pose, moved - rest_pelvis, motion.betas.copy(), motion.fps, motion.name)


def placed(motions: list[Motion], places, body) -> list[Motion]:
    """Each motion `place`d at its (x, y, yaw_deg) of `places`, turned about its own body's rest
    pelvis (`body`: the body model)."""
    return [place(m, x, y, yaw, body.rest_joints(m.betas)[0]) for m, (x, y, yaw) in zip(motions, places)]


def mirror(motion: Motion, rest_pelvis: np.ndarray) -> Motion:
    """Left/right mirror image: world x -> -x about the first pelvis position.

    A reflection M = diag(-1, 1, 1) maps a rotation R to M R M: same angle, axis (x, -y, -z).
    Applied to the world root orientation (world and body x mirrored alike) and to every local
    joint rotation (the SMPL rest skeleton is left/right symmetric), with left and right
    joints swapped.
    """
    flip = np.array([1.0, -1.0, -1.0])
    pose = motion.pose[:, MIRROR_JOINTS] * flip  # (T, 24, 3)
    pelvis = motion.trans + rest_pelvis
    pelvis = pelvis * np.array([-1.0, 1.0, 1.0]) + np.array([2 * pelvis[0, 0], 0.0, 0.0])
    return Motion(pose, pelvis - rest_pelvis, motion.betas.copy(), motion.fps, motion.name + "_mirror")


def time_warp(motion: Motion, speed: float) -> Motion:
    """The motion played `speed` times as fast (0.6 - 1.6 for augmentation), on the same clock rate."""
    if speed <= 0:
        raise ValueError(f"time warp speed must be > 0, got {speed}")
    fast = Motion(motion.pose, motion.trans, motion.betas, motion.fps * speed, motion.name)
    return resample(fast, motion.fps)


def extend_to(motion: Motion, n_frames: int) -> Motion:
    """A motion shorter than n_frames played forwards, backwards, forwards ... (continuous in
    pose and position) until it has n_frames; longer motions are returned unchanged."""
    if motion.n_frames >= n_frames:
        return motion
    idx = np.arange(n_frames) % (2 * motion.n_frames - 2) if motion.n_frames > 1 else np.zeros(n_frames, int)
    idx = np.where(idx < motion.n_frames, idx, 2 * motion.n_frames - 2 - idx)
    return Motion(motion.pose[idx], motion.trans[idx], motion.betas, motion.fps, motion.name)
